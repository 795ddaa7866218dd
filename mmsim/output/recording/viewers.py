"""Where a run streams besides a file: a rerun viewer this process spawns, a running viewer at a URL, or
rerun's web viewer served from this process. Every address is checked before the run, so a viewer that
cannot be had is bad input (`UsageError`, exit 2), and a viewer that goes away during the run is noticed
by `Watch` (the run goes on).

Nothing here imports rerun: the checks are plain sockets and a subprocess, the same on every rerun-sdk.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import os
import signal
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse

from mmsim.errors import UsageError

DEFAULT_GRPC_PORT = 9876  # rerun's: a spawned viewer listens here; a rerun+http:// URL without a port means it
SCHEMES = {"rerun+http": DEFAULT_GRPC_PORT, "rerun+https": 443, "rerun": 443}  # rerun:// is rerun+https://
PROBE_TIMEOUT_S = 1.0  # a viewer that does not accept a TCP connection within this does not answer [s]
SPAWN_LISTEN_S = 20.0  # a spawned viewer must listen within this [s]
SPAWN_SETTLE_S = 1.0  # ... and still run this long after (its window opens right after it listens) [s]
WATCH_PERIOD_S = 0.5  # how often a viewer is probed during the run [s]
WATCH_MISSES = 2  # consecutive failed probes that make a viewer gone
INSTEAD = "use --serve to watch in a browser, or --rrd OUT.rrd and open the file later"
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_SOURCE = re.compile(r" at \S+\.rs:\d+")  # where in rerun's sources an error was raised: no help to a user


@dataclasses.dataclass
class Viewer:
    """A rerun gRPC endpoint that answered: its URL, host and port, and the process if this one spawned it."""

    url: str  # rerun+http://HOST:PORT/proxy
    host: str
    port: int
    process: subprocess.Popen | None = None


def proxy_url(host: str, port: int, scheme: str = "rerun+http") -> str:
    return f"{scheme}://{host}:{port}/proxy"


def parse_viewer_url(text: str, flag: str = "--connect") -> Viewer:
    """A viewer's address: "" for rerun's default, a port, or a rerun URL (rerun://, rerun+http://,
    rerun+https://, path /proxy). Raises UsageError naming what is wrong."""
    text = text.strip()
    if text == "":
        return Viewer(proxy_url("127.0.0.1", DEFAULT_GRPC_PORT), "127.0.0.1", DEFAULT_GRPC_PORT)
    if text.isdigit():
        port = _port(text, flag)
        return Viewer(proxy_url("127.0.0.1", port), "127.0.0.1", port)
    usage = f"{flag} {text}: not a rerun viewer URL (want rerun+http://HOST:PORT/proxy, or a port)"
    parts = urllib.parse.urlsplit(text)
    if parts.scheme not in SCHEMES or not parts.hostname or parts.path != "/proxy" or parts.query:
        raise UsageError(usage)
    try:
        port = parts.port or SCHEMES[parts.scheme]
    except ValueError:  # a port that is not a number or out of range
        raise UsageError(usage) from None
    return Viewer(text, parts.hostname, port)


def _port(text: str, flag: str, lowest: int = 1) -> int:
    port = int(text)
    if not lowest <= port <= 65535:
        raise UsageError(f"{flag} {text}: a port is {lowest} to 65535")
    return port


def answers(host: str, port: int, timeout_s: float = PROBE_TIMEOUT_S) -> bool:
    """Does something accept a TCP connection at host:port?"""
    try:
        with socket.create_connection((host, port), timeout=timeout_s):
            return True
    except OSError:
        return False


def connect_viewer(text: str) -> Viewer:
    """The viewer at `text` (see parse_viewer_url), checked to answer. Raises UsageError."""
    viewer = parse_viewer_url(text)
    if not answers(viewer.host, viewer.port):
        raise UsageError(f"--connect {viewer.url}: no rerun viewer answers at {viewer.host}:{viewer.port} "
                         f"(start one with `rerun`), or {INSTEAD}")
    return viewer


def rerun_executable() -> str | None:
    """The `rerun` program: the binary that rerun-sdk ships (its `rerun` script only runs that binary as a child,
    which a signal to the script would leave behind), else `rerun` beside this Python, else on PATH."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is not None and spec.origin:
        folder = os.path.dirname(spec.origin)
        for exe in (os.path.join(folder, "Rerun.app", "Contents", "MacOS", "Rerun"), os.path.join(folder, "rerun"),
                    os.path.join(folder, "rerun.exe")):
            if os.path.isfile(exe) and os.access(exe, os.X_OK):
                return exe
    beside = os.path.join(os.path.dirname(sys.executable), "rerun")
    if os.path.isfile(beside) and os.access(beside, os.X_OK):
        return beside
    return shutil.which("rerun")


def spawn_viewer(port: int = DEFAULT_GRPC_PORT, env: dict[str, str] | None = None) -> Viewer:
    """A native viewer listening on `port`: the one already there (as rerun's own spawn does), else a new
    process, detached so that it outlives the run. Raises UsageError, before any data, when none can start."""
    env = dict(os.environ if env is None else env)
    if answers("127.0.0.1", port):
        return Viewer(proxy_url("127.0.0.1", port), "127.0.0.1", port)
    exe = rerun_executable()
    if exe is None:
        raise UsageError(f"--spawn: no rerun viewer program (`rerun`) beside {sys.executable} or on PATH "
                         f"(pip install rerun-sdk); {INSTEAD}")
    if sys.platform.startswith(("linux", "freebsd", "openbsd", "netbsd")) and not any(
            env.get(k) for k in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")):
        raise UsageError(f"--spawn: no display to open a rerun viewer on (DISPLAY and WAYLAND_DISPLAY are not set); "
                         f"{INSTEAD}")
    env["RERUN_APP_ONLY"] = "true"  # what rerun's spawn tells its viewer: no analytics prompt
    log = tempfile.TemporaryFile()  # the viewer's output: read if it fails, gone with the last descriptor
    proc = subprocess.Popen([exe, "--port", str(port)], stdin=subprocess.DEVNULL, stdout=log, stderr=log, env=env,
                            start_new_session=True)  # Ctrl-C in the terminal stops the run, not the viewer
    try:
        deadline = time.monotonic() + SPAWN_LISTEN_S
        while not answers("127.0.0.1", port, timeout_s=0.2):
            if proc.poll() is not None or time.monotonic() > deadline:
                break
            time.sleep(0.05)
        settle = time.monotonic() + SPAWN_SETTLE_S
        while proc.poll() is None and time.monotonic() < settle:
            time.sleep(0.05)
        if proc.poll() is not None or not answers("127.0.0.1", port, timeout_s=0.2):
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)  # its own session: the viewer and any child of it
                proc.wait()
            raise UsageError(f"--spawn: the rerun viewer could not start ({_last_error(log)}); {INSTEAD}")
    finally:
        log.close()
    return Viewer(proxy_url("127.0.0.1", port), "127.0.0.1", port, process=proc)


def _last_error(log) -> str:
    """The line that says why a viewer failed: its last `Error:` line, else its last line, without colour."""
    log.seek(0)
    lines = [_ANSI.sub("", ln).strip() for ln in log.read().decode(errors="replace").splitlines()]
    lines = [ln for ln in lines if ln]
    errors = [ln for ln in lines if ln.startswith("Error")]
    line = (errors or lines or ["it exited without a word"])[-1]
    return _SOURCE.sub("", line)[:300]


def free_port(port: int, flag: str) -> int:
    """`port` if nothing listens there (0: one the system picks), for a server of this process. UsageError if taken."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(("0.0.0.0", port))
        except OSError as err:
            raise UsageError(f"{flag} {port}: cannot listen on port {port} ({err.strerror}); "
                             f"choose another port") from None
        return s.getsockname()[1]


def serve_ports(web_port: int) -> tuple[int, int]:
    """(web page port, gRPC port) for --serve: the page on `web_port` (0: any free one), the data on rerun's
    9876 if free, else on any free port."""
    web = free_port(web_port, "--serve")
    try:
        grpc = free_port(DEFAULT_GRPC_PORT, "--serve")
    except UsageError:
        grpc = free_port(0, "--serve")
    if grpc == web:
        grpc = free_port(0, "--serve")
    return web, grpc


class Watch:
    """Probes a viewer every WATCH_PERIOD_S on a daemon thread; `gone` once WATCH_MISSES probes in a row fail
    (or its spawned process has exited)."""

    def __init__(self, viewer: Viewer):
        self.viewer = viewer
        self.gone = False
        self.warned = False  # the recorder has said so
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"mmsim-watch-{viewer.port}", daemon=True)
        self._thread.start()

    def check(self) -> bool:
        """Probe now (at the end of a run); True if the viewer is gone."""
        if not self.gone and not self._alive():
            self.gone = True
        return self.gone

    def stop(self) -> None:
        self._stop.set()

    def _alive(self) -> bool:
        proc = self.viewer.process
        return (proc is None or proc.poll() is None) and answers(self.viewer.host, self.viewer.port)

    def _run(self) -> None:
        misses = 0
        while not self._stop.wait(WATCH_PERIOD_S) and not self.gone:
            misses = 0 if self._alive() else misses + 1
            if misses >= WATCH_MISSES:
                self.gone = True
