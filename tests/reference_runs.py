"""Reference values: what every shipped scenario gives under every shipped controller, stored from the code
as it was before the closed loop was made faster, so that a faster loop can be held to the same results.

    python tests/reference_runs.py --write       # store them (only for a change of behaviour on purpose)
    python tests/reference_runs.py --write --controller NAME   # store again one controller's pairs only
    python tests/reference_runs.py --check       # every pair at full length, against tests/data (slow)

A fingerprint of a run is its verdict, its summary's numbers (wall times left out), a SHA-256 of each array
of its Result (bit for bit), and the arrays themselves decimated (every DECIMATE-th row), which a check within a
tolerance compares when the bits differ. The suite (tests/test_reference_runs.py) runs every pair for
SHORT_S simulated seconds; `--check` runs them at their scenarios' full durations.
"""

from __future__ import annotations

import argparse
import gzip
import hashlib
import json
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DATA = ROOT / "tests" / "data" / "reference_runs.json.gz"
CONTROLLERS = ("guarded", "paper", "printed", "resolved_rate", "whole_body_mink")
SHORT_S = 3.0  # [s] simulated, per pair, in the suite
DECIMATE = 20  # rows kept of the arrays compared within a tolerance
# Tolerances of the decimated arrays when the bits differ [their units]: a physics step's rounding grows to
# about this over a short run (measured between mujoco releases the ranges allow).
TOLERANCE = {"P_step": 1e-6, "horizontal_step": 1e-6, "wrist": 1e-6, "base_pose": 1e-6, "ctrl": 1e-4,
             "path_error": 1e-6, "telemetry": 1e-4}
WALL_KEYS = {"wall_time_s", "real_time_factor"}
# The packages whose versions the numbers depend on; a controller that solves a QP every tick with daqp's
# active-set method (the whole-body baseline) gives other numbers with another daqp (0.8 and 0.11 differ by
# 0.3 mm of path error), which the pairs of every other controller do not.
PACKAGES = ("mujoco", "numpy", "daqp", "mink")
SOLVER_DEPENDENT = ("whole_body_mink",)


def environment() -> dict[str, str]:
    from importlib.metadata import version

    return {name: version(name) for name in PACKAGES}


def scenario_names() -> list[str]:
    return sorted(p.stem for p in (ROOT / "scenarios").glob("*.toml"))


def _arrays(result) -> dict[str, np.ndarray]:
    out = {name: np.asarray(getattr(result, name)) for name in
           ("t", "P_step", "horizontal_step", "wrist", "base_pose", "ctrl", "path_error")}
    if result.telemetry:
        out["telemetry"] = np.column_stack([result.telemetry[k] for k in sorted(result.telemetry)])
    return out


