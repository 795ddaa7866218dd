"""No output is lost or put where it does not belong: outputs onto links, pipes and devices, a full disk, two
outputs on one file, an interrupted sweep, a closed or full standard output, bounds on what a video or a sweep
may ask for, an environment MuJoCo refuses. Each ends in one line and a documented exit status."""

from __future__ import annotations

import json
import os
import stat
import subprocess
import sys
import threading
from pathlib import Path

import pytest

import mmsim.sweep
from mmsim.cli import main
from mmsim.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_OUTPUT
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.sweep import SweepInterrupted, draw_trials, run_trials

REPO = Path(__file__).resolve().parent.parent
SHORT = 'duration = 0.3\n[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [3.55, -0.15, 0.95]\n'


def _short(tmp_path, name="short.toml") -> Path:
    path = tmp_path / name
    path.write_text(SHORT)
    return path


def _env() -> dict:
    return dict(os.environ, PYTHONPATH=str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", ""))


def test_a_summary_onto_a_symlink_writes_its_target_and_keeps_the_link(tmp_path):
    target = tmp_path / "real.json"
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    assert main(["run", str(_short(tmp_path)), "--summary", str(link), "--quiet"]) == 1
    assert link.is_symlink() and json.loads(target.read_text())["scenario"] == "short"


def test_a_summary_onto_a_named_pipe_is_written_through(tmp_path):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    got = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_text()), daemon=True)
    reader.start()
    assert main(["run", str(_short(tmp_path)), "--summary", str(fifo), "--quiet"]) == 1
    reader.join(30)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # still the pipe, never replaced by a regular file
    assert json.loads(got[0])["scenario"] == "short"


def test_a_full_disk_for_one_output_is_one_line_and_the_others_are_written(tmp_path, capsys):
    plot = tmp_path / "p.png"
    code = main(["run", str(_short(tmp_path)), "--summary", "/dev/full", "--plot", str(plot), "--quiet"])
    err = capsys.readouterr().err
    assert code == 1  # the run's own verdict (incomplete) comes first; the output's failure is its line
    lines = [ln for ln in err.splitlines() if "output failed" in ln]
    assert lines == ["mmsim: output failed: the summary /dev/full could not be written (No space left on device)"]
    assert "Traceback" not in err and plot.stat().st_size > 0


def test_an_output_failure_alone_is_exit_4(tmp_path, capsys):
    done = 'duration = 40\n[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [0.85, -0.15, 0.95]\n'
    path = tmp_path / "done.toml"
    path.write_text(done)
    assert main(["run", str(path), "--summary", "/dev/full", "--quiet"]) == EXIT_OUTPUT
    assert capsys.readouterr().err.count("\n") == 1


FULL_DISK = """
import resource, signal, sys
signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # writes past the limit fail with EFBIG, as on a full disk
resource.setrlimit(resource.RLIMIT_FSIZE, (60_000, 60_000))
from mmsim.cli import main
sys.exit(main(sys.argv[1:]))
"""


def test_a_recording_that_runs_out_of_room_is_one_line_and_the_summary_is_written(tmp_path):
    rrd, summary = tmp_path / "r.rrd", tmp_path / "s.json"
    path = tmp_path / "long.toml"
    path.write_text(SHORT.replace("duration = 0.3", "duration = 6"))
    proc = subprocess.run([sys.executable, "-c", FULL_DISK, "run", str(path), "--rrd", str(rrd), "--summary",
                           str(summary), "--quiet"], env=_env(), capture_output=True, text=True, timeout=300)
    assert "Traceback" not in proc.stderr, proc.stderr
    failed = [ln for ln in proc.stderr.splitlines() if "output failed" in ln]
    assert len(failed) == 1 and f"the recording {rrd} could not be written" in failed[0], proc.stderr
    assert proc.returncode == 1  # the run's own status (the path is not done in 6 s)
    assert json.loads(summary.read_text())["verdict"]["status"] == "incomplete"


@pytest.mark.parametrize("flags", [["--rrd", "same.out", "--summary", "same.out"],
                                   ["--video", "x.mp4", "--summary", "x.mp4"],
                                   ["--plot", "p.png", "--summary", "p.png"]])
