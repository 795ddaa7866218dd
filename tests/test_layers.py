"""The package's layers (docs/architecture.md): imports run only downward, only the modules that talk to the
simulator import MuJoCo (or mink), and the math can be read, used and tested without one.

`violations(package)` reads a package's sources (every import: absolute, relative, `from mmsim import X`
through the package's lazy exports, `importlib.import_module("...")` with a literal name; at any depth) and
names each import that runs up a layer, each module that imports MuJoCo without being on the list, and each
part the table does not know. The tests below run it on the package, and on small planted packages so that a
broken rule shows.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = ROOT / "mmsim"
# Layer of each top-level part of the package, bottom (0) to top; a module imports from its own layer or below.
LAYERS = {"errors": 0, "terminal": 0, "model": 1, "paths": 2, "scenario": 3, "control": 4, "output": 5, "sim": 6,
          "sweep": 7, "compare": 7, "parallel": 7, "testing": 7, "pytest_plugin": 7, "cli": 8}
# The modules that may import MuJoCo or mink: the MJCF model, mink's own copies of it, and everything from the
# outputs up (recording, video, the simulation). Any other is pure: it must import without MuJoCo.
SIMULATOR = ("mmsim.model.robot", "mmsim.model.meshes", "mmsim.control.ik_mink", "mmsim.control.whole_body_mink")
SIMULATOR_LAYERS = ("output", "sim", "sweep", "compare", "parallel", "testing", "pytest_plugin", "cli")
PURE = ("mmsim.model.spec", "mmsim.model.kinematics", "mmsim.model.workspace", "mmsim.paths",
        "mmsim.paths.tracking", "mmsim.scenario.types", "mmsim.scenario.toml_table", "mmsim.scenario.loader",
        "mmsim.scenario.feasibility", "mmsim.scenario.parameters", "mmsim.scenario.trials", "mmsim.control",
        "mmsim.control.coordinated", "mmsim.control.paper",
        "mmsim.control.guarded", "mmsim.control.guard", "mmsim.control.registry", "mmsim.control.resolved_rate",
        "mmsim.output.verdict", "mmsim.model.wrist", "mmsim.model.rotations", "mmsim.paths.orientation",
        "mmsim.paths.tool", "mmsim.scenario.tool_table", "mmsim.scenario.tool_feasibility",
        "mmsim.control.wrist_law", "mmsim.control.orientation")
# The tests that need no simulator: they must pass with MuJoCo unimportable.
PURE_TESTS = ("tests/test_paths.py", "tests/test_coordination.py", "tests/test_controller.py",
              "tests/test_tool_paths.py", "tests/test_path_error.py")
BLOCK_MUJOCO = "import sys; sys.modules['mujoco'] = None; sys.modules['mink'] = None; "
SIMULATOR_IMPORTS = ("mujoco", "mink")


def _module_name(package: Path, path: Path) -> str:
    rel = path.relative_to(package.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def _lazy_exports(package: Path) -> dict[str, str]:
    """The package's `_EXPORTS` (name -> module) from its __init__.py, when it has one."""
    init = package / "__init__.py"
    for node in ast.walk(ast.parse(init.read_text())) if init.is_file() else ():
        if isinstance(node, ast.Assign) and any(getattr(t, "id", None) == "_EXPORTS" for t in node.targets):
            return ast.literal_eval(node.value)
    return {}


