"""Planted errors: single realistic mistakes, each with the tests that must catch it.

A `Plant` names a file of the repository, a piece of its text that occurs exactly once, what to put there
instead, and the tests (pytest node ids or files) that must fail once the mistake is in. The catalogues are
the modules beside this one (one per part of the project); `tests/test_planted.py` checks that every plant
still applies to the current code, and `python tests/run_planted.py` plants each one in a scratch copy of
the repository and runs its tests there, so a test that stops holding its claim shows up as "missed".
"""

from __future__ import annotations

import importlib
import pkgutil
from pathlib import Path
from typing import NamedTuple

ROOT = Path(__file__).resolve().parents[2]


class Plant(NamedTuple):
    name: str  # unique, a few words: what the mistake is
    path: str  # the file, relative to the repository's root
    old: str  # text that occurs exactly once in the file
    new: str  # the mistake
    tests: tuple[str, ...]  # pytest node ids or test files that must fail with the mistake in

    def apply(self, root: Path) -> None:
        """Plant the mistake in the copy of the repository at root (ValueError if it no longer applies)."""
        file = root / self.path
        text = file.read_text()
        count = text.count(self.old)
        if count != 1:
            raise ValueError(f"plant {self.name!r}: {self.path} holds its text {count} times, not once")
        file.write_text(text.replace(self.old, self.new))


def catalogue() -> list[Plant]:
    """Every plant of every catalogue module in this package, in module order."""
    plants: list[Plant] = []
    for info in sorted(pkgutil.iter_modules([str(Path(__file__).parent)]), key=lambda i: i.name):
        module = importlib.import_module(f"{__name__}.{info.name}")
        plants.extend(module.PLANTS)
    return plants
