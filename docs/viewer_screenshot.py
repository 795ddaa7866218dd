"""The rerun web viewer as a person sees it: `mmsim run SCENARIO --serve 0` serves a run, headless Chromium
opens the address it prints, and a screenshot of the page goes to docs/viewer.png.

Run by hand (needs Chromium: `apt-get install chromium`), from the repository's root:

    python docs/viewer_screenshot.py [--scenario scenarios/u_turn.toml] [--out docs/viewer.png] [--wait 40]

Chromium is driven over its DevTools protocol on a pipe (`--remote-debugging-pipe`: JSON messages ending in
NUL on file descriptors 3 and 4), so nothing but the standard library is needed. Without a GPU the viewer
draws with Chromium's software rasteriser (SwiftShader), which is slow: the page is given `--wait` seconds,
then photographed every few seconds until two pictures are the same.
"""

from __future__ import annotations

import argparse
import base64
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-background-networking", "--disable-component-update",
                  "--disable-sync", "--no-first-run", "--enable-unsafe-swiftshader", "--remote-debugging-pipe"]
SIZE = (1600, 900)  # the page's size [CSS pixels]
SETTLE_PERIOD_S = 4.0  # after --wait, a picture this often until two are the same
SETTLE_MAX_S = 60.0


class DevTools:
    """Chromium's DevTools protocol on the pipe of --remote-debugging-pipe."""

    def __init__(self, chromium: str, profile: str):
        to_browser, self._in = os.pipe()  # we write commands, Chromium reads them on its fd 3
        self._out, from_browser = os.pipe()  # Chromium writes answers on its fd 4

        def child_fds():
            os.dup2(to_browser, 3)
            os.dup2(from_browser, 4)

        self.proc = subprocess.Popen([chromium, *CHROMIUM_FLAGS, f"--user-data-dir={profile}",
                                      f"--window-size={SIZE[0]},{SIZE[1]}", "about:blank"],
                                     preexec_fn=child_fds, pass_fds=(3, 4), stdin=subprocess.DEVNULL,
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        os.close(to_browser)
        os.close(from_browser)
        self._buf, self._id = b"", 0

    def call(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}, **({"sessionId": session} if session else {})}
        os.write(self._in, json.dumps(msg).encode() + b"\0")
        while True:
            while b"\0" not in self._buf:
                chunk = os.read(self._out, 1 << 20)
                if not chunk:
                    raise RuntimeError(f"chromium closed the DevTools pipe during {method}")
                self._buf += chunk
            raw, self._buf = self._buf.split(b"\0", 1)
            answer = json.loads(raw)
            if answer.get("id") == self._id:
                if "error" in answer:
                    raise RuntimeError(f"{method}: {answer['error']}")
                return answer["result"]

    def close(self) -> None:
        try:
            self.call("Browser.close")
        except (RuntimeError, OSError):
            pass
        try:
            self.proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        os.close(self._in)
        os.close(self._out)


def serve_run(scenario: str) -> tuple[subprocess.Popen, str]:
    """`mmsim run SCENARIO --serve 0`, waited for until the run is over: (the process, the address to open)."""
    proc = subprocess.Popen([sys.executable, "-m", "mmsim", "run", scenario, "--serve", "0", "--quiet"], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    url = None
    for line in proc.stdout:
        print(line.rstrip())
        if "open http" in line:
            url = line.split("open ", 1)[1].strip()
        if "still serving" in line:
            return proc, url
    raise SystemExit(f"mmsim did not serve the run: {proc.stderr.read().strip()}")


def screenshot(url: str, out: str, wait_s: float, chromium: str) -> None:
    with tempfile.TemporaryDirectory(prefix="mmsim-chromium-") as profile:
        tools = DevTools(chromium, profile)
        try:
            target = tools.call("Target.createTarget", {"url": "about:blank"})["targetId"]
            session = tools.call("Target.attachToTarget", {"targetId": target, "flatten": True})["sessionId"]
            tools.call("Emulation.setDeviceMetricsOverride",
                       {"width": SIZE[0], "height": SIZE[1], "deviceScaleFactor": 1, "mobile": False}, session)
            tools.call("Page.navigate", {"url": url}, session)
            time.sleep(wait_s)
            shot, deadline = None, time.monotonic() + SETTLE_MAX_S
            while True:
                new = tools.call("Page.captureScreenshot", {"format": "png"}, session)["data"]
                if new == shot or time.monotonic() > deadline:
                    break
                shot = new
                time.sleep(SETTLE_PERIOD_S)
        finally:
            tools.close()
    with open(out + ".tmp", "wb") as f:
        f.write(base64.b64decode(new))
    os.replace(out + ".tmp", out)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", default="scenarios/u_turn.toml")
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "viewer.png"))
    parser.add_argument("--wait", type=float, default=40.0, help="seconds the page is given to load and draw")
    parser.add_argument("--chromium", default=shutil.which("chromium") or shutil.which("chromium-browser"))
    args = parser.parse_args()
    if not args.chromium:
        raise SystemExit("no chromium on PATH (apt-get install chromium), or give --chromium PATH")
    proc, url = serve_run(args.scenario)
    try:
        screenshot(url, args.out, args.wait, args.chromium)
    finally:
        proc.send_signal(signal.SIGINT)  # mmsim stops serving and exits with the run's status
        proc.communicate(timeout=30)
    print(f"{args.out}: the web viewer on {args.scenario}; mmsim exited with {proc.returncode}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
