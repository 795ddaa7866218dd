"""Which scenarios a bare name (`load_scenario("u_turn")`, `mmsim run u_turn`) and `mmsim check` mean.

Inside an mmsim checkout (the current folder or one above it holds `scenarios/` and a `pyproject.toml`
whose project is this distribution) they are the checkout's `scenarios/*.toml`, so a new or edited file
there counts. Anywhere else they are the scenarios installed with the package.
"""

from __future__ import annotations

import difflib
import os
import tomllib
from pathlib import Path

from mmsim import DISTRIBUTION
from mmsim.errors import ScenarioError


def checkout_root(start: str | os.PathLike | None = None) -> Path | None:
    """The mmsim checkout holding `start` (default: the current folder): it or its nearest parent that is one."""
    here = Path.cwd() if start is None else Path(start).resolve()
    for folder in (here, *here.parents):
        if (folder / "scenarios").is_dir() and _is_this_project(folder / "pyproject.toml"):
            return folder
    return None


def _is_this_project(pyproject: Path) -> bool:
    try:
        project = tomllib.loads(pyproject.read_text(encoding="utf-8")).get("project")
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False
    return isinstance(project, dict) and project.get("name") == DISTRIBUTION


def installed_dir() -> Path:
    """The scenarios installed with the package (with an editable install, the checkout's)."""
    from mmsim.model.robot import model_dir

    return model_dir().parent.parent / "scenarios"


def scenario_dir(start: str | os.PathLike | None = None) -> Path:
    """The checkout's scenarios/ when `start` (default: the current folder) is in one, else the installed."""
    root = checkout_root(start)
    return installed_dir() if root is None else root / "scenarios"


def scenario_files(folder: Path) -> list[Path]:
    return sorted(folder.glob("*.toml"))


def is_name(path: str | os.PathLike) -> bool:
    """A bare scenario name: no folder and no `.toml` ("u_turn"), rather than a file's path."""
    text = os.fspath(path)
    separators = {"/", os.sep} | ({os.altsep} if os.altsep else set())
    return text not in ("", ".", "..") and not text.endswith(".toml") and not separators & set(text)


def resolve(name: str) -> Path:
    """The file of the scenario called `name` in `scenario_dir()`; ScenarioError listing the names if none."""
    folder = scenario_dir()
    path = folder / f"{name}.toml"
    if path.is_file():
        return path
    names = [p.stem for p in scenario_files(folder)]
    close = difflib.get_close_matches(name, names, n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    raise ScenarioError(name, "", f"no scenario of that name in {folder} (a file's path ends in .toml); "
                                  f"{hint}the scenarios there: {', '.join(names) or 'none'}")
