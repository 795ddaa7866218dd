"""The command line: exit statuses, one-line errors, the summary JSON, and what a person sees."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from rerun.chunk import RrdReader

from mmsim.cli import main

ROOT = Path(__file__).resolve().parent.parent
LINE = ROOT / "scenarios" / "line.toml"
# DESIGN.md's summary keys, dotted.
SUMMARY_KEYS = (
    "scenario", "controller", "ik", "seed", "sim_time_s", "wall_time_s", "physics_steps",
    "workspace.violations", "workspace.min_margin_m", "workspace.P_min_m", "workspace.P_max_m",
    "tracking.max_rho_A_m", "tracking.max_rho_B_m", "progress.fraction", "progress.completed",
)


def _get(d: dict, dotted: str):
    for key in dotted.split("."):
        d = d[key]
    return d


def test_run_writes_the_summary(tmp_path, capsys):
    out = tmp_path / "summary.json"
    assert main(["run", str(LINE), "--summary", str(out), "--seed", "3"]) == 0
    summary = json.loads(out.read_text())
    for key in SUMMARY_KEYS:
        _get(summary, key)
    assert summary["scenario"] == "line" and summary["controller"] == "guarded" and summary["ik"] == "analytic"
    assert summary["seed"] == 3
    assert summary["workspace"]["violations"] == 0 and summary["progress"]["completed"] is True
    assert summary["physics_steps"] == pytest.approx(summary["sim_time_s"] / 0.001 + 1, abs=1)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp-")]  # written atomically
    printed = capsys.readouterr().out
    assert "line [guarded, ik analytic]: completed" in printed
    assert "real-time factor" in printed and "min margin" in printed and "max rho_A" in printed


def test_duration_override_and_failed_task_exit_1(tmp_path):
    out = tmp_path / "s.json"
    assert main(["run", str(LINE), "--duration", "5", "--summary", str(out), "--quiet"]) == 1
    summary = json.loads(out.read_text())
    assert summary["sim_time_s"] == pytest.approx(5.0, abs=0.011)
    assert not summary["progress"]["completed"] and 0.0 < summary["progress"]["fraction"] < 0.5


def test_violation_exits_1(tmp_path):
    scenario = ROOT / "scenarios" / "base_stuck.toml"
    assert main(["run", str(scenario), "--controller", "paper", "--quiet", "--duration", "30"]) == 1


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


BAD_INPUTS = {
    "syntax": ("[path\ntype = 'line'", ": invalid TOML"),
    "unknown_key": ("[path]\ntype='line'\nstart=[0.55,-0.15,0.95]\nend=[3,0,0.95]\n[gains]\nk_a = 1.0", "gains.k_a"),
    "negative_gain": ("[path]\ntype='line'\nstart=[0.55,-0.15,0.95]\nend=[3,0,0.95]\n[gains]\nk_A = -1.0", "gains.k_A"),
    "nan": ("[path]\ntype='line'\nstart=[0.55,-0.15,0.95]\nend=[3,0,0.95]\n[gains]\ngamma = nan", "gains.gamma"),
    "unreachable_height": ("[path]\ntype='line'\nstart=[0.55,-0.15,2.5]\nend=[3,0,2.5]", "path."),
    "rates": ("[path]\ntype='line'\nstart=[0.55,-0.15,0.95]\nend=[3,0,0.95]\n[rates]\nctrl_dt=0.0025", "rates.ctrl_dt"),
}


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_scenario_exits_2_with_one_line(tmp_path, capsys, case):
    text, field = BAD_INPUTS[case]
    path = _write(tmp_path, text)
    summary = tmp_path / "summary.json"
    assert main(["run", str(path), "--summary", str(summary)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mmsim: {path}")
    assert field in err
    assert not summary.exists()  # nothing half-written


def test_missing_file_and_bad_usage_exit_2(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    assert "file not found" in capsys.readouterr().err
    assert main(["run", str(LINE), "--controller", "magic"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "unknown controller 'magic'" in err
    with pytest.raises(SystemExit) as e:
        main(["run", str(LINE), "--ik", "magic"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "invalid choice" in err
    assert main(["run", str(LINE), "--summary", str(tmp_path / "no" / "dir" / "s.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_simulation_fault_exits_3_with_the_time(tmp_path, capsys):
    from test_verdicts import NAN_AFTER_1_S

    module = tmp_path / "nan_after.py"
    module.write_text(NAN_AFTER_1_S)
    out = tmp_path / "s.json"
    assert main(["run", str(LINE), "--summary", str(out), "--quiet", "--duration", "3", "--controller",
                 f"{module}:NaNAfter1s"]) == 3
    err = capsys.readouterr().err
    assert "simulation fault at t = 1.0" in err
    summary = json.loads(out.read_text())
    assert summary["fault"]["sim_time_s"] == pytest.approx(1.0, abs=0.02)


def test_check_runs_named_scenarios(capsys):
    code = main(["check", str(LINE), str(ROOT / "scenarios" / "sharp_turn.toml"), "--duration", "40"])
    lines = capsys.readouterr().out.splitlines()
    assert code == 0 and len(lines) == 3 and all(ln.startswith("ok") for ln in lines[:2])
    assert lines[2] == "mmsim: 2 of 2 scenarios held"


def test_help_explains_every_flag():
    import argparse

    from mmsim.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert set(sub.choices) == {"run", "check", "sweep", "compare"}
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.option_strings and action.dest != "help":
                assert action.help and len(action.help) > 10, f"{name} {action.option_strings} has no help"
        text = p.format_help()
        for action in p._actions:
            for opt in action.option_strings:
                assert opt in text


def test_no_progress_bar_in_a_log(tmp_path):
    """Run as a subprocess with stderr to a pipe (not a terminal): no carriage-return progress bar."""
    proc = subprocess.run([sys.executable, "-m", "mmsim", "run", str(LINE), "--duration", "3"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 1  # the path is not completed in 3 s
    assert "\r" not in proc.stderr and "#" not in proc.stderr
    assert "line [guarded, ik analytic]" in proc.stdout


def test_interrupt_finishes_the_recording_and_the_summary_then_exits_130(tmp_path):
    """SIGINT (Ctrl-C) and SIGTERM mid-run: status 130, the summary says so, the .rrd is valid and holds
    the frames logged up to the interruption."""
    import signal
    import time

    long = tmp_path / "long.toml"
    long.write_text("duration = 400.0\n[path]\ntype = 'line'\nstart = [0.55, -0.15, 0.95]\nend = [60.0, -0.15, 0.95]\n")
    for sig in (signal.SIGINT, signal.SIGTERM):
        rrd, summary = tmp_path / f"{sig.name}.rrd", tmp_path / f"{sig.name}.json"
        proc = subprocess.Popen([sys.executable, "-m", "mmsim", "run", str(long), "--rrd", str(rrd),
                                 "--summary", str(summary), "--quiet"], cwd=ROOT,
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 60
        while not rrd.exists() and time.monotonic() < deadline:  # the recording has started
            time.sleep(0.05)
        time.sleep(1.0)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err
        assert "interrupted at t =" in err
        s = json.loads(summary.read_text())
        assert s["interrupted"] is True and 0.0 < s["sim_time_s"] < 400.0
        last = 0.0  # the last frame in the file [s of sim_time]
        for chunk in RrdReader(str(rrd)).stream().collect().stream():
            batch = chunk.to_record_batch()
            if not chunk.is_static and "sim_time" in batch.schema.names:
                last = max([last] + [t.total_seconds() for t in batch.column("sim_time").to_pylist()])
        assert s["sim_time_s"] - 1.0 < last <= s["sim_time_s"]
        verify = subprocess.run([str(Path(sys.executable).parent / "rerun"), "rrd", "verify", str(rrd)],
                                capture_output=True, text=True)
        assert verify.returncode == 0, verify.stderr
