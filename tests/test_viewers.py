"""Streaming a run to rerun for real: real `rerun` processes receive it (`--connect`, `--serve`), a viewer that
cannot be had is exit 2 with one line before the run (`--spawn` without a display, `--connect` to a dead port
or a malformed URL, `--serve` on a busy port), and a viewer that goes away mid-run costs one warning while the
`.rrd` keeps every frame. No mocks: the viewer is rerun's own binary."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

from mmsim.cli import main
from mmsim.errors import UsageError
from mmsim.output.recording.viewers import answers, parse_viewer_url, rerun_executable, spawn_viewer

ROOT = Path(__file__).resolve().parents[1]
LINE = ROOT / "scenarios" / "line.toml"
RERUN = rerun_executable()
FRAMES_2S = 100  # a 2 s run logged at 50 Hz
FIGURE4 = ("/plots/tracking", "/plots/shoulder_wrist", "/plots/projected", "/plots/separation")
pytestmark = [pytest.mark.skipif(RERUN is None, reason="no rerun binary (rerun-sdk ships one)"),
              # `rerun --save` stopped by SIGINT leaves its file without the footer; it reads whole all the same
              pytest.mark.filterwarnings("ignore:RRD file has no footer")]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_until(condition, timeout_s: float = 20.0) -> bool:
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


class RerunProcess:
    """A rerun process of the test's own, in its own session, stopped with SIGINT (then SIGKILL)."""

    def __init__(self, *args: str, port: int):
        self.port = port
        self.proc = subprocess.Popen([RERUN, *args], stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.DEVNULL, start_new_session=True)
        assert wait_until(lambda: answers("127.0.0.1", port, 0.2)), "rerun did not start listening"

    def stop(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()


@pytest.fixture
def saving_viewer(tmp_path):
    """`rerun --port P --save FILE`: a viewer's gRPC server that writes what it receives to FILE."""
    port, out = free_port(), tmp_path / "received.rrd"
    viewer = RerunProcess("--port", str(port), "--save", str(out), port=port)
    yield viewer, out
    viewer.stop()


def mmsim(*args: str, env: dict | None = None, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "mmsim", "run", *args], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env, **kw)


def entities(path: Path) -> dict[str, dict]:
    """Entity -> {"static": components logged static, "rows": temporal rows, "components": their names}."""
    from rerun.chunk import RrdReader

    out: dict[str, dict] = {}
    for chunk in RrdReader(str(path)).stream().collect().stream():
        e = out.setdefault(chunk.entity_path, {"static": set(), "rows": 0, "components": set()})
        names = set(chunk.to_record_batch().schema.names)
        if chunk.is_static:
            e["static"] |= names
        else:
            e["rows"] += chunk.to_record_batch().num_rows
            e["components"] |= names
    return out


def assert_whole_run(rec: dict[str, dict], frames: int) -> None:
    """The transforms, the paths and Figure 4's scalars of every frame."""
    assert rec["/world/robot/base"]["rows"] == frames
    assert "Transform3D:translation" in rec["/world/robot/base"]["components"]
    assert "LineStrips3D:strips" in rec["/world/path/desired"]["static"]
    for trail in ("/world/trails/base", "/world/trails/base_reference", "/world/trails/wrist"):
        assert rec[trail]["rows"] == frames, trail
    for panel in FIGURE4:
        assert rec[panel]["rows"] == frames and "Scalars:scalars" in rec[panel]["components"], panel


# ------------------------------------------------------------------------------------------------
def test_connect_streams_the_whole_run_to_a_real_viewer(saving_viewer):
    viewer, received = saving_viewer
    proc = mmsim(str(LINE), "--duration", "2", "--quiet", "--connect", f"rerun+http://127.0.0.1:{viewer.port}/proxy")
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err  # the line is not finished in 2 s
    assert err.splitlines() == [ln for ln in err.splitlines() if ln.startswith("mmsim: ")], "rerun's own lines leaked"
    assert len(err.splitlines()) == 1 and "incomplete" in err
    viewer.stop()  # the file is whole once the viewer has closed it
    assert_whole_run(entities(received), FRAMES_2S)


def test_connect_to_a_dead_port_fails_fast_before_the_run(tmp_path):
    port = free_port()  # nothing listens there
    summary = tmp_path / "s.json"
    t0 = time.monotonic()
    proc = mmsim(str(LINE), "--connect", str(port), "--summary", str(summary))
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith(f"mmsim: --connect rerun+http://127.0.0.1:{port}/proxy: ")
    assert "no rerun viewer answers" in err and "--serve" in err
    assert time.monotonic() - t0 < 15.0 and not summary.exists()


