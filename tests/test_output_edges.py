"""Outputs at their edges: an output onto the scenario file it reads (by any name), a disk that fills while the
recording is written, a full disk for the outputs of sweep, compare and check, and a controller that changes
the working folder during the run. Each ends in one line and a documented exit status, nothing lost."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mmsim.cli import main
from mmsim.errors import EXIT_BAD_INPUT, EXIT_OUTPUT

REPO = Path(__file__).resolve().parent.parent
PATH = '[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [{x}, -0.15, 0.95]\n'
SHORT = "duration = 0.3\n" + PATH.format(x=3.55)  # incomplete in 0.3 s
DONE = "duration = 40\n" + PATH.format(x=0.85)  # completes: a run that holds, exit 0 but for its outputs


def _scenario(tmp_path: Path, text: str = SHORT, name: str = "in.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def _mount_tmpfs(folder: Path, size: str) -> None:
    """A small tmpfs at folder (skip unless root and mount works)."""
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    folder.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(folder)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs: {proc.stderr.strip()}")


@pytest.fixture
def small_disk(tmp_path):
    folder = tmp_path / "small"
    _mount_tmpfs(folder, "200k")  # a 1 s run's recording is about 340 kB
    yield folder
    subprocess.run(["umount", "-l", str(folder)], capture_output=True)


# --- an output onto the scenario file --------------------------------------------------------------------

def _links(tmp_path: Path, scenario: Path) -> None:
    os.symlink(scenario, tmp_path / "link.json")
    os.symlink(scenario, tmp_path / "link.png")
    os.symlink(scenario, tmp_path / "link.mp4")
    os.link(scenario, tmp_path / "hard.png")
    os.link(scenario, tmp_path / "hard.xml")
    os.link(scenario, tmp_path / "hard.md")


@pytest.mark.parametrize("argv, flag", [
    (["run", "in.toml", "--summary", "in.toml"], "--summary"),
    (["run", "in.toml", "--rrd", "./in.toml"], "--rrd"),
    (["run", "in.toml", "--summary", "link.json"], "--summary"),
    (["run", "in.toml", "--plot", "hard.png"], "--plot"),
    (["run", "in.toml", "--video", "link.mp4"], "--video"),
    (["sweep", "in.toml", "--trials", "1", "--workers", "1", "--out", "in.toml"], "--out"),
    (["sweep", "in.toml", "--trials", "1", "--workers", "1", "--junit", "hard.xml"], "--junit"),
    (["sweep", "in.toml", "--trials", "1", "--workers", "1", "--plot", "link.png"], "--plot"),
    (["check", "in.toml", "--junit", "in.toml"], "--junit"),
    (["compare", "in.toml", "--controllers", "guarded", "--workers", "1", "--out", "hard.md"], "--out"),
    (["compare", "in.toml", "--controllers", "guarded", "--workers", "1", "--plot", "link.png"], "--plot"),
])
def test_an_output_onto_the_scenario_file_is_bad_input_before_the_run(tmp_path, monkeypatch, capsys, argv, flag):
    scenario = _scenario(tmp_path)
    _links(tmp_path, scenario)
    before = sorted(p.name for p in tmp_path.iterdir())
    monkeypatch.chdir(tmp_path)
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mmsim: {flag} ") and "is the scenario file" in err, err
    assert scenario.read_text() == SHORT  # the scenario is kept
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing ran, nothing was written


# --- a disk that fills while the recording is written ----------------------------------------------------

def test_a_disk_that_fills_during_the_recording_is_one_line_and_the_summary_is_written(tmp_path, small_disk):
    scenario, summary, rrd = _scenario(tmp_path), tmp_path / "s.json", small_disk / "r.rrd"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(REPO), os.environ.get("PYTHONPATH"))))}
    try:  # (this checkout's mmsim, whatever is installed)
        proc = subprocess.run([sys.executable, "-m", "mmsim", "run", str(scenario), "--duration", "1", "--quiet",
                               "--rrd", str(rrd), "--summary", str(summary)], cwd=tmp_path, capture_output=True,
                              text=True, timeout=120, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail("mmsim run hung on the full disk (in rerun's flush)")
    failed = [ln for ln in proc.stderr.splitlines() if "output failed" in ln]
    assert len(failed) == 1 and f"the recording {rrd} could not be written" in failed[0], proc.stderr
    assert "(the disk is full)" in failed[0] and "Traceback" not in proc.stderr
    assert proc.returncode == 1  # the run's own verdict (incomplete) comes first
    assert json.loads(summary.read_text())["verdict"]["status"] == "incomplete"


# --- a full disk for the outputs of sweep, compare and check ---------------------------------------------

@pytest.mark.parametrize("argv, what", [
    (["sweep", "done.toml", "--trials", "1", "--workers", "1", "--out", "full.json", "--plot", "ok.png"],
     "the trials table"),
    (["sweep", "done.toml", "--trials", "1", "--workers", "1", "--junit", "full.xml", "--out", "ok.json"],
     "the JUnit report"),
    (["compare", "done.toml", "--controllers", "guarded", "--workers", "1", "--out", "full.md", "--plot", "ok.png"],
     "the table"),
    (["compare", "done.toml", "--controllers", "guarded", "--workers", "1", "--plot", "full.png", "--out", "ok.md"],
     "the plot"),
    (["check", "done.toml", "--junit", "full.xml"], "the JUnit report"),
])
def test_an_output_on_a_full_disk_is_one_line_the_others_written_and_exit_4(tmp_path, monkeypatch, capsys, argv,
                                                                             what):
    if not os.path.exists("/dev/full"):
        pytest.skip("no /dev/full")
    _scenario(tmp_path, DONE, "done.toml")
    full = next(a for a in argv if a.startswith("full."))
    os.symlink("/dev/full", tmp_path / full)  # written through: No space left on device
    monkeypatch.chdir(tmp_path)
    assert main(argv) == EXIT_OUTPUT
    err = capsys.readouterr().err
    failed = [ln for ln in err.splitlines() if "output failed" in ln]
    assert failed == [f"mmsim: output failed: {what} {tmp_path / full} could not be written (No space left on "
                      "device)"], err
    assert "Traceback" not in err
    assert all((tmp_path / a).stat().st_size > 0 for a in argv if a.startswith("ok."))


# --- a controller that changes the working folder --------------------------------------------------------

CHDIR = '''
import os
from mmsim.control import Command, Controller, Tick

class Chdir(Controller):
    telemetry_fields = ()

    def reset(self, observation):
        pass

    def step(self, observation):
        os.chdir(os.environ["MMSIM_ELSEWHERE"])
        return Tick(Command(0.0, 0.0, (0.0,) * 6), ())
'''


def test_outputs_stay_where_the_command_started_when_the_controller_changes_folder(tmp_path, monkeypatch):
    here, elsewhere = tmp_path / "here", tmp_path / "elsewhere"
    here.mkdir()
    elsewhere.mkdir()
    (here / "moving.py").write_text(CHDIR)
    scenario = _scenario(here)
    monkeypatch.setenv("MMSIM_ELSEWHERE", str(elsewhere))
    monkeypatch.chdir(here)
    main(["run", str(scenario), "--controller", "moving:Chdir", "--quiet", "--summary", "s.json", "--rrd", "r.rrd"])
    assert os.getcwd() == str(elsewhere)  # the controller did move
    assert (here / "s.json").is_file() and (here / "r.rrd").is_file()
    assert list(elsewhere.iterdir()) == []


# --- outputs named as folders, onto a controller's file, through pipes; a bad controller keeps the files ---

BASE_CONTROLLER = '''
import sys
from mmsim.control import Command, Controller, Tick

class Still(Controller):
    telemetry_fields = ()

    def reset(self, observation):
        pass

    def step(self, observation):
        return Tick(Command(0.0, 0.0, (0.0,) * 6), ())

class ClosesStdout(Still):
    def reset(self, observation):
        sys.stdout.close()
'''


@pytest.mark.parametrize("argv, flag", [
    (["run", "in.toml", "--summary", "in.toml/"], "--summary"),  # the scenario, through a trailing slash
    (["run", "in.toml", "--summary", "new/"], "--summary"),  # a folder's name that is no folder
    (["check", "in.toml", "--junit", "in.toml/"], "--junit"),
    (["sweep", "in.toml", "--trials", "1", "--workers", "1", "--out", "new/"], "--out"),
])
def test_an_output_named_as_a_folder_is_bad_input_before_the_run(tmp_path, monkeypatch, capsys, argv, flag):
    """A trailing slash is a folder's name: refused (it got past the scenario-file check and replaced the
    scenario, or was written as the file `new`)."""
    scenario = _scenario(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(argv) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and f"{flag} " in err and "ends with a slash" in err, err
    assert scenario.read_text() == SHORT and sorted(p.name for p in tmp_path.iterdir()) == ["in.toml"]


@pytest.mark.parametrize("flag", ["--summary", "--rrd"])
def test_an_output_onto_the_controllers_file_is_bad_input_and_a_bad_controller_empties_no_file(
        tmp_path, monkeypatch, capsys, flag):
    _scenario(tmp_path)
    (tmp_path / "mine.py").write_text(BASE_CONTROLLER)
    monkeypatch.chdir(tmp_path)
    assert main(["run", "in.toml", "--quiet", "--controller", "mine.py:Still", flag, "mine.py"]) == EXIT_BAD_INPUT
    assert "is the controller's file" in capsys.readouterr().err and (tmp_path / "mine.py").read_text() == BASE_CONTROLLER
    (tmp_path / "old.rrd").write_bytes(b"x" * 1000)  # a recording of an earlier run
    for bad in ("nosuch:X", "mine.py:Missing", f"{tmp_path / 'in.toml'}:X"):
        assert main(["run", "in.toml", "--quiet", "--controller", bad, "--rrd", "old.rrd"]) == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and "Traceback" not in err, err
        assert (tmp_path / "old.rrd").read_bytes() == b"x" * 1000  # not emptied by the recorder's sink
    assert "is not a Python file" in err  # a scenario file given as the controller's module


def test_an_output_through_a_pipe_is_written_through_and_a_closed_stdout_is_quiet(tmp_path):
    """--summary /dev/stdout with stdout a pipe (it resolved to /proc/self/fd/pipe:[N], exit 4), and a controller
    that closes sys.stdout (mmsim's own traceback)."""
    scenario = _scenario(tmp_path)
    (tmp_path / "mine.py").write_text(BASE_CONTROLLER)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, (str(REPO), os.environ.get("PYTHONPATH"))))}
    proc = subprocess.run([sys.executable, "-m", "mmsim", "run", str(scenario), "--quiet", "--summary", "/dev/stdout"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 1 and json.loads(proc.stdout)["verdict"]["status"] == "incomplete", proc.stderr
    proc = subprocess.run([sys.executable, "-m", "mmsim", "run", str(scenario), "--controller", "mine.py:ClosesStdout",
                           "--summary", "s.json"], cwd=tmp_path, capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr
    assert json.loads((tmp_path / "s.json").read_text())["verdict"]["status"] == "incomplete"


def test_a_symlink_that_loops_or_leads_nowhere_and_a_name_too_long_are_bad_input_before_the_run(
        tmp_path, monkeypatch, capsys):
    _scenario(tmp_path)
    os.symlink("loop.json", tmp_path / "loop.json")
    os.symlink(tmp_path / "no" / "where.json", tmp_path / "nowhere.json")
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    for target, words in (("loop.json", "is a symlink that loops"), ("nowhere.json", "does not exist"),
                          ("x" * 300 + ".json", "longer than the 255 bytes")):
        assert main(["run", "in.toml", "--quiet", "--summary", target]) == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and words in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_a_sigterm_while_the_run_is_set_up_is_an_interrupt(tmp_path, monkeypatch, capsys):
    """Exit 130 with its line, as Ctrl-C (it was 143 and silent before the run loop)."""
    import signal

    import mmsim.scenario.loader as loader

    scenario = _scenario(tmp_path)
    load = loader.load_scenario

    def load_then_term(path, *args, **kwargs):
        os.kill(os.getpid(), signal.SIGTERM)
        return load(path, *args, **kwargs)

    class Unhandled(Exception):
        pass

    def unhandled(signum, frame):  # what the test gets if the command left SIGTERM to this (not to its own)
        raise Unhandled

    monkeypatch.setattr(loader, "load_scenario", load_then_term)
    old = signal.signal(signal.SIGTERM, unhandled)
    try:
        assert main(["run", str(scenario), "--quiet", "--summary", str(tmp_path / "s.json")]) == 130
    finally:
        signal.signal(signal.SIGTERM, old)
    assert "interrupted" in capsys.readouterr().err


def test_an_mp4_onto_a_pipe_is_bad_input_before_the_run(tmp_path, monkeypatch, capsys):
    """An MP4 is written with seeks back into the file: onto a named pipe it was two tracebacks after the run and
    no summary; now exit 2 before it (a GIF may go to a pipe)."""
    import threading

    _scenario(tmp_path)
    fifo = tmp_path / "v.mp4"
    os.mkfifo(fifo)
    reader = os.open(fifo, os.O_RDONLY | os.O_NONBLOCK)  # someone reads it (without, a writer would wait forever)
    done = threading.Event()

    def drain() -> None:
        while not done.is_set():
            try:
                os.read(reader, 1 << 16)
            except BlockingIOError:
                done.wait(0.01)

    thread = threading.Thread(target=drain, daemon=True)
    thread.start()
    monkeypatch.chdir(tmp_path)
    try:
        code = main(["run", "in.toml", "--quiet", "--duration", "0.3", "--video", "v.mp4", "--summary", "s.json"])
    finally:
        done.set()
        thread.join()
        os.close(reader)
    assert code == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "needs a regular file" in err, err
    assert not (tmp_path / "s.json").exists()
