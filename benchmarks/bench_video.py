"""What `mmsim run --video` costs per frame: the same run without a recorder and with a VideoRecorder.

    python benchmarks/bench_video.py [OUT.json]     (default benchmarks/results/video.json)

The first DURATION_S of `scenarios/u_turn.toml` (guarded controller, default rates), REPEATS rounds; each
round runs every variant once (no video; .mp4 640x360 at 30 fps; .mp4 1280x720 at 30 fps; .gif 480x270 at
15 fps), so a change in the machine's load hits them alike. Per frame: (video run - plain run) / frames, the
whole `Runner.run()` with the recorder's begin and end (the file written) included; and, inside it, the time
of each stage: the scene and the render (mjv_updateScene, the drawn paths, mjr_render, mjr_readPixels), the
text (Pillow), the encoder (PyAV's libx264, or Pillow's quantisation and, at the end, the GIF file).
"""

from __future__ import annotations

import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))  # run from a checkout without installing

from mmsim.output.files import write_json_atomic
from mmsim.output.video import VideoRecorder, VideoSettings, check_video
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.sim.runner import Runner

DEFAULT_OUT = REPO / "benchmarks" / "results" / "video.json"
REPEATS = 3
DURATION_S = 8.0
VARIANTS = {"mp4_640x360_30fps": ("mp4", 640, 360, 30), "mp4_1280x720_30fps": ("mp4", 1280, 720, 30),
            "gif_480x270_15fps": ("gif", 480, 270, 15)}
STAGES = ("render", "text", "encode", "close")


class Timed(VideoRecorder):
    """A VideoRecorder that adds up the time of its stages [s]."""

    def begin(self, context):
        super().begin(context)
        self.stage_s = dict.fromkeys(STAGES, 0.0)
        try:  # which OpenGL renders (llvmpipe: Mesa's software renderer)
            from OpenGL import GL

            self.gl_renderer = GL.glGetString(GL.GL_RENDERER).decode()
        except Exception:
            self.gl_renderer = "unknown"
        for obj, method, stage in ((self._renderer, "render", "render"), (self._renderer, "update", "render"),
                                   (self._overlay, "draw", "text"), (self._writer, "write", "encode"),
                                   (self._writer, "close", "close")):
            setattr(obj, method, self._timed(getattr(obj, method), stage))

    def _timed(self, fn, stage):
        def call(*args):
            t0 = time.perf_counter()
            try:
                return fn(*args)
            finally:
                self.stage_s[stage] += time.perf_counter() - t0
        return call


def one_run(sc, recorder) -> float:
    runner = Runner(sc, recorder=recorder)
    t0 = time.perf_counter()
    runner.run()
    return time.perf_counter() - t0


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else DEFAULT_OUT
    sc = with_overrides(load_scenario(REPO / "scenarios" / "u_turn.toml"), duration=DURATION_S)
    backend = None
    plain, runs = [], {k: [] for k in VARIANTS}
    with tempfile.TemporaryDirectory() as tmp:
        settings = {k: VideoSettings(os.path.join(tmp, f"{k}.{fmt}"), fps, w, h)
                    for k, (fmt, w, h, fps) in VARIANTS.items()}
        for s in settings.values():
            backend = check_video(s)
        warm = Timed(settings["mp4_640x360_30fps"], backend)
        one_run(sc, warm)  # warm-up: imports, GL, encoder
        for _ in range(REPEATS):
            plain.append(one_run(sc, None))
            for key, s in settings.items():
                rec = Timed(s, backend)
                wall = one_run(sc, rec)
                runs[key].append({"wall_s": wall, "frames": rec.frames, "bytes": os.path.getsize(s.path),
                                  **{f"{k}_s": v for k, v in rec.stage_s.items()}})
    import av
    import mujoco
    import PIL

    report = {"scenario": sc.name, "duration_s": DURATION_S, "repeats": REPEATS, "backend": backend,
              "gl_renderer": warm.gl_renderer, "cpu_count": os.cpu_count(), "python": platform.python_version(),
              "mujoco": mujoco.__version__, "av": av.__version__, "pillow": PIL.__version__,
              "load_average": os.getloadavg()[0], "plain_wall_s": statistics.median(plain), "variants": {}}
    print(f"{sc.name}, {DURATION_S:g} s simulated, OpenGL {backend} ({warm.gl_renderer}), {os.cpu_count()} CPUs, "
          f"median of {REPEATS} rounds; plain run {1000 * report['plain_wall_s']:.0f} ms; "
          f"1-min load average {report['load_average']:.2f}")
    print(f"{'variant':<22}{'frames':>7}{'ms/frame':>10}{'render':>8}{'text':>7}{'encode':>8}{'close':>7}{'file kB':>9}")
    for key, rows in runs.items():
        frames = rows[0]["frames"]
        per_frame = statistics.median((r["wall_s"] - p) / r["frames"] for r, p in zip(rows, plain))
        stages = {k: statistics.median(r[f"{k}_s"] for r in rows) / frames for k in STAGES}
        report["variants"][key] = {"frames": frames, "ms_per_frame": 1000 * per_frame,
                                   **{f"{k}_ms_per_frame": 1000 * v for k, v in stages.items()},
                                   "kbytes": rows[0]["bytes"] / 1000, "runs": rows}
        print(f"{key:<22}{frames:>7}{1000 * per_frame:>10.1f}" + "".join(
            f"{1000 * stages[k]:>{w}.1f}" for k, w in zip(STAGES, (8, 7, 8, 7))) + f"{rows[0]['bytes'] / 1000:>9.0f}")
    write_json_atomic(out, report)
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