def _numbers(summary: dict, prefix: str = "") -> dict[str, object]:
    """The summary flattened to dotted keys, without its wall-clock numbers."""
    flat = {}
    for key, value in summary.items():
        if key in WALL_KEYS:
            continue
        if isinstance(value, dict):
            flat.update(_numbers(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def _rounded(a: np.ndarray) -> list:
    """The array's rows as lists of floats to 9 significant digits (a float32's precision, a small file)."""
    return np.vectorize(lambda x: float(f"{x:.9g}"), otypes=[float])(a).tolist() if a.size else a.tolist()


def fingerprint(result, decimated: bool = True) -> dict:
    """The run's verdict, summary numbers, array digests and shapes, and (decimated) its arrays thinned out."""
    arrays = _arrays(result)
    out = {"verdict": list(result.verdict), "summary": _numbers(result.summary()),
           "sha256": {k: hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() for k, a in arrays.items()},
           "shape": {k: list(a.shape) for k, a in arrays.items()}}
    if decimated:
        out["decimated"] = {k: _rounded(a[::DECIMATE]) for k, a in arrays.items()}
    return out


def run(scenario: str, controller: str, duration: float | None):
    from mmsim.scenario.loader import load_scenario, with_overrides
    from mmsim.sim.runner import Runner

    sc = load_scenario(ROOT / "scenarios" / f"{scenario}.toml")
    return Runner(with_overrides(sc, duration=duration), controller=controller).run()


def differences(want: dict, got: dict) -> list[str]:
    """What differs beyond the tolerances, one line each (empty: the same, bit for bit or within them)."""
    out = []
    if want["verdict"][0] != got["verdict"][0] or want["verdict"][1] != got["verdict"][1]:
        out.append(f"verdict {got['verdict']} instead of {want['verdict']}")
    for key, value in want["summary"].items():
        other = got["summary"].get(key, "missing")
        if isinstance(value, float) and isinstance(other, float):
            if not math.isclose(value, other, rel_tol=1e-6, abs_tol=1e-6):
                out.append(f"summary {key}: {other} instead of {value}")
        elif value != other:
            out.append(f"summary {key}: {other} instead of {value}")
    for key, digest in want["sha256"].items():
        if got["sha256"].get(key) == digest:
            continue
        if got["shape"].get(key) != want["shape"][key]:
            out.append(f"{key}: shape {got['shape'].get(key)} instead of {want['shape'][key]}")
            continue
        if "decimated" not in want:  # a full run's: digests only, and its summary's numbers above
            out.append(f"{key}: not bit for bit the same (its summary's numbers are compared above)")
            continue
        a, b = np.asarray(want["decimated"][key], float), np.asarray(got["decimated"][key], float)
        worst = float(np.nanmax(np.abs(a - b))) if a.size else 0.0
        if not worst <= TOLERANCE.get(key, 0.0):
            out.append(f"{key}: differs by {worst:.3g} (tolerance {TOLERANCE.get(key, 0.0):g})")
    return out


def load() -> dict:
    with gzip.open(DATA, "rt") as f:
        return json.load(f)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="store the short runs' and the full runs' fingerprints")
    ap.add_argument("--check", action="store_true", help="every pair at full length against the stored values")
    ap.add_argument("--controller", choices=CONTROLLERS, help="with --write: store again only this controller's "
                    "pairs (its behaviour changed on purpose), keeping the others' stored values")
    ap.add_argument("--tolerant", action="store_true", help="with --check: pass a full run whose bits differ but "
                    "whose verdict and summary's numbers agree")
    args = ap.parse_args(argv)
    sys.path.insert(0, str(ROOT))
    pairs = [(s, c) for s in scenario_names() for c in CONTROLLERS]
    if args.write:
        data = {"short_s": SHORT_S, "environment": environment(), "short": {}, "full": {}}
        if args.controller:
            data = load()
            if data["environment"] != environment():
                print(f"stored with {data['environment']}, here {environment()}: store them all", file=sys.stderr)
                return 2
            pairs = [(s, c) for s, c in pairs if c == args.controller]
        for s, c in pairs:
            data["short"][f"{s}/{c}"] = fingerprint(run(s, c, SHORT_S))
            data["full"][f"{s}/{c}"] = fingerprint(run(s, c, None), decimated=False)  # digests and numbers
            print(f"stored {s}/{c}", flush=True)
        DATA.parent.mkdir(exist_ok=True)
        with gzip.open(DATA, "wt") as f:
            json.dump(data, f)
        return 0
    if args.check:
        stored, bad = load()["full"], 0
        for s, c in pairs:
            diff = differences(stored[f"{s}/{c}"], fingerprint(run(s, c, None), decimated=False))
            if args.tolerant:
                diff = [d for d in diff if "not bit for bit" not in d]
            bits = "the same" if not diff else "DIFFERENT"
            print(f"{bits:9s} {s}/{c}" + "".join(f"\n    {d}" for d in diff), flush=True)
            bad += bool(diff)
        return 1 if bad else 0
    ap.print_help()
    return 2


if __name__ == "__main__":
    sys.exit(main())
