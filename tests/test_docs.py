"""The project explains itself: every test the docs name exists, every relative link resolves, and nothing
the project ships sends a reader to a file outside the repository."""

from __future__ import annotations

import ast
import re
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DOCS = sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md", ROOT / "scenarios" / "README.md",
                                                 ROOT / "models" / "xr4000_puma560" / "README.md"]
TEST_REF = re.compile(r"tests/(test_\w+)\.py(?:::(\w+))?")
LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")


def _tests_in(module: str) -> set[str]:
    tree = ast.parse((ROOT / "tests" / f"{module}.py").read_text())
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")}


def test_every_test_the_docs_name_exists():
    missing = []
    for doc in DOCS:
        for module, name in TEST_REF.findall(doc.read_text()):
            if not (ROOT / "tests" / f"{module}.py").is_file():
                missing.append(f"{doc.name}: tests/{module}.py")
            elif name and name not in _tests_in(module):
                missing.append(f"{doc.name}: tests/{module}.py::{name}")
    assert not missing, missing


def test_every_relative_link_resolves():
    broken = []
    for doc in DOCS:
        for target in LINK.findall(doc.read_text()):
            if "://" not in target and not (doc.parent / target).exists():
                broken.append(f"{doc.relative_to(ROOT)}: {target}")
    assert not broken, broken


def test_nothing_shipped_cites_a_file_outside_the_repository():
    files = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    notes, paper = "NO" + "TES", "shared" + "/paper"  # in parts, so this file does not match its own pattern
    pattern = re.compile(rf"{paper}|{notes}(\.md| section)|\.\./shared")
    offenders = []
    for name in files:
        path = ROOT / name
        if path.suffix in (".py", ".md", ".toml", ".xml", ".txt", ".cfg", "") and path.is_file():
            for i, line in enumerate(path.read_text(errors="ignore").splitlines(), 1):
                if pattern.search(line):
                    offenders.append(f"{name}:{i}")
    assert not offenders, offenders