def test_two_outputs_on_one_file_are_bad_input_before_the_run(tmp_path, capsys, flags, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["run", str(_short(tmp_path)), *flags]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "both write" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["short.toml"]  # nothing ran, nothing was written


def test_an_interrupted_sweep_keeps_its_finished_trials(tmp_path, capsys, monkeypatch):
    real = mmsim.sweep.run_trial
    calls = []

    def trial(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt  # Ctrl-C during the third trial
        return real(*args, **kwargs)

    monkeypatch.setattr(mmsim.sweep, "run_trial", trial)
    out = tmp_path / "t.json"
    assert main(["sweep", str(_short(tmp_path)), "--trials", "5", "--workers", "1", "--out", str(out)]) == EXIT_INTERRUPTED
    table = json.loads(out.read_text())
    assert table["interrupted"] and [r["index"] for r in table["trials"]] == [0, 1]
    assert table["unfinished_trials"] == [2, 3, 4] and table["aggregate"]["verdict"]["status"] == "interrupted"
    assert capsys.readouterr().err.splitlines()[-1].startswith("mmsim: interrupted: the sweep was interrupted")


def test_an_interrupted_pool_keeps_the_trials_that_finished(tmp_path):
    sc = with_overrides(load_scenario(_short(tmp_path)), duration=0.5)
    seen = []

    def progress(done, total):
        seen.append(done)
        raise KeyboardInterrupt  # after the first finished trial

    with pytest.raises(SweepInterrupted) as stop:
        run_trials(sc, draw_trials(sc, 24, seed=0), workers=2, progress=progress)
    rows = stop.value.rows
    assert seen == [1] and 1 <= len(rows) < 24  # the one reported, and those that were running then
    assert [r["index"] for r in rows] == sorted(r["index"] for r in rows)


def test_a_reader_that_goes_away_ends_the_check_quietly_with_its_status(tmp_path):
    a, b = _short(tmp_path, "a.toml"), _short(tmp_path, "b.toml")
    proc = subprocess.Popen([sys.executable, "-m", "mmsim", "check", str(a), str(b)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=_env(), cwd=tmp_path)
    proc.stdout.readline()  # `| head -1`
    proc.stdout.close()
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 1, err  # the check's own status: the short runs are incomplete
    assert b"Traceback" not in err and b"BrokenPipeError" not in err


def test_a_full_standard_output_is_one_line(tmp_path):
    done = tmp_path / "done.toml"
    done.write_text('duration = 40\n[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [0.85, -0.15, 0.95]\n')
    with open("/dev/full", "w") as full:
        proc = subprocess.run([sys.executable, "-m", "mmsim", "run", str(done)], stdout=full, stderr=subprocess.PIPE,
                              env=_env(), text=True, timeout=300)
    assert proc.returncode == EXIT_OUTPUT
    assert proc.stderr.strip() == "mmsim: cannot write to standard output: No space left on device"


def test_a_video_of_too_many_frames_is_refused_before_the_run(tmp_path, capsys):
    assert main(["run", str(_short(tmp_path)), "--video", str(tmp_path / "v.mp4"), "--video-speed", "1e-9"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--video" in err and "frames" in err


def test_a_sweep_of_a_billion_trials_is_refused_at_once(capsys):
    with pytest.raises(SystemExit) as e:
        main(["sweep", "line", "--trials", "1000000000"])
    assert e.value.code == 2 and "--trials" in capsys.readouterr().err


def test_a_missing_ray_is_bad_input(tmp_path, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` fails as if it were not installed
    assert main(["sweep", str(_short(tmp_path)), "--trials", "1", "--ray"]) == EXIT_BAD_INPUT
    assert "--ray needs Ray" in capsys.readouterr().err


def test_an_unknown_mujoco_gl_does_not_stop_a_run_that_renders_nothing(tmp_path):
    env = dict(_env(), MUJOCO_GL="foo")
    run = subprocess.run([sys.executable, "-m", "mmsim", "run", str(_short(tmp_path)), "--quiet"], env=env,
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 1 and "Traceback" not in run.stderr
    assert "MUJOCO_GL=foo is not an OpenGL backend" in run.stderr.splitlines()[0]
    video = subprocess.run([sys.executable, "-m", "mmsim", "run", str(_short(tmp_path)), "--video",
                            str(tmp_path / "v.mp4")], env=env, capture_output=True, text=True, timeout=300)
    assert video.returncode == 2 and video.stderr.count("\n") == 1 and "--video: MUJOCO_GL=foo" in video.stderr
