"""Run every shipped scenario with the paper's controller and the guarded one; print a Markdown table.

    python benchmarks/compare_controllers.py [--json OUT.json]

The table in README.md ("The printed algorithm against the guarded controller") comes from this script.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _run(args: tuple[str, str]) -> dict:
    from mmsim.scenario.loader import load_scenario
    from mmsim.sim.runner import Runner

    path, controller = args
    sc = load_scenario(path)
    s = Runner(sc, controller=controller).run().summary()
    return {"scenario": sc.name, "controller": controller, **{k: s[k] for k in ("workspace", "tracking", "progress", "commands", "sim_time_s")}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the rows as JSON")
    args = ap.parse_args()
    paths = sorted(str(p) for p in (ROOT / "scenarios").glob("*.toml"))
    jobs = [(p, c) for p in paths for c in ("paper", "guarded")]
    with ProcessPoolExecutor() as pool:
        rows = list(pool.map(_run, jobs))
    print("| scenario | controller | violating steps | min margin [mm] | distance [m] | min horizontal [m] | max ρ_A [m] | path | singular ticks |")
    print("|---|---|---|---|---|---|---|---|---|")
    for r in rows:
        ws, tr, pr = r["workspace"], r["tracking"], r["progress"]
        done = f"done in {pr['completed_at_s']:.0f} s" if pr["completed"] else f"{100 * pr['fraction']:.0f} %, not done"
        print(f"| {r['scenario']} | {r['controller']} | {ws['violations']} | {1000 * ws['min_margin_m']:.0f} | "
              f"{ws['min_distance_m']:.3f}–{ws['max_distance_m']:.3f} | {ws['min_horizontal_m']:.3f} | "
              f"{tr['max_rho_A_m']:.3f} | {done} | {r['commands']['singular_ticks']} |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
