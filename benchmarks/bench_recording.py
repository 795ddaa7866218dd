"""What recording a run to an .rrd file costs: the same run with no recorder and with `--rrd`.

    python benchmarks/bench_recording.py [OUT.json]     (default benchmarks/results/recording.json)

A 20 s line scenario (controller "paper", default rates: 2 000 control ticks, 1 000 frames at the 50 Hz log
rate), REPEATS rounds; each round runs every variant once, so a change in the machine's load hits them alike.
Timed: the whole run, recorder construction, begin, loop and end with the file closed included (wall and
process CPU time, the latter including rerun's writer threads). The overhead is the median over rounds of
(recorded / plain - 1); target <= 30 %. Also: the recorder with smaller batches, and, without a simulation,
one frame's entities written with `rr.log` every frame against `send_columns` batches.
"""

from __future__ import annotations

import os
import statistics
import sys
import tempfile
import time
import uuid
from pathlib import Path

import numpy as np
import rerun as rr

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))  # run from a checkout without installing

from mmsim.paths import Line
from mmsim.output.files import write_json_atomic
from mmsim.output.recording.blueprint import PANELS
from mmsim.output.recording.recorder import BATCH_FRAMES, RerunRecorder
from mmsim.scenario.types import Scenario
from mmsim.sim.runner import Runner

DEFAULT_OUT = REPO / "benchmarks" / "results" / "recording.json"
REPEATS = 3
DURATION_S = 20.0
TARGET_OVERHEAD = 0.30
SMALL_BATCHES = (1, 50)  # frames per batch; 1 is what logging every frame costs


def scenario() -> Scenario:
    return Scenario(name="bench_line", source="", path=Line((0.55, -0.15, 0.95), (6.0, 1.0, 0.95)),
                    duration=DURATION_S)


class TimedRecorder(RerunRecorder):
    """The recorder, timing its own calls: what recording costs the simulation's thread, load aside."""

    def __init__(self, *args, **kw):
        t0 = time.perf_counter()
        super().__init__(*args, **kw)
        self.own_s = time.perf_counter() - t0

    def begin(self, context) -> None:
        t0 = time.perf_counter()
        super().begin(context)
        self.own_s += time.perf_counter() - t0

    def frame(self, frame) -> None:
        t0 = time.perf_counter()
        super().frame(frame)
        self.own_s += time.perf_counter() - t0

    def end(self) -> None:
        t0 = time.perf_counter()
        super().end()
        self.own_s += time.perf_counter() - t0


def timed_run(rrd: str | None, batch_frames: int = BATCH_FRAMES) -> dict:
    """Wall and CPU time of one whole run [s], the runner's loop time [s], the recorder's own calls [s]."""
    t0, c0 = time.perf_counter(), time.process_time()
    rec = TimedRecorder(rrd=rrd, batch_frames=batch_frames) if rrd else None
    result = Runner(scenario(), controller="paper", recorder=rec).run()
    return {"wall_s": time.perf_counter() - t0, "cpu_s": time.process_time() - c0, "loop_s": result.wall_time_s,
            "recorder_s": rec.own_s if rec else 0.0}


def log_vs_columns(folder: str, frames: int = 1000, batch: int = 50) -> dict:
    """Seconds to write `frames` frames of 9 transforms, 4 trail segments and the scalar panels, and close."""
    rng = np.random.default_rng(0)
    widths = [len(s) for s in PANELS.values()]
    times = np.arange(frames) * 0.02
    out = {}
    for mode in ("rr.log every frame", f"send_columns every {batch} frames"):
        rec = rr.RecordingStream("mmsim_bench", recording_id=uuid.uuid4())
        rec.save(os.path.join(folder, "micro.rrd"))
        t0 = time.perf_counter()
        if mode.startswith("rr.log"):
            for t in times:
                rec.set_time("sim_time", duration=float(t))
                for b in range(9):
                    rec.log(f"world/b{b}", rr.Transform3D(translation=rng.random(3), quaternion=rng.random(4)))
                for k in range(4):
                    rec.log(f"world/trail{k}", rr.LineStrips3D([rng.random((2, 3))]))
                for k, w in enumerate(widths):
                    rec.log(f"plots/p{k}", rr.Scalars(rng.random(w)))
        else:
            for s in range(0, frames, batch):
                n = min(batch, frames - s)
                idx = [rr.TimeColumn("sim_time", duration=times[s : s + n])]
                for b in range(9):
                    rec.send_columns(f"world/b{b}", idx, rr.Transform3D.columns(
                        translation=rng.random((n, 3)), quaternion=rng.random((n, 4))))
                for k in range(4):
                    rec.send_columns(f"world/trail{k}", idx, rr.LineStrips3D.columns(strips=rng.random((n, 2, 3))))
                for k, w in enumerate(widths):
                    rec.send_columns(f"plots/p{k}", idx,
                                     rr.Scalars.columns(scalars=rng.random(n * w)).partition(np.full(n, w)))
        rec.flush()
        rec.disconnect()
        out[mode] = time.perf_counter() - t0
    return out


