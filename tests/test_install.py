"""The installed package (not this checkout) finds its model and the shipped scenarios.

The rest of the suite imports mmsim from the checkout; this test runs Python from an empty folder, so
it sees what `pip install .` put in site-packages (as CI and the README install it).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PROBE = (
    "import mmsim, mmsim.model.robot, mmsim.cli.check_command; "
    "print(mmsim.__file__); print(mmsim.model.robot.scene_path()); print(len(mmsim.cli.check_command.shipped_scenarios()))"
)


def test_installed_package_has_its_data(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    proc = subprocess.run([sys.executable, "-c", PROBE], cwd=tmp_path, env=env, capture_output=True, text=True)
    if "No module named 'mmsim'" in proc.stderr:
        pytest.skip("mmsim is not installed in this environment (only the checkout is on the path)")
    assert proc.returncode == 0, proc.stderr
    package, scene, n_scenarios = proc.stdout.split("\n")[:3]
    if Path(package).resolve().parent == ROOT / "mmsim":
        pytest.skip("mmsim is installed in editable mode: its data is the checkout's")
    assert Path(scene).is_file() and Path(scene).resolve().parent != ROOT / "models" / "xr4000_puma560"
    assert int(n_scenarios) == len(list((ROOT / "scenarios").glob("*.toml")))
    # And the command runs a shipped scenario from there.
    mmsim = Path(sys.executable).parent / "mmsim"
    check = subprocess.run([str(mmsim), "check", "--duration", "3"], cwd=tmp_path, env=env,
                           capture_output=True, text=True)
    assert check.returncode == 1 and check.stdout.count("\n") == int(n_scenarios), check.stderr  # 3 s: not done
