"""Every output file gets the permissions the user's umask gives any new file, as `open()` would.

The atomic writes go through a temporary file, which mkstemp creates 0600; without the chmod these files
would be unreadable to CI's artefact collectors and to other users.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from mmsim.cli import main
from mmsim.output.files import write_atomic

ROOT = Path(__file__).resolve().parent.parent
UMASKS = (0o002, 0o027)  # neither gives 0600


@pytest.fixture(params=UMASKS, ids=lambda m: f"umask{m:03o}")
def umask(request):
    old = os.umask(request.param)
    try:
        yield request.param
    finally:
        os.umask(old)


def _mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def test_write_atomic_gives_the_umask_mode_also_when_replacing(tmp_path, umask):
    target = tmp_path / "out.json"
    target.write_bytes(b"old")
    target.chmod(0o600)
    write_atomic(target, lambda f: f.write(b"new"))
    assert target.read_bytes() == b"new" and _mode(target) == 0o666 & ~umask


def test_run_outputs_summary_plot_and_recording(tmp_path, umask):
    out = {flag: tmp_path / f"out{ext}" for flag, ext in (("--summary", ".json"), ("--plot", ".png"),
                                                             ("--rrd", ".rrd"))}
    args = ["run", str(ROOT / "scenarios" / "line.toml"), "--duration", "0.2", "--quiet"]
    assert main(args + [str(a) for kv in out.items() for a in kv]) == 1  # 0.2 s: the path is not done
    assert {flag: _mode(p) for flag, p in out.items()} == dict.fromkeys(out, 0o666 & ~umask)


def test_sweep_table(tmp_path, umask):
    out = tmp_path / "trials.json"
    args = ["sweep", str(ROOT / "scenarios" / "line.toml"), "--trials", "1", "--workers", "1", "--duration", "0.2"]
    assert main(args + ["--out", str(out)]) == 1
    assert _mode(out) == 0o666 & ~umask