def imports(package: Path, path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import in a file, resolved to absolute names, at any depth."""
    name, top = _module_name(package, path), package.name
    exports = _lazy_exports(package)
    here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = here[:len(here) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            out.append((node.lineno, base))
            for alias in node.names:
                full = f"{base}.{alias.name}"
                if base == top and alias.name in exports:
                    full = exports[alias.name]  # `from mmsim import Runner` is an import of mmsim.sim.runner
                out.append((node.lineno, full))
        elif isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) == "import_module"
              and node.args and isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)):
            out.append((node.lineno, node.args[0].value))
    return out


def _part(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def violations(package: Path, layers: dict[str, int], simulator: tuple[str, ...] = SIMULATOR,
               simulator_layers: tuple[str, ...] = SIMULATOR_LAYERS) -> list[str]:
    """Every broken rule in the package's sources, one line each (see the module docstring)."""
    top, found = package.name, []
    for folder in [package] + sorted(p for p in package.rglob("*") if p.is_dir() and p.name != "__pycache__"):
        if folder != package and any(folder.glob("*.py")) and not (folder / "__init__.py").is_file():
            found.append(f"{folder.relative_to(package.parent)}/ has modules but no __init__.py")
    for path in sorted(package.rglob("*.py")):
        module = _module_name(package, path)
        part = _part(module)
        if part in ("__init__", "__main__"):
            continue  # the package's lazy exports and `python -m` may name anything
        if part not in layers:
            found.append(f"{path.relative_to(package.parent)}: part {part!r} has no layer in the table")
            continue
        mine = layers[part]
        for line, name in imports(package, path):
            where = f"{path.relative_to(package.parent)}:{line}"
            if name.split(".")[0] in SIMULATOR_IMPORTS and module not in simulator and part not in simulator_layers:
                found.append(f"{where} imports {name}, but {module} is not one of the modules that talk to the simulator")
            if name.startswith(f"{top}.") and _part(name) in layers and layers[_part(name)] > mine:
                found.append(f"{where} imports {name}: up from layer {mine} to {layers[_part(name)]}")
    return found


def test_every_part_has_a_layer():
    parts = {p.stem if p.is_file() else p.name for p in PACKAGE.iterdir()
             if (p.suffix == ".py" and p.stem not in ("__init__", "__main__")) or (p / "__init__.py").is_file()}
    assert parts - {"data"} == set(LAYERS)


def test_the_package_keeps_its_layers():
    assert violations(PACKAGE, LAYERS) == []


def test_the_architecture_page_and_the_package_docstrings_give_the_same_layers():
    """docs/architecture.md's table and each package's docstring ("Layer N, ...") say what LAYERS says."""
    table = {}
    for row in re.findall(r"^\| (\d) [^|]*\| ([^|]+) \|", (ROOT / "docs" / "architecture.md").read_text(), re.M):
        for part in re.findall(r"`([a-z_]+)(?:\.py|/)`", row[1]):
            table[part] = int(row[0])
    assert table == LAYERS
    for part, layer in LAYERS.items():
        init = PACKAGE / part / "__init__.py"
        if init.is_file():
            doc = ast.get_docstring(ast.parse(init.read_text())) or ""
            assert doc.startswith(f"Layer {layer}, "), (part, doc[:40])


def _plant(tmp_path: Path, files: dict[str, str]) -> Path:
    package = tmp_path / "pkg"
    for rel, text in files.items():
        (package / rel).parent.mkdir(parents=True, exist_ok=True)
        (package / rel).write_text(text)
    return package


PLANTED_LAYERS = {"low": 0, "high": 1}
PLANTED = {  # a violation of each kind, in a two-layer package `pkg`
    "absolute import up": ({"low/a.py": "import pkg.high.b\n"}, "up from layer 0 to 1"),
    "relative import up": ({"low/a.py": "from ..high import b\n"}, "imports pkg.high"),
    "lazy export up": ({"__init__.py": "_EXPORTS = {'B': 'pkg.high.b'}\n", "low/a.py": "from pkg import B\n"},
                       "imports pkg.high.b"),
    "import_module up": ({"low/a.py": "import importlib\nimportlib.import_module('pkg.high.b')\n"}, "imports pkg.high.b"),
    "a function-level import up": ({"low/a.py": "def f():\n    from pkg.high import b\n"}, "up from layer 0 to 1"),
    "mujoco in a pure module": ({"low/a.py": "import mujoco\n"}, "imports mujoco, but pkg.low.a is not one"),
    "mink in a pure module": ({"low/a.py": "def f():\n    import mink\n"}, "imports mink"),
    "a folder without __init__.py": ({"low/inner/a.py": "x = 1\n"}, "pkg/low/inner/ has modules but no __init__.py"),
    "a part without a layer": ({"middle/a.py": "x = 1\n"}, "part 'middle' has no layer"),
}


@pytest.mark.parametrize("case", PLANTED)
def test_the_rule_catches_a_planted_violation(tmp_path, case):
    files, message = PLANTED[case]
    base = {"__init__.py": "", "low/__init__.py": "", "high/__init__.py": "", "high/b.py": "import mujoco\n",
            "middle/__init__.py": ""}
    package = _plant(tmp_path, {**base, **files})
    found = violations(package, PLANTED_LAYERS, simulator=(), simulator_layers=("high",))
    assert any(message in f for f in found), found


def test_a_clean_planted_package_has_no_violation(tmp_path):
    package = _plant(tmp_path, {"__init__.py": "", "low/__init__.py": "", "low/a.py": "import math\n",
                                "high/__init__.py": "", "high/b.py": "from ..low import a\nimport mujoco\n"})
    assert violations(package, PLANTED_LAYERS, simulator=(), simulator_layers=("high",)) == []


def test_the_pure_layers_import_without_mujoco():
    code = BLOCK_MUJOCO + "; ".join(f"import {m}" for m in PURE) + "; print('ok')"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr


def test_the_pure_math_tests_run_without_mujoco():
    code = BLOCK_MUJOCO + f"import pytest; sys.exit(pytest.main(['-q', '-p', 'no:cacheprovider', *{PURE_TESTS!r}]))"
    proc = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert " passed" in proc.stdout and "error" not in proc.stdout.lower().split("passed")[-1]
