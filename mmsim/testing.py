"""One call for a user's own CI: run a scenario and fail, with the verdict's reason, unless it holds.

    from mmsim.testing import assert_holds

    def test_the_bench_wipe_keeps_the_workspace():
        assert_holds("scenarios/my_bench_wipe.toml")                  # the workspace, the path, no fault

    def test_my_controller_tracks_within_5_mm():
        assert_holds("u_turn", controller="my_module:MyController", max_path_error_m=0.005, after_s=5.0)

The check is the same one `mmsim run` and `mmsim check` make (the workspace at every physics step of the
simulated state, the path completed, no fault), and the failure message is the verdict's one sentence.
"""

from __future__ import annotations

import os

import numpy as np

from mmsim.output.result import Result
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.scenario.types import Scenario


def assert_holds(scenario: Scenario | str | os.PathLike, *, controller="guarded", ik: str = "analytic",
                 duration: float | None = None, seed: int | None = None, complete: bool = True,
                 max_path_error_m: float | None = None, after_s: float = 0.0) -> Result:
    """Run `scenario` and return its Result; raise AssertionError with the reason when it does not hold.

    scenario: a Scenario, a scenario file, or a shipped scenario's name ("u_turn"). controller, ik: as
    `mmsim run --controller/--ik` (a name, MODULE:CLASS, or a Controller subclass). duration [s], seed:
    override the scenario's. complete: also require that the path is completed (else only that the
    workspace held and nothing faulted). max_path_error_m: also require the wrist within this 3-D distance
    of the path [m] from after_s [s] of simulated time on.
    """
    __tracebackhide__ = True  # pytest reports the failure at the caller's line, with the reason only
    from mmsim.sim.runner import Runner

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    sc = with_overrides(sc, duration=duration, seed=seed)
    result = Runner(sc, controller=controller, ik=ik).run()
    v = result.verdict
    allowed = ("ok",) if complete else ("ok", "incomplete")
    if v.status not in allowed:
        raise AssertionError(f"{sc.name} [{result.controller}, ik {result.ik}]: {v.status}: {v.reason}")
    if max_path_error_m is not None:
        late = result.t >= after_s
        worst = float(np.max(result.path_error[late])) if np.any(late) else 0.0
        if worst > max_path_error_m:
            at = float(result.t[late][int(np.argmax(result.path_error[late]))])
            raise AssertionError(f"{sc.name} [{result.controller}]: the wrist was {1000 * worst:.1f} mm from the path at "
                                 f"t = {at:.2f} s, more than {1000 * max_path_error_m:.1f} mm")
    return result
