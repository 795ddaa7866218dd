"""pyproject.toml tells the truth: one version, the distribution's name in every install hint, a floor for
every range (which CI's second environment installs), README's Python matching requires-python."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import re
import tomllib
from pathlib import Path

import pytest

import mmsim
from mmsim.cli import main

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
PROJECT = PYPROJECT["project"]
# Every place that tells a user what to install: the package's messages and the documentation.
HINT_FILES = sorted([*(ROOT / "mmsim").rglob("*.py"), *ROOT.glob("*.md"), *ROOT.glob("*/*.md"),
                     *ROOT.glob("*/*/*.md")])
PIP_INSTALL = re.compile(r"pip install\s+(?:-\S+\s+)*['\"]?([^\s'\"`]+)")


def _lower_bounds_module():
    spec = importlib.util.spec_from_file_location("lower_bounds", ROOT / ".ci" / "lower_bounds.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_version_is_written_once():
    assert "version" not in PROJECT and "version" in PROJECT["dynamic"]
    assert PYPROJECT["tool"]["setuptools"]["dynamic"]["version"] == {"attr": "mmsim.__version__"}
    try:
        assert importlib.metadata.version(mmsim.DISTRIBUTION) == mmsim.__version__
    except importlib.metadata.PackageNotFoundError:
        pass  # the checkout alone, not installed


def test_mmsim_version(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out == f"mmsim {mmsim.__version__}\n"


def test_the_distribution_name_is_the_one_the_hints_use():
    assert PROJECT["name"] == mmsim.DISTRIBUTION != "mmsim"
    assert f"{mmsim.DISTRIBUTION}[plot,cluster,video,meshes]" in PROJECT["optional-dependencies"]["test"]
    assert PROJECT["scripts"] == {"mmsim": "mmsim.cli:main"}


def test_no_install_hint_fetches_the_other_mmsim():
    hints = {}
    for path in HINT_FILES:
        for target in PIP_INSTALL.findall(path.read_text(encoding="utf-8")):
            hints[f"{path.relative_to(ROOT)}: {target}"] = target
    assert any(t.startswith((f"{mmsim.DISTRIBUTION}[", "{DISTRIBUTION}[")) for t in hints.values())
    # A local folder (".[test]") is fine, and so is another package; the bare name "mmsim" is someone else's.
    wrong = [where for where, target in hints.items()
             if re.sub(r"[-_.]+", "-", re.split(r"[\[=<>~!]", target)[0]).lower() == "mmsim"]
    assert not wrong, f"install hints that would fetch another project: {wrong}"


def test_every_requirement_has_a_floor_that_ci_pins():
    pins = _lower_bounds_module().lower_bounds(PYPROJECT)
    names = {p.split("==")[0] for p in pins}
    requirements = [*PYPROJECT["build-system"]["requires"], *PROJECT["dependencies"],
                    *(r for extra in PROJECT["optional-dependencies"].values() for r in extra)]
    expected = {re.split(r"[\[<>=!~ ;]", r)[0].lower() for r in requirements} - {mmsim.DISTRIBUTION}
    assert names == expected
    assert "rerun-sdk==0.41" in pins and "setuptools==77.0.1" in pins


@pytest.mark.parametrize("requirement, message", [
    ("numpy<3", "needs exactly one '>=' lower bound"),
    ("numpy", "needs exactly one '>=' lower bound"),
    ("tomli>=2; python_version < '3.11'", "environment marker"),
])
def test_lower_bounds_refuse_a_range_without_a_floor(requirement, message):
    pyproject = {"build-system": {"requires": []}, "project": {"name": "x", "dependencies": [requirement]}}
    with pytest.raises(SystemExit, match=re.escape(message)):
        _lower_bounds_module().lower_bounds(pyproject)


def test_two_floors_for_one_package_are_refused():
    pyproject = {"build-system": {"requires": []},
                 "project": {"name": "x", "dependencies": ["ray>=2.40"], "optional-dependencies": {"a": ["ray>=2.41"]}}}
    with pytest.raises(SystemExit, match="two different lower bounds"):
        _lower_bounds_module().lower_bounds(pyproject)


def test_python_versions_agree():
    floor = re.fullmatch(r">=(3\.\d+)", PROJECT["requires-python"]).group(1)
    tested = [c.rsplit(" :: ", 1)[1] for c in PROJECT["classifiers"]
              if re.fullmatch(r"Programming Language :: Python :: 3\.\d+", c)]
    assert tested[0] == floor and tested == sorted(tested, key=lambda v: int(v.split(".")[1]))
    opening = (ROOT / "README.md").read_text().split("```")[0]
    assert f"Python {floor} to {tested[-1]}" in opening


def test_the_licence_is_an_spdx_expression_and_types_ship():
    assert PROJECT["license"] == "MIT" and PROJECT["license-files"] == ["LICENSE"]
    assert not any(c.startswith("License ::") for c in PROJECT["classifiers"])  # superseded by the expression
    assert "Typing :: Typed" in PROJECT["classifiers"] and (ROOT / "mmsim" / "py.typed").is_file()
    assert PYPROJECT["tool"]["setuptools"]["package-data"]["mmsim"] == ["py.typed"]


def test_every_package_data_pattern_matches_files():
    """A pattern that matches nothing ships nothing (the model's licence was such a pattern once)."""
    st = PYPROJECT["tool"]["setuptools"]
    dirs = st.get("package-dir", {})
    for package, patterns in st["package-data"].items():
        folder = ROOT / dirs.get(package, package.replace(".", "/"))
        for pattern in patterns:
            assert list(folder.glob(pattern)), f"{package}: {pattern} matches nothing in {folder}"
    assert (ROOT / "models" / "xr4000_puma560" / "LICENSE").read_text() == (ROOT / "LICENSE").read_text()
