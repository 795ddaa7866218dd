"""What a numba kernel would cost a fresh `mmsim run`: the numbers behind benchmarks/README.md's "A compiled
kernel" section.

    python -m venv /tmp/nb && /tmp/nb/bin/pip install numba   # numba is not one of mmsim's requirements
    /tmp/nb/bin/python benchmarks/numba_cost.py [--repeats 3]

The kernel is one piece of a guarded tick written for numba: the safety filter's barrier rows
(`WorkspaceSafetyFilter.barrier_rows`: six trigonometric calls and some forty operations on the Puma's
geometry). Each repeat runs two fresh processes on an empty cache folder (`NUMBA_CACHE_DIR`): the first
compiles the kernel and caches it, the second loads it from the cache, as a user's second `mmsim run` would.
Each process reports the time to import numba, the time of the kernel's first call (the compilation, or the
cache's load) and the kernel's cost per call afterwards (its dispatch included). The same rows in plain Python
(`barrier_rows` itself, on floats) are timed beside it. Minimum over the repeats.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap

CHILD = textwrap.dedent("""
    import json, math, time, timeit
    t0 = time.perf_counter()
    import numba
    t1 = time.perf_counter()

    @numba.njit(cache=True)
    def barrier_rows(q1, q2, q3, a2, a3, d3, d4, P_out, P_in, r_cyl, kappa):
        s3, c3 = math.sin(q3), math.cos(q3)
        c2, s2 = math.cos(q2), math.sin(q2)
        c23, s23 = math.cos(q2 + q3), math.sin(q2 + q3)
        u, w = a3 * c23 - d4 * s23, a3 * s23 + d4 * c23
        rho, z = a2 * c2 + u, a2 * s2 + w
        P2 = rho * rho + z * z + d3 * d3
        G = 2.0 * a2 * (a3 * s3 + d4 * c3)
        h_out, h_in = P_out * P_out - P2, P2 - P_in * P_in
        h_cyl = rho * rho + d3 * d3 - r_cyl * r_cyl
        return G, -kappa * h_out, kappa * h_in, -2.0 * rho * z, -2.0 * rho * w, -kappa * h_cyl, math.sqrt(P2)

    args = (0.1, -0.6, 2.9, 0.4318, 0.0203, 0.15005, 0.4318, 0.83, 0.33, 0.2, 5.0)
    t2 = time.perf_counter()
    barrier_rows(*args)
    t3 = time.perf_counter()
    n = 100000
    per_call = timeit.timeit(lambda: barrier_rows(*args), number=n) / n
    print(json.dumps({"import_s": t1 - t0, "first_call_s": t3 - t2, "per_call_us": 1e6 * per_call,
                      "numba": numba.__version__}))
""")


def child(script: str, cache: str) -> dict:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run([sys.executable, script], env=env, capture_output=True, text=True, check=True)
    return json.loads(out.stdout)


def python_rows_us() -> float:
    """`WorkspaceSafetyFilter.barrier_rows` in plain Python, per call [us]."""
    import timeit

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import bench  # the benchmark's scene (bench puts the checkout on sys.path)
    from mmsim.sim.runner import Runner

    controller = Runner(bench.scenario(1.0), controller="guarded").parts.controller
    rows = controller.joint_stages[0].barrier_rows
    q = (0.1, -0.6, 2.9)
    n = 100000
    return 1e6 * timeit.timeit(lambda: rows(q), number=n) / n


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    try:
        import numba  # noqa: F401
    except ImportError:
        print("numba is not installed here; see this script's docstring", file=sys.stderr)
        return 2
    cold, cached = [], []
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as here:  # the kernel's module and its cache, new each repeat
            script, cache = os.path.join(here, "kernel.py"), os.path.join(here, "cache")
            with open(script, "w") as f:
                f.write(CHILD)
            cold.append(child(script, cache))
            cached.append(child(script, cache))
    best = {kind: {k: min(r[k] for r in rows) for k in ("import_s", "first_call_s", "per_call_us")}
            for kind, rows in (("compiled", cold), ("from the cache", cached))}
    print(f"numba {cold[0]['numba']}, python {sys.version.split()[0]}; minimum of {args.repeats} fresh processes each")
    for kind, b in best.items():
        print(f"  {kind:15s} import numba {b['import_s']:.2f} s, first call {b['first_call_s']:.2f} s, "
              f"then {b['per_call_us']:.2f} us a call; a fresh process pays {b['import_s'] + b['first_call_s']:.2f} s")
    try:
        print(f"  plain Python   barrier_rows {python_rows_us():.2f} us a call")
    except Exception as err:  # mmsim's own requirements missing from this environment
        print(f"  plain Python   not timed here ({err})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