def main(argv: list[str]) -> int:
    out_path = Path(argv[1]) if len(argv) > 1 else DEFAULT_OUT
    out_path.parent.mkdir(parents=True, exist_ok=True)
    load_start = os.getloadavg()[0]
    timed_run(None)  # warm up: imports, first model compilation
    variants = ["no_recorder", "rrd"] + [f"rrd_batch_{b}" for b in SMALL_BATCHES]
    runs: dict[str, list[dict]] = {v: [] for v in variants}
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "run.rrd")
        for _ in range(REPEATS):
            runs["no_recorder"].append(timed_run(None))
            runs["rrd"].append(timed_run(path))
            rrd_bytes = os.path.getsize(path)
            for b in SMALL_BATCHES:
                runs[f"rrd_batch_{b}"].append(timed_run(path, b))
        micro = log_vs_columns(tmp)
    load_end = os.getloadavg()[0]
    med = {v: {k: statistics.median(r[k] for r in rs) for k in ("wall_s", "cpu_s", "loop_s", "recorder_s")}
           for v, rs in runs.items()}
    per_round = [r["wall_s"] / p["wall_s"] - 1.0 for p, r in zip(runs["no_recorder"], runs["rrd"])]
    overhead = statistics.median(per_round)
    cpu_overhead = statistics.median(r["cpu_s"] / p["cpu_s"] - 1.0 for p, r in zip(runs["no_recorder"], runs["rrd"]))
    own = statistics.median(r["recorder_s"] / p["wall_s"] for p, r in zip(runs["no_recorder"], runs["rrd"]))
    report = {
        "scenario": f"line, {DURATION_S:g} s simulated, controller paper, log_dt 0.02 s (1000 frames)",
        "repeats": REPEATS,
        "batch_frames": BATCH_FRAMES,
        "load_average_1min": {"start": load_start, "end": load_end},
        "runs": runs,
        "median": med,
        "overhead_fraction": overhead,
        "overhead_fraction_per_round": per_round,
        "cpu_overhead_fraction": cpu_overhead,
        "recorder_calls_fraction": own,
        "target_overhead_fraction": TARGET_OVERHEAD,
        "meets_target": overhead <= TARGET_OVERHEAD,
        "rrd_bytes": rrd_bytes,
        "log_vs_columns_1000_frames_s": micro,
    }
    write_json_atomic(str(out_path), report)
    print(f"load average (1 min): {load_start:.2f} at the start, {load_end:.2f} at the end, of {os.cpu_count()} CPUs")
    print(f"{'variant (median of ' + str(REPEATS) + ')':<26}{'wall [s]':>10}{'CPU [s]':>10}{'loop [s]':>10}"
          f"{'recorder [s]':>14}")
    for v in variants:
        m = med[v]
        print(f"{v:<26}{m['wall_s']:>10.3f}{m['cpu_s']:>10.3f}{m['loop_s']:>10.3f}{m['recorder_s']:>14.3f}")
    verdict = "met" if overhead <= TARGET_OVERHEAD else "MISSED"
    print(f"[{verdict:>6}] recording overhead {overhead:+.1%} wall (rounds: "
          f"{', '.join(f'{x:+.0%}' for x in per_round)}), {cpu_overhead:+.1%} CPU; target <= {TARGET_OVERHEAD:.0%}")
    print(f"the recorder's own calls (construction, begin, log, end): {own:.1%} of the plain run's wall time")
    print(f"file: {rrd_bytes / 1e6:.2f} MB for {DURATION_S:g} s")
    for mode, s in micro.items():
        print(f"  {mode:<32} {s:.3f} s for 1000 frames")
    print(f"wrote {out_path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
