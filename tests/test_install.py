"""The installed package (not this checkout): its data, its metadata, and the command, run from outside.

The rest of the suite imports mmsim from the checkout; this test runs Python from an empty folder, so
it sees what `pip install .` put in site-packages (as CI and the README install it).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROBE = """
import json, importlib.metadata as md, mmsim, mmsim.model.robot, mmsim.scenario.shipped as sh
dist = md.distribution(mmsim.DISTRIBUTION)
print(json.dumps({"package": mmsim.__file__, "scene": str(mmsim.model.robot.scene_path()),
                  "scenarios": [str(p) for p in sh.scenario_files(sh.scenario_dir())], "version": mmsim.__version__,
                  "metadata": {k: dist.metadata.get_all(k) for k in ("Name", "Version", "License-Expression",
                               "License-File", "Requires-Python", "Classifier")},
                  "files": [str(f) for f in dist.files]}))
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """What the probe prints from an empty folder, or a skip when the installed mmsim is the checkout."""
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    cwd = tmp_path_factory.mktemp("outside")
    proc = subprocess.run([sys.executable, "-c", PROBE], cwd=cwd, env=env, capture_output=True, text=True)
    if "No module named 'mmsim'" in proc.stderr:
        pytest.skip("mmsim is not installed in this environment (only the checkout is on the path)")
    assert proc.returncode == 0, proc.stderr
    found = json.loads(proc.stdout)
    if Path(found["package"]).resolve().parent == ROOT / "mmsim":
        pytest.skip("mmsim is installed in editable mode: its data is the checkout's")
    return found, cwd, env


def test_installed_package_has_its_data(installed):
    found, cwd, env = installed
    scene = Path(found["scene"])
    assert scene.is_file() and scene.resolve().parent != ROOT / "models" / "xr4000_puma560"
    names = sorted(Path(p).name for p in found["scenarios"])
    assert names == sorted(p.name for p in (ROOT / "scenarios").glob("*.toml"))
    assert "mmsim/py.typed" in found["files"]
    # The command runs the installed scenarios from there, and says so.
    mmsim = Path(sys.executable).parent / "mmsim"
    check = subprocess.run([str(mmsim), "check", "--duration", "1"], cwd=cwd, env=env,
                           capture_output=True, text=True)
    folder = Path(found["scenarios"][0]).parent
    lines = check.stdout.splitlines()
    assert lines[0] == f"mmsim: checking {len(names)} scenarios in {folder}/", check.stderr
    assert check.returncode == 1  # 1 s: no path is done
    assert sum(ln.startswith("INCOMPLETE") for ln in lines) == len(names)


def test_installed_metadata(installed):
    found, cwd, env = installed
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    meta = found["metadata"]
    assert meta["Name"] == [project["name"]] and meta["Version"] == [found["version"]]
    assert meta["License-Expression"] == ["MIT"] and meta["License-File"] == ["LICENSE"]
    assert meta["Requires-Python"] == [project["requires-python"]]
    assert meta["Classifier"] == project["classifiers"]
    version = subprocess.run([str(Path(sys.executable).parent / "mmsim"), "--version"], cwd=cwd, env=env,
                             capture_output=True, text=True)
    assert version.returncode == 0 and version.stdout == f"mmsim {found['version']}\n"


def test_the_pytest_plugin_and_the_junit_report_work_in_a_users_project(installed, tmp_path):
    """A project of the user's own, outside any checkout: `pytest --mmsim` finds the installed plugin by its entry
    point and fails the scenario that does not hold with its reason; `mmsim check --junit` writes its report."""
    found, cwd, env = installed
    line = '[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [0.75, -0.15, 0.95]\n'  # done in 1.4 s
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "line.toml").write_text("duration = 5.0\n" + line)
    (tmp_path / "scenarios" / "short.toml").write_text("duration = 0.3\n" + line)
    proc = subprocess.run([sys.executable, "-m", "pytest", "--mmsim", "scenarios", "--junitxml", "report.xml",
                           "-p", "no:cacheprovider"], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert proc.returncode == 1 and "1 failed, 1 passed" in proc.stdout, proc.stdout + proc.stderr
    assert "incomplete: the path was not finished by the end of the run" in proc.stdout
    assert 'name="short"' in (tmp_path / "report.xml").read_text()
    mmsim = Path(sys.executable).parent / "mmsim"
    check = subprocess.run([str(mmsim), "check", "scenarios/line.toml", "--junit", "check.xml"], cwd=tmp_path, env=env,
                           capture_output=True, text=True)
    assert check.returncode == 0 and check.stdout.splitlines()[-1] == "mmsim: 1 of 1 scenario held", check.stderr
    assert '<testcase name="line" classname="mmsim.check"' in (tmp_path / "check.xml").read_text()
