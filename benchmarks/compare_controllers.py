"""Every shipped scenario with every controller; prints README's comparison table (Markdown).

    python benchmarks/compare_controllers.py [--json OUT.json] [--controllers printed,paper,guarded,baseline]

`baseline` is the resolved-rate whole-body controller without coordination
(`mmsim.control.resolved_rate:ResolvedRateController`, docs/controllers.md). A cell gives the verdict, then
the violating physics steps and the smallest margin to [P_min, P_max], or the margin and when the path was
done.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
CONTROLLERS = {"printed": "printed", "paper": "paper", "guarded": "guarded",
               "baseline": "mmsim.control.resolved_rate:ResolvedRateController"}


def _run(job: tuple[str, str]) -> dict:
    from mmsim.scenario.loader import load_scenario
    from mmsim.sim.runner import Runner

    path, name = job
    sc = load_scenario(path)
    s = Runner(sc, controller=CONTROLLERS[name]).run().summary()
    return {"scenario": sc.name, "controller": name,
            **{k: s[k] for k in ("verdict", "workspace", "tracking", "progress", "commands", "sim_time_s")}}


def cell(r: dict) -> str:
    ws, v, pr = r["workspace"], r["verdict"], r["progress"]
    margin = f"{1000 * ws['min_margin_m']:.0f} mm"
    if v["status"] == "ok":
        return f"ok: {margin}, done in {pr['completed_at_s']:.0f} s"
    if v["status"] == "violated":
        return f"**violated**: {ws['violations']} steps, {margin}"
    reason = v["reason"].split(":")[0] if v["reason"] else ""
    return f"{v['status']} ({reason}): {margin}, {100 * pr['fraction']:.0f} %"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", help="also write the rows as JSON")
    ap.add_argument("--controllers", default=",".join(CONTROLLERS), help="comma-separated, of " + ", ".join(CONTROLLERS))
    args = ap.parse_args()
    names = args.controllers.split(",")
    paths = sorted(str(p) for p in (ROOT / "scenarios").glob("*.toml"))
    with ProcessPoolExecutor() as pool:
        rows = list(pool.map(_run, [(p, c) for p in paths for c in names]))
    print("| scenario | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for p in paths:
        stem = Path(p).stem
        cells = [cell(r) for c in names for r in rows if r["scenario"] == stem and r["controller"] == c]
        print(f"| {stem} | " + " | ".join(cells) + " |")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")


if __name__ == "__main__":
    main()
