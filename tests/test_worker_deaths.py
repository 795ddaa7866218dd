"""A worker process that dies (SIGKILL as the OOM killer sends, a segfault, os._exit in a controller) costs
the task it ran, which gets `lost`'s result (sweep and compare: a `fault` row saying how it died), and the
others still run; an interrupted `mmsim compare` writes its outputs with the finished runs.

The tasks coordinate through files in a temporary folder, as in test_parallel.py; DEADLINE_S only keeps a
broken pool from hanging the suite.
"""

from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from mmsim.errors import RunError
from mmsim.output.compare_table import render
from mmsim.parallel import run_parallel

ROOT = Path(__file__).resolve().parents[1]
LINE = ROOT / "scenarios" / "line.toml"
DEADLINE_S = 120.0


def _wait_for(condition) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)


def dies_there(folder: str, k: int, parent: int, how: str) -> tuple[int, int]:
    """In a worker process: mark task k, then end the process (`kill`: SIGKILL; `exit`: os._exit(0)). In this
    one: task 0 waits until a worker process has died, so that both sides take part."""
    (Path(folder) / f"{k}.{os.getpid()}").touch()
    if os.getpid() != parent:
        if how == "kill":
            os.kill(os.getpid(), signal.SIGKILL)
        os._exit(0)
    if k == 0:
        _wait_for(lambda: any(int(p.suffix[1:]) != parent for p in Path(folder).iterdir()))
    return k, os.getpid()


def _lost(folder: str, task: tuple, reason: str) -> tuple:
    return "lost", task[0], reason


def _marks(folder: Path) -> list[int]:
    return sorted(int(p.stem) for p in folder.iterdir())


def test_a_task_whose_worker_process_is_killed_gets_lost_and_every_other_runs_once(tmp_path):
    """Every task in a worker process kills it: each costs one task, a fresh process takes the next."""
    tasks = [(k, os.getpid(), "kill") for k in range(6)]
    results = run_parallel(dies_there, str(tmp_path), tasks, workers=3, lost=_lost)
    assert len(results) == 6 and _marks(tmp_path) == list(range(6))  # each tried once, none twice
    lost = [r for r in results if r[0] == "lost"]
    assert lost and all(r[2] == "the worker process running it died (killed by signal 9, SIGKILL)" for r in lost)
    assert all(r == (k, os.getpid()) for k, r in enumerate(results) if r[0] != "lost")
    assert [r[1] if r[0] == "lost" else r[0] for r in results] == list(range(6))  # in the tasks' order
    assert multiprocessing.active_children() == []  # no worker process left behind


def test_a_worker_process_that_exits_is_told_by_its_status_and_without_lost_ends_the_call(tmp_path):
    results = run_parallel(dies_there, str(tmp_path), [(k, os.getpid(), "exit") for k in range(2)], workers=2,
                           lost=_lost)
    assert results[1] == ("lost", 1, "the worker process running it died (exited with status 0)")
    (tmp_path / "again").mkdir()
    with pytest.raises(RunError, match=r"a trial failed: the worker process running it died \(exited"):
        run_parallel(dies_there, str(tmp_path / "again"), [(k, os.getpid(), "exit") for k in range(2)], workers=2,
                     what="trial")
    assert multiprocessing.active_children() == []


CONTROLLERS = '''
import multiprocessing, os, signal, time
from pathlib import Path
from mmsim.control import Command, Controller, Tick

FOLDER = Path({folder!r})


class Dies(Controller):
    """SIGKILLs a worker process that runs it; in the command's own process, waits for one to have died."""
    telemetry_fields = ()

    def reset(self, observation):
        if multiprocessing.parent_process() is not None:
            (FOLDER / "died").touch()
            os.kill(os.getpid(), signal.SIGKILL)
        deadline = time.monotonic() + {deadline}
        while not (FOLDER / "died").exists() and time.monotonic() < deadline:
            time.sleep(0.01)

    def step(self, observation):
        return Tick(Command(0.0, 0.0, (0.0,) * 6), ())


class DiesToo(Dies):
    pass


class Slow(Dies):
    """Says it started, then takes its time (an interrupt comes while it runs)."""

    def reset(self, observation):
        (FOLDER / "slow").touch()

    def step(self, observation):
        time.sleep(0.05)
        return super().step(observation)
'''