@pytest.mark.parametrize("url", ["not-a-url", "http://127.0.0.1:9876/proxy", "rerun+http://127.0.0.1:9876",
                                 "rerun+http://127.0.0.1:99999/proxy", "rerun+http://:9876/proxy", "70000"])
def test_malformed_connect_url_exits_2_with_one_line(capsys, url):
    assert main(["run", str(LINE), "--connect", url]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("mmsim: --connect ") and "Traceback" not in err


def test_viewer_urls():
    assert parse_viewer_url("").url == "rerun+http://127.0.0.1:9876/proxy"
    assert (parse_viewer_url("9877").host, parse_viewer_url("9877").port) == ("127.0.0.1", 9877)
    v = parse_viewer_url("rerun+http://example.org/proxy")
    assert (v.host, v.port) == ("example.org", 9876)
    assert parse_viewer_url("rerun://example.org/proxy").port == 443
    with pytest.raises(UsageError):
        parse_viewer_url("rerun+http://127.0.0.1:9876/other")


@pytest.mark.skipif(answers("127.0.0.1", 9876, 0.2), reason="a viewer listens on 9876: --spawn would use it")
def test_spawn_without_a_display_exits_2_before_the_run(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")}
    summary = tmp_path / "s.json"
    proc = mmsim(str(LINE), "--spawn", "--summary", str(summary), env=env)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 2 and out == "" and not summary.exists()
    assert err.count("\n") == 1 and err.startswith("mmsim: --spawn: no display")
    assert "--serve" in err and "--rrd" in err  # what to use instead


def test_spawned_viewer_that_cannot_open_a_window_is_a_usage_error():
    """A display that does not exist: rerun's viewer starts, listens, fails to open its window, exits; spawn
    says why (rerun's own reason) and leaves nothing listening."""
    port = free_port()
    env = {k: v for k, v in os.environ.items() if k not in ("WAYLAND_DISPLAY", "WAYLAND_SOCKET")}
    env["DISPLAY"] = ":4711"
    with pytest.raises(UsageError, match=r"--spawn: the rerun viewer could not start \(.+\); use --serve"):
        spawn_viewer(port=port, env=env)
    assert not answers("127.0.0.1", port, 0.2)


def test_viewer_gone_mid_run_warns_once_and_the_file_keeps_everything(tmp_path):
    from mmsim.output.recording import make_recorder
    from mmsim.paths import Line
    from mmsim.scenario.types import Scenario
    from mmsim.sim.runner import Runner

    port = free_port()
    viewer = RerunProcess("--serve-grpc", "--port", str(port), port=port)
    warnings: list[str] = []
    rrd = tmp_path / "kept.rrd"
    rec = make_recorder(str(rrd), spawn=False, connect=str(port), warn=warnings.append)

    def kill_viewer_at_1s(t, duration):
        if t >= 1.0 and viewer.proc.poll() is None:
            viewer.stop()
            time.sleep(1.6)  # the watch probes every 0.5 s and needs two misses

    sc = Scenario(name="gone", source="", path=Line((0.55, -0.15, 0.95), (6.0, 1.0, 0.95)), duration=3.0)
    try:
        result = Runner(sc, controller="paper", recorder=rec, progress=kill_viewer_at_1s).run()
    finally:
        viewer.stop()
    assert result.fault is None and not result.interrupted
    assert len(warnings) == 1 and f"rerun+http://127.0.0.1:{port}/proxy went away at t = 1." in warnings[0]
    assert str(rrd) in warnings[0]
    assert_whole_run(entities(rrd), 150)


def test_serve_serves_the_page_and_the_data_until_interrupted(tmp_path):
    proc = mmsim(str(LINE), "--duration", "2", "--quiet", "--serve", "0", start_new_session=True)
    try:
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if "still serving" in line:
                break
        assert lines[0].startswith("mmsim: serving the run to rerun's web viewer: open http://127.0.0.1:"), lines
        page = lines[0].split("open ", 1)[1].strip()
        with urllib.request.urlopen(page, timeout=10) as r:
            assert r.status == 200 and b"<html" in r.read().lower()
        grpc_url = urllib.parse.parse_qs(urllib.parse.urlsplit(page).query)["url"][0]
        # A second rerun takes the served data, as the web viewer would, and saves it.
        port, received = free_port(), tmp_path / "served.rrd"
        client = RerunProcess("--connect", grpc_url, "--port", str(port), "--save", str(received), port=port)
        assert wait_until(lambda: received.exists() and received.stat().st_size > 100_000)
        time.sleep(1.0)
        client.stop()
        assert_whole_run(entities(received), FRAMES_2S)
        assert proc.poll() is None, "it keeps serving after the run"
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 1, err  # the run's own status (incomplete), not 130
    assert err.splitlines() == ["mmsim: incomplete: the path was not finished by the end of the run "
                                "(t = 2.0 s, 6 % of the path)"]


def test_serve_on_a_busy_port_exits_2(capsys):
    with socket.socket() as s:
        s.bind(("0.0.0.0", 0))
        s.listen()
        port = s.getsockname()[1]
        assert main(["run", str(LINE), "--serve", str(port)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"mmsim: --serve {port}: cannot listen")


XVFB = shutil.which("Xvfb")


@pytest.mark.skipif(XVFB is None, reason="no Xvfb (apt-get install xvfb) to give the viewer a display")
def test_spawn_opens_a_viewer_that_receives_the_whole_run(tmp_path, monkeypatch):
    """On an X display (Xvfb), --spawn's viewer opens its window and gets every frame: a second rerun pulls
    them from the viewer's own gRPC server and saves them."""
    from mmsim.output.recording import make_recorder
    from mmsim.paths import Line
    from mmsim.scenario.types import Scenario
    from mmsim.sim.runner import Runner

    display = f":{free_port() % 500 + 100}"
    xvfb = subprocess.Popen([XVFB, display, "-screen", "0", "1280x800x24"], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    viewer = None
    try:
        time.sleep(1.0)
        monkeypatch.setenv("DISPLAY", display)
        monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
        try:
            rec = make_recorder(None, spawn=True, connect=None, spawn_port=free_port())
        except UsageError as err:  # e.g. no GPU driver, not even a software one (mesa-vulkan-drivers)
            pytest.skip(f"no viewer on Xvfb here: {err}")
        viewer = rec.viewers[0]
        assert viewer.process is not None and viewer.process.poll() is None
        sc = Scenario(name="spawned", source="", path=Line((0.55, -0.15, 0.95), (6.0, 1.0, 0.95)), duration=2.0)
        Runner(sc, controller="paper", recorder=rec).run()
        assert viewer.process.poll() is None, "the viewer stays open after the run"
        port, received = free_port(), tmp_path / "pulled.rrd"
        puller = RerunProcess("--connect", viewer.url, "--port", str(port), "--save", str(received), port=port)
        assert wait_until(lambda: received.exists() and received.stat().st_size > 100_000)
        time.sleep(1.0)
        puller.stop()
        assert_whole_run(entities(received), FRAMES_2S)
    finally:
        if viewer is not None and viewer.process is not None:
            os.killpg(viewer.process.pid, signal.SIGKILL)
            viewer.process.wait()
        xvfb.terminate()
        xvfb.wait()


LONG = "duration = 150.0\n[path]\ntype = 'line'\nstart = [0.55, -0.15, 0.95]\nend = [80.0, -0.15, 0.95]\n"


def test_cli_viewer_gone_mid_run_is_one_warning_line_and_the_rrd_is_whole(tmp_path, saving_viewer):
    """The viewer is stopped a moment into a 150 s run: one `mmsim: warning:` line, none of rerun's own, the
    run finishes with its own status and the .rrd has every frame."""
    viewer, _ = saving_viewer
    scenario, rrd = tmp_path / "long.toml", tmp_path / "kept.rrd"
    scenario.write_text(LONG)
    proc = mmsim(str(scenario), "--quiet", "--rrd", str(rrd), "--connect", str(viewer.port))
    assert wait_until(rrd.exists)
    viewer.stop()
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err  # 80 m is not done in 150 s: the run's own status
    lines = err.splitlines()
    assert all(ln.startswith("mmsim: ") for ln in lines), "rerun's own lines leaked: " + err
    warnings = [ln for ln in lines if ln.startswith("mmsim: warning: ")]
    assert len(warnings) == 1 and "went away at t = " in warnings[0] and f"{rrd} keeps every frame" in warnings[0]
    assert_whole_run(entities(rrd), 7500)  # 150 s at 50 Hz, from t = 0


def test_screenshot_script_is_importable_without_chromium():
    """docs/viewer_screenshot.py makes docs/viewer.png by hand; here only that it loads (CI has no Chromium)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("viewer_screenshot", ROOT / "docs" / "viewer_screenshot.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert callable(module.main) and "--remote-debugging-pipe" in module.CHROMIUM_FLAGS
    assert (ROOT / "docs" / "viewer.png").stat().st_size > 50_000
