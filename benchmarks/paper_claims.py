"""The full-length runs behind the numbers docs/paper.md quotes for the paper's open claims (section 4b).

    python benchmarks/paper_claims.py frames [--controllers paper,printed] [--json OUT.json]
    python benchmarks/paper_claims.py band
    python benchmarks/paper_claims.py noise
    python benchmarks/paper_claims.py jump

- `frames`: every shipped scenario as shipped, turned by 90, 180 and -90 degrees about the world's vertical
  axis, and mirrored (`mmsim.scenario.transform`), under each controller: the verdict, the violating
  physics steps and the smallest margin to [P_min, P_max].
- `band`: every shipped scenario with the fixed band and with the height-dependent band of the paper's
  Sec. 3 (`gains.height_band_margin` 0, 0.05 and 0.1 m), under `paper` and `printed`.
- `noise`: `noisy_odometry` under `paper` with its odometry noise and bias scaled by 0, 1, 2, 4 and 8, each
  part alone and both together: the verdict, the margin, the path error (max and RMS).
- `jump`: every shipped scenario under `printed` with and without `printed.S_BA_jump`, and under `paper`
  with `gains.coordination_width = 0`: how often S_BA jumps (a change above 1 in one tick) and the verdict.

Runs go to worker processes (all CPUs); the tests run a representative few of these at short durations
(tests/test_paper_claims.py).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

MOTIONS = {"as shipped": None, "turned 90°": (90.0, False), "turned 180°": (180.0, False),
           "turned −90°": (-90.0, False), "mirrored": (0.0, True)}
NOISE_SCALES = (0, 1, 2, 4, 8)
JUMP = 1.0  # a change of S_BA above this in one control tick is a jump (its two printed values differ by 7.25)


def _scenario(name: str):
    from mmsim.scenario.loader import load_scenario

    return load_scenario(ROOT / "scenarios" / f"{name}.toml")


def _outcome(result) -> dict:
    return {"status": result.verdict.status, "violations": result.violations,
            "min_margin_mm": round(1000.0 * result.min_margin, 1),
            "completed_at_s": None if not result.completed else round(result.completed_at, 1)}


def frames_job(job: tuple[str, str, str]) -> dict:
    from mmsim.scenario.transform import PlanarMotion, transform_scenario
    from mmsim.sim.runner import Runner

    from mmsim.errors import ScenarioError

    name, controller, motion = job
    sc = _scenario(name)
    row = {"scenario": name, "controller": controller, "motion": motion}
    try:
        if MOTIONS[motion] is not None:
            deg, mirror = MOTIONS[motion]
            sc = transform_scenario(sc, PlanarMotion(math.radians(deg), mirror))
        runner = Runner(sc, controller=controller)
    except ScenarioError as err:  # the moved task is one the robot cannot do (the chiral arm, mirrored)
        return {**row, "status": "refused", "reason": f"{err.field}: {err.message}"}
    return {**row, **_outcome(runner.run())}


def band_job(job: tuple[str, str, float | None]) -> dict:
    import numpy as np

    from mmsim.sim.runner import Runner

    name, controller, margin = job
    sc = _scenario(name)
    sc = dataclasses.replace(sc, gains=dataclasses.replace(sc.gains, height_band_margin=margin))
    r = Runner(sc, controller=controller).run()
    tm = r.telemetry
    return {"scenario": name, "controller": controller, "margin": margin, **_outcome(r),
            "band_m": [round(float(np.min(tm["R_min"])), 3), round(float(np.max(tm["R_max"])), 3)],
            "rho_r_m": [round(float(np.min(tm["rho_r"])), 3), round(float(np.max(tm["rho_r"])), 3)]}


def scaled_odometry(sc, sigma_scale: float, bias_scale: float):
    """The scenario with every odometry noise's sigmas and bias multiplied by the given factors."""
    from mmsim.scenario.types import OdometryNoise

    out = []
    for d in sc.disturbances:
        if isinstance(d, OdometryNoise):
            d = dataclasses.replace(d, sigma_xy=sigma_scale * d.sigma_xy, sigma_yaw=sigma_scale * d.sigma_yaw,
                                    bias=tuple(bias_scale * b for b in d.bias))
        out.append(d)
    return dataclasses.replace(sc, disturbances=tuple(out))


