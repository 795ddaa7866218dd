"""Peak memory of a run against what it simulated: 1 simulated hour with the base held, against 1 minute.

    python benchmarks/bench_memory.py [--out benchmarks/results/memory.json]

Each run is a fresh process (so one peak does not hide another); the peak is the process's maximum
resident set size (`resource.getrusage`), which includes Python, numpy and MuJoCo themselves, so the
difference between the two runs is what the hour's records cost. Target: at most 150 MB more.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
DEFAULT_OUT = REPO / "benchmarks" / "results" / "memory.json"
TARGET_MB = 150.0
RUN = """
import resource, sys, time
sys.path.insert(0, sys.argv[2])
from mmsim.paths import Line
from mmsim.scenario.types import BaseHold, Scenario
from mmsim.sim.runner import Runner
duration = float(sys.argv[1])
sc = Scenario(name="held", source="", path=Line((0.55, -0.15, 0.95), (6.55, -0.15, 0.95)), duration=duration,
              disturbances=(BaseHold(1.0, duration + 1.0),))
t0 = time.perf_counter()
r = Runner(sc).run()
wall = time.perf_counter() - t0
print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, r.sim_time_s, r.violations, wall)
"""


def measure(duration_s: float) -> dict:
    out = subprocess.run([sys.executable, "-c", RUN, str(duration_s), str(REPO)], capture_output=True, text=True,
                         check=True).stdout.split()
    peak, sim, violations, wall = float(out[0]), float(out[1]), int(out[2]), float(out[3])
    return {"duration_s": duration_s, "peak_rss_mb": peak, "sim_time_s": sim, "violations": violations, "wall_s": wall}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    args = ap.parse_args(argv)
    minute, hour = measure(60.0), measure(3600.0)
    extra = hour["peak_rss_mb"] - minute["peak_rss_mb"]
    result = {"minute": minute, "hour": hour, "extra_mb": extra, "target_mb": TARGET_MB, "met": extra <= TARGET_MB}
    for row in (minute, hour):
        print(f"{row['duration_s']:7.0f} s simulated, base held: peak {row['peak_rss_mb']:7.1f} MB, "
              f"{row['violations']} violations, {row['wall_s']:.1f} s wall")
    print(f"the hour costs {extra:.1f} MB more than the minute (target <= {TARGET_MB:.0f} MB: "
          f"{'met' if result['met'] else 'MISSED'})")
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