def _controllers(tmp_path: Path) -> str:
    path = tmp_path / "ctl.py"
    path.write_text(CONTROLLERS.format(folder=str(tmp_path), deadline=DEADLINE_S))
    return str(path)


def _mmsim(*args: str, **popen) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mmsim", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=ROOT, **popen)


def _strict_json(path: Path) -> dict:
    def refuse(constant):
        raise ValueError(f"{constant} in {path}")

    return json.loads(path.read_text(), parse_constant=refuse)


def _finished(proc: subprocess.Popen) -> tuple[int, str, str]:
    out, err = proc.communicate(timeout=DEADLINE_S)
    return proc.returncode, out, err


DIED = "the worker process running it died (killed by signal 9, SIGKILL)"


def test_sweep_keeps_every_trial_when_a_worker_process_is_killed(tmp_path):
    ctl = _controllers(tmp_path)
    out, junit = tmp_path / "sweep.json", tmp_path / "sweep.xml"
    status, _, err = _finished(_mmsim("sweep", str(LINE), "--trials", "3", "--workers", "2", "--duration", "0.3",
                                      "--controller", f"{ctl}:Dies", "--out", str(out), "--junit", str(junit)))
    assert status == 3, err
    assert "Traceback" not in err and err.splitlines()[-1].endswith(f"fault: {DIED}")
    trials = _strict_json(out)["trials"]
    assert [t["index"] for t in trials] == [0, 1, 2]
    dead = [t for t in trials if t["verdict"]["status"] == "fault"]
    assert dead and all(t["verdict"]["reason"] == DIED for t in dead)
    assert len(dead) < 3 and {tuple(t) for t in trials} == {tuple(trials[0])}  # the same keys, in one order
    assert junit.exists()


def test_compare_keeps_its_table_when_a_worker_process_is_killed(tmp_path):
    ctl = _controllers(tmp_path)
    out = tmp_path / "compare.json"
    status, _, err = _finished(_mmsim("compare", str(LINE), "--controllers", f"{ctl}:Dies,{ctl}:DiesToo",
                                      "--duration", "0.3", "--workers", "2", "--out", str(out)))
    assert status == 3, err
    assert "Traceback" not in err and err.splitlines()[-1].endswith(f"fault: {DIED}")
    runs = _strict_json(out)["runs"]
    assert sorted(r["verdict"]["status"] for r in runs) == ["fault", "incomplete"]
    assert next(r for r in runs if r["verdict"]["status"] == "fault")["verdict"]["reason"] == DIED
    assert list(runs[0]) == list(runs[1])  # a dead run's row has the keys of a run's


def test_an_interrupted_compare_writes_its_outputs_with_the_finished_runs(tmp_path):
    ctl = _controllers(tmp_path)
    out, plot = tmp_path / "compare.json", tmp_path / "compare.png"
    proc = _mmsim("compare", str(LINE), "--controllers", f"guarded,{ctl}:Slow", "--duration", "5", "--workers",
                  "1", "--out", str(out), "--plot", str(plot))
    _wait_for(lambda: (tmp_path / "slow").exists() or proc.poll() is not None)  # guarded has finished
    proc.send_signal(signal.SIGTERM)
    status, _, err = _finished(proc)
    assert status == 130, err
    assert err.splitlines()[-1].startswith("mmsim: interrupted: the comparison was interrupted (Ctrl-C or SIGTERM) "
                                           "after 1 of 2 runs")
    payload = _strict_json(out)
    assert payload["interrupted"] and payload["exit_status"] == 130 and plot.stat().st_size > 0
    guarded, slow = payload["runs"]
    assert guarded["verdict"]["status"] != "interrupted" and guarded["sim_time_s"] == 5.0
    assert slow["verdict"]["status"] == "interrupted" and slow["verdict"]["reason"].startswith("not run: ")
    assert list(guarded) == list(slow)
    assert "| **interrupted**: not run |" in render(payload, "markdown")
    assert ",interrupted,not run: the comparison was interrupted" in render(payload, "csv")
