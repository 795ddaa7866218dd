"""One call for a user's own CI: run a scenario and fail, with the verdict's reason, unless it holds.

    from mmsim.testing import assert_holds

    def test_the_bench_wipe_keeps_the_workspace():
        assert_holds("scenarios/my_bench_wipe.toml")                  # the workspace, the path, no fault

    def test_my_controller_tracks_within_5_mm():
        assert_holds("u_turn", controller="my_module:MyController", max_path_error_m=0.005, after_s=5.0)

The check is the same one `mmsim run` and `mmsim check` make (the workspace at every physics step of the
simulated state, the path completed, no fault), and the failure message is the verdict's one sentence.

`mmsim check`, `pytest --mmsim` and `assert_holds` judge a run the same way, by the scenario's [check] table
(`mmsim.scenario.types.Check`) with their own options in its place where given: `check_settings` merges and
checks them, `runner_for` builds the run, `judge` says whether it held (an `Outcome`).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from mmsim.errors import ScenarioError, UsageError
from mmsim.output.result import Result
from mmsim.output.verdict import EXIT_STATUS, STATUSES
from mmsim.scenario.loader import load_scenario, with_overrides
from mmsim.scenario.types import Check, Scenario

PATH_ERROR = "path_error"  # a check's failure when the run held but the wrist strayed beyond max_path_error_m


class Outcome(NamedTuple):
    """A run as a check judged it: whether it held and, if not, which way and why."""

    result: Result
    failure: str | None  # None: it held; else a verdict status (`mmsim.output.verdict.STATUSES`) or PATH_ERROR
    reason: str | None  # the one sentence that says why; None when it held

    @property
    def held(self) -> bool:
        return self.failure is None

    @property
    def exit_status(self) -> int:
        if self.failure is None:
            return 0
        if self.failure == PATH_ERROR:  # the task was not done as asked, as for a path left unfinished
            return EXIT_STATUS["incomplete"]
        return self.result.verdict.exit_status


def _rank(failure: str) -> float:
    """The verdicts' precedence, with a path error after every status but ok."""
    return STATUSES.index(failure) if failure in STATUSES else STATUSES.index("ok") - 0.5


def worst_failure(outcomes: Iterable[Outcome]) -> Outcome | None:
    """The failed outcome of highest precedence (the first of equal ones); None when every one held."""
    return min((o for o in outcomes if not o.held), key=lambda o: _rank(o.failure), default=None)


def check_settings(scenario: Scenario, *, controller=None, ik: str | None = None, duration: float | None = None,
                   complete: bool | None = None, max_path_error_m: float | None = None,
                   after_s: float | None = None) -> Check:
    """The scenario's [check] table with each value given here in its place (None: the table's), checked.

    An unknown controller or IK is a UsageError when it was given here, and a ScenarioError naming
    `check.controller` or `check.ik` when the scenario file gave it; so is a bound that cannot hold.
    """
    from mmsim.control.registry import check_ik, controller_class

    given = {"controller": controller, "ik": ik, "duration": duration, "complete": complete,
             "max_path_error_m": max_path_error_m, "after_s": after_s}
    check = dataclasses.replace(scenario.check, **{k: v for k, v in given.items() if v is not None})

    where = scenario.source or scenario.name

    def fail(key: str, message: str) -> Exception:
        if given[key] is not None:
            return UsageError(f"{key} = {given[key]!r} for {where}: {message}")
        return ScenarioError(where, f"check.{key}", message)

    for key, resolve in (("controller", controller_class), ("ik", check_ik)):
        try:
            resolve(getattr(check, key))
        except UsageError as err:
            if given[key] is not None:
                raise
            raise fail(key, str(err)) from None
    for key in ("duration", "max_path_error_m", "after_s"):
        x = getattr(check, key)
        if x is not None and not (math.isfinite(x) and (x >= 0.0 if key == "after_s" else x > 0.0)):
            raise fail(key, f"must be a finite number {'>= 0' if key == 'after_s' else '> 0'}")
    run_s = scenario.duration if check.duration is None else check.duration
    if check.max_path_error_m is not None and check.after_s >= run_s:
        key = "after_s" if given["after_s"] is not None or given["duration"] is None else "duration"
        raise fail(key, f"the path error would never count: after_s = {check.after_s} s is not before the "
                        f"run's end at {run_s} s")
    return check


def runner_for(scenario: Scenario, check: Check, *, seed: int | None = None, recorder=None):
    """The `mmsim.sim.runner.Runner` of the scenario as the check runs it (its controller, IK, duration)."""
    from mmsim.sim.runner import Runner

    sc = with_overrides(scenario, duration=check.duration, seed=seed)
    return Runner(sc, controller=check.controller, ik=check.ik, recorder=recorder)


def judge(result: Result, check: Check) -> Outcome:
    """Whether the run held by the check's terms: its verdict ok (or incomplete, when completion is not
    required), and the wrist within max_path_error_m of the path from after_s on (measured from the
    simulated wrist: `Result.path_error`)."""
    v = result.verdict
    if v.status != "ok" and not (v.status == "incomplete" and not check.complete):
        return Outcome(result, v.status, v.reason)
    if check.max_path_error_m is not None:
        late = result.t >= check.after_s
        err = result.path_error[late].astype(np.float64)
        if err.size:
            i = int(np.argmax(np.where(np.isfinite(err), err, np.inf)))
            if not err[i] <= check.max_path_error_m:  # a NaN fails too
                at = float(result.t[late][i])
                return Outcome(result, PATH_ERROR, f"the wrist was {1000 * err[i]:.1f} mm from the path at t = "
                                                   f"{at:.2f} s, more than {1000 * check.max_path_error_m:.1f} mm")
    return Outcome(result, None, None)


def assert_holds(scenario: Scenario | str | os.PathLike, *, controller=None, ik: str | None = None,
                 duration: float | None = None, seed: int | None = None, complete: bool | None = None,
                 max_path_error_m: float | None = None, after_s: float | None = None) -> Result:
    """Run `scenario` and return its Result; raise AssertionError with the reason when it does not hold.

    scenario: a Scenario, a scenario file, or a shipped scenario's name ("u_turn"). controller, ik: as
    `mmsim run --controller/--ik` (a name, MODULE:CLASS, or a Controller subclass). duration [s], seed:
    override the scenario's. complete: also require that the path is completed (else only that the
    workspace held and nothing faulted). max_path_error_m: also require the wrist within this 3-D distance
    of the path [m] from after_s [s] of simulated time on. Each one left at None is the scenario's [check]
    table's (by default: guarded, analytic, the scenario's duration, complete, no path-error bound).
    """
    __tracebackhide__ = True  # pytest reports the failure at the caller's line, with the reason only
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    check = check_settings(sc, controller=controller, ik=ik, duration=duration, complete=complete,
                           max_path_error_m=max_path_error_m, after_s=after_s)
    outcome = judge(runner_for(sc, check, seed=seed).run(), check)
    if outcome.result.interrupted:  # Ctrl-C stops the caller's test session, as it would without mmsim
        raise KeyboardInterrupt
    if not outcome.held:
        r = outcome.result
        raise AssertionError(f"{sc.name} [{r.controller}, ik {r.ik}]: {outcome.failure}: {outcome.reason}")
    return outcome.result
