"""The package's layers (docs/architecture.md): imports run only downward, and the pure layers never import
MuJoCo, so the math can be read, used and tested without a simulator."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "mmsim"
# Layer of each top-level part of the package, bottom (0) to top; a module imports from its own layer or below.
LAYERS = {"errors": 0, "terminal": 0, "model": 1, "paths": 2, "scenario": 3, "control": 4, "output": 5, "sim": 6,
          "sweep": 7, "testing": 7, "cli": 8}
# Modules that must import without MuJoCo (checked with MuJoCo made unimportable).
PURE = ("mmsim.model.spec", "mmsim.model.kinematics", "mmsim.model.workspace", "mmsim.paths",
        "mmsim.paths.tracking", "mmsim.scenario.types", "mmsim.scenario.toml_table", "mmsim.scenario.loader",
        "mmsim.scenario.feasibility", "mmsim.control", "mmsim.control.coordinated", "mmsim.control.paper",
        "mmsim.control.guarded", "mmsim.control.guard", "mmsim.control.registry", "mmsim.control.resolved_rate",
        "mmsim.output.verdict", "mmsim.model.wrist", "mmsim.model.rotations", "mmsim.paths.orientation",
        "mmsim.paths.tool", "mmsim.scenario.tool_table", "mmsim.scenario.tool_feasibility",
        "mmsim.control.wrist_law", "mmsim.control.orientation")
# The tests that need no simulator: they must pass with MuJoCo unimportable.
PURE_TESTS = ("tests/test_paths.py", "tests/test_coordination.py", "tests/test_controller.py",
              "tests/test_tool_paths.py")
BLOCK_MUJOCO = "import sys; sys.modules['mujoco'] = None; "


def _part(module: str) -> str:
    return module.split(".")[1] if module.count(".") else "__init__"


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every mmsim import in a file, at any depth (function-level imports count)."""
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        out += [(node.lineno, n) for n in names if n.startswith("mmsim.")]
    return out


def test_every_part_has_a_layer():
    parts = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.suffix == ".py" and p.stem not in ("__init__", "__main__")) or (p / "__init__.py").is_file()}
    assert parts - {"data"} == set(LAYERS)


def test_imports_run_only_downward():
    upward = []
    for path in PACKAGE.rglob("*.py"):
        rel = path.relative_to(ROOT).with_suffix("")
        module = ".".join(rel.parts)
        if _part(module) in ("__init__", "__main__"):
            continue  # the package's lazy exports and `python -m mmsim` may name anything
        mine = LAYERS[_part(module)]
        for line, name in _imports(path):
            theirs = LAYERS.get(_part(name))
            if theirs is not None and theirs > mine:
                upward.append(f"{rel}.py:{line} imports {name}")
    assert not upward, "\n".join(upward)


def test_the_pure_layers_import_without_mujoco():
    code = BLOCK_MUJOCO + "; ".join(f"import {m}" for m in PURE) + "; print('ok')"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_the_pure_math_tests_run_without_mujoco():
    code = BLOCK_MUJOCO + f"import pytest; sys.exit(pytest.main(['-q', '-p', 'no:cacheprovider', *{PURE_TESTS!r}]))"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert " passed" in proc.stdout and "error" not in proc.stdout.lower().split("passed")[-1]