def noise_job(job: tuple[str, float]) -> dict:
    from mmsim.sim.runner import Runner

    part, k = job
    sc = scaled_odometry(_scenario("noisy_odometry"), k if part != "bias" else 0.0, k if part != "noise" else 0.0)
    r = Runner(sc, controller="paper").run()
    s = r.summary()["tracking"]
    return {"part": part, "scale": k, **_outcome(r), "max_path_error_mm": round(1000 * s["max_path_error_m"], 1),
            "rms_path_error_mm": round(1000 * s["rms_path_error_m"], 1)}


def jump_job(job: tuple[str, str]) -> dict:
    import numpy as np

    from mmsim.scenario.types import Printed
    from mmsim.sim.runner import Runner

    name, variant = job
    sc = _scenario(name)
    controller = "paper" if variant.startswith("paper") else "printed"
    if variant == "printed, S_BA_jump":
        sc = dataclasses.replace(sc, printed=Printed(S_BA_jump=True))
    elif variant == "paper, width 0":
        sc = dataclasses.replace(sc, gains=dataclasses.replace(sc.gains, coordination_width=0.0))
    r = Runner(sc, controller=controller).run()
    S = r.telemetry["S_BA"].astype(float)
    return {"scenario": name, "variant": variant, **_outcome(r), "jumps": int(np.sum(np.abs(np.diff(S)) > JUMP)),
            "S_BA": [round(float(S.min()), 3), round(float(S.max()), 3)]}


def cell(r: dict) -> str:
    if r["status"] == "refused":
        return f"refused ({r['reason'].split(':')[0]})"
    if r["status"] == "ok":
        return f"ok, {r['min_margin_mm']:.0f} mm"
    if r["status"] == "violated":
        return f"**violated**: {r['violations']}, {r['min_margin_mm']:.0f} mm"
    return f"{r['status']}, {r['min_margin_mm']:.0f} mm"


def table(rows: list[dict], row_key: str, col_key: str, text) -> str:
    cols = list(dict.fromkeys(r[col_key] for r in rows))
    keys = list(dict.fromkeys(r[row_key] for r in rows))
    lines = [f"| {row_key} | " + " | ".join(map(str, cols)) + " |", "|---|" + "---|" * len(cols)]
    for k in keys:
        by = {r[col_key]: r for r in rows if r[row_key] == k}
        lines.append(f"| {k} | " + " | ".join(text(by[c]) for c in cols) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", choices=("frames", "band", "noise", "jump"))
    ap.add_argument("--controllers", default="paper,printed", help="for frames: comma-separated names")
    ap.add_argument("--json", help="also write the rows as JSON")
    args = ap.parse_args(argv)
    names = sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))
    with ProcessPoolExecutor() as pool:
        if args.study == "frames":
            controllers = args.controllers.split(",")
            rows = list(pool.map(frames_job, [(n, c, m) for c in controllers for n in names for m in MOTIONS]))
            for c in controllers:
                print(f"\n{c}\n")
                print(table([dict(r, key=r["scenario"]) for r in rows if r["controller"] == c],
                            "scenario", "motion", cell))
        elif args.study == "band":
            margins = (None, 0.0, 0.05, 0.1)
            rows = list(pool.map(band_job, [(n, c, m) for c in ("paper", "printed") for n in names
                                             for m in margins]))
            for c in ("paper", "printed"):
                print(f"\n{c}\n")
                print(table([dict(r, band="fixed" if r["margin"] is None else f"height, margin {r['margin']} m")
                             for r in rows if r["controller"] == c], "scenario", "band", cell))
        elif args.study == "noise":
            rows = list(pool.map(noise_job, [(p, k) for p in ("noise", "bias", "both") for k in NOISE_SCALES]))
            print(table(rows, "part", "scale", lambda r: f"{cell(r)}; path error {r['rms_path_error_mm']:.1f} "
                                                         f"/ {r['max_path_error_mm']:.0f} mm"))
        else:
            variants = ("printed", "printed, S_BA_jump", "paper", "paper, width 0")
            rows = list(pool.map(jump_job, [(n, v) for n in names for v in variants]))
            print(table(rows, "scenario", "variant", lambda r: f"{cell(r)}; {r['jumps']} jumps"))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
