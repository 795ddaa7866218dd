"""What `Runner.finish()` costs per run: the result built after the loop, on shipped scenarios.

    python benchmarks/finish_cost.py                          # 20 s (2000 control ticks) of each, 5 runs
    python benchmarks/finish_cost.py --scenarios line circle --duration 50 --repeats 9

For each scenario (`bench` is benchmarks/bench.py's figure eight, built here the same way) it runs the
guarded controller `--repeats` times and times, in each run, the whole `finish()` and its two measured parts:
`distance_to_path` (the path error of every control tick) and, with a tool task, `tool_errors`; "rest" is
the remainder (the last state's distance, the records, the verdict, the Result). It then times
`distance_to_path` alone on the last run's wrist positions (--calls times, the minimum). Times are the
minimum over runs (the machine's load only adds), the median beside it; see benchmarks/README.md,
"finish() cost".
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))  # run from a checkout without installing

import mmsim.sim.runner as runner_module  # noqa: E402
from mmsim.paths import FigureEight  # noqa: E402
from mmsim.paths.tracking import distance_to_path  # noqa: E402
from mmsim.scenario.loader import load_scenario, with_overrides  # noqa: E402
from mmsim.scenario.types import Scenario  # noqa: E402

DEFAULT_SCENARIOS = ("bench", "line", "u_turn", "figure_eight", "circle", "table_wipe")
PARTS = ("distance_to_path", "tool_errors")


def scenario(name: str, duration: float) -> Scenario:
    if name == "bench":  # benchmarks/bench.py's scenario
        return Scenario(name="bench_figure_eight", source="", path=FigureEight((0.6, -0.15), 2.0, 1.2, 0.95),
                        duration=duration)
    return with_overrides(load_scenario(REPO / "scenarios" / f"{name}.toml"), duration=duration)


def timed_runs(sc: Scenario, controller: str, repeats: int) -> tuple[list[dict[str, float]], object, object]:
    """One dict a run: seconds of finish() and of each part in it; and the last run's Result and Runner."""
    spent: dict[str, float] = {}
    originals = {name: getattr(runner_module, name) for name in PARTS}

    def timing(name):
        def call(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return originals[name](*args, **kwargs)
            finally:
                spent[name] = spent.get(name, 0.0) + time.perf_counter() - t0
        return call

    rows, result, runner = [], None, None
    try:
        for name in PARTS:
            setattr(runner_module, name, timing(name))
        for _ in range(repeats):
            runner = runner_module.Runner(sc, controller=controller)
            finish = runner.finish

            def timed_finish(finish=finish):
                t0 = time.perf_counter()
                try:
                    return finish()
                finally:
                    spent["finish"] = time.perf_counter() - t0

            runner.finish = timed_finish
            spent.clear()
            result = runner.run()
            rows.append({k: spent.get(k, 0.0) for k in ("finish", *PARTS)})
    finally:
        for name, f in originals.items():
            setattr(runner_module, name, f)
    return rows, result, runner


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS))
    ap.add_argument("--controller", default="guarded")
    ap.add_argument("--duration", type=float, default=20.0, help="simulated seconds a run (default 20)")
    ap.add_argument("--repeats", type=int, default=5, help="runs a scenario (default 5)")
    ap.add_argument("--calls", type=int, default=20, help="calls of distance_to_path alone (default 20)")
    args = ap.parse_args(argv)
    print(f"finish() per run, {args.controller}, {args.duration:g} s simulated; ms, min (median) over "
          f"{args.repeats} runs")
    print(f"{'scenario':16s} {'ticks':>6s} {'segments':>8s} {'finish':>15s} {'distance_to_path':>17s} "
          f"{'alone':>6s} {'tool_errors':>15s} {'rest':>6s}")
    for name in args.scenarios:
        rows, result, runner = timed_runs(scenario(name, args.duration), args.controller, args.repeats)
        alone = []
        for _ in range(args.calls):
            t0 = time.perf_counter()
            distance_to_path(runner.samples, result.wrist)
            alone.append(time.perf_counter() - t0)

        def ms(key):
            values = [1e3 * r[key] for r in rows]
            return f"{min(values):6.2f} ({statistics.median(values):6.2f})"

        rest = min(1e3 * (r["finish"] - r["distance_to_path"] - r["tool_errors"]) for r in rows)
        tool = ms("tool_errors") if any(r["tool_errors"] for r in rows) else f"{'-':>15s}"
        print(f"{name:16s} {result.t.size:6d} {runner.samples.points.shape[0] - 1:8d} {ms('finish')} "
              f"{ms('distance_to_path'):>17s} {1e3 * min(alone):6.2f} {tool} {rest:6.2f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
