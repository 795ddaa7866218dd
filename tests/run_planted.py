"""Plant each error of tests/planted in a scratch copy of the repository and run the tests that must catch it.

    python tests/run_planted.py                 # every plant
    python tests/run_planted.py -k S_AB -k kappa  # plants whose name contains one of these
    python tests/run_planted.py --list

Each plant runs `python -m pytest -x -q` on its tests in its own copy (the copy's `mmsim` is imported: the
current folder comes first on sys.path), with the interpreter running this script. A plant is "caught" when
those tests fail, "MISSED" when they pass. Exit status 1 if any plant was missed or no longer applies.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from planted import ROOT, Plant, catalogue  # noqa: E402

COPIED = ("mmsim", "tests", "models", "scenarios", "docs", "benchmarks", "pyproject.toml", "README.md", "LICENSE")
IGNORED = shutil.ignore_patterns("__pycache__", ".pytest_cache", ".hypothesis", "*.rrd")


def run_one(plant: Plant, timeout_s: float) -> tuple[str, float, str]:
    """('caught' | 'MISSED' | 'stale' | 'timeout', seconds, the last lines of pytest's output)."""
    with tempfile.TemporaryDirectory(prefix="mmsim-planted-") as tmp:
        root = Path(tmp)
        for name in COPIED:
            src = ROOT / name
            if src.is_dir():
                shutil.copytree(src, root / name, ignore=IGNORED)
            elif src.exists():
                shutil.copy2(src, root / name)
        try:
            plant.apply(root)
        except ValueError as err:
            return "stale", 0.0, str(err)
        t0 = time.perf_counter()
        cmd = [sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *plant.tests]
        try:
            proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=timeout_s)
        except subprocess.TimeoutExpired:
            return "timeout", time.perf_counter() - t0, ""
        tail = "\n".join(proc.stdout.strip().splitlines()[-3:])
        return ("caught" if proc.returncode != 0 else "MISSED"), time.perf_counter() - t0, tail


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-k", action="append", default=[], help="only plants whose name contains this (repeatable)")
    ap.add_argument("--list", action="store_true", help="list the plants and their tests, run nothing")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per plant (default 600)")
    args = ap.parse_args(argv)
    plants = [p for p in catalogue() if not args.k or any(k in p.name for k in args.k)]
    if args.list:
        for p in plants:
            print(f"{p.name}: {p.path}\n    {' '.join(p.tests)}")
        return 0
    bad = 0
    for p in plants:
        status, seconds, tail = run_one(p, args.timeout)
        bad += status != "caught"
        print(f"{status:8s} {seconds:6.1f} s  {p.name}", flush=True)
        if status != "caught" and tail:
            print("         " + tail.replace("\n", "\n         "))
    print(f"{len(plants) - bad} of {len(plants)} planted errors caught")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
