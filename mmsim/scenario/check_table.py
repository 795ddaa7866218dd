"""A scenario's [check] table: how `mmsim check`, `pytest --mmsim` and `mmsim.testing.assert_holds` judge its
run (scenarios/README.md). The controller and IK names are only checked to be strings here; they are resolved,
and an unknown one reported against `check.controller` or `check.ik`, by `mmsim.testing.check_settings`.
"""

from __future__ import annotations

import os

from mmsim.scenario.toml_table import Table
from mmsim.scenario.types import Check

def parse_check(t: Table, duration: float, max_duration_s: float) -> Check:
    """The [check] table t of a scenario whose duration is `duration` [s]; a run is at most max_duration_s."""
    t.allow(("controller", "ik", "duration", "complete", "max_path_error_m", "after_s"))
    names = {key: t.text(key, getattr(Check, key)) for key in ("controller", "ik")}
    for key, name in names.items():
        if not name.strip():
            t.fail(key, "must not be empty")
    module, colon, cls = names["controller"].rpartition(":")
    if colon and (module.endswith(".py") or "/" in module) and not os.path.isabs(module):
        # a controller's file is found beside the scenario file, wherever mmsim runs
        names["controller"] = f"{os.path.normpath(os.path.join(os.path.dirname(t.source), module))}:{cls}"
    check = Check(**names, duration=t.num("duration", None, gt=0.0, le=max_duration_s),
                  complete=t.flag("complete", Check.complete), max_path_error_m=t.num("max_path_error_m", None, gt=0.0),
                  after_s=t.num("after_s", Check.after_s, ge=0.0))
    if "after_s" in t.data and check.max_path_error_m is None:
        t.fail("after_s", "is when the path error starts to count; set check.max_path_error_m too")
    run_s = duration if check.duration is None else check.duration
    if check.after_s >= run_s:
        t.fail("after_s", f"must be < the run's {run_s} s, got {check.after_s} s: the path error would never count")
    return check
