"""A scenario's [check] table (mmsim/scenario/check_table.py) and how mmsim.testing merges and applies it: the
loader's checks name `check.<key>`, a controller's file is found beside the scenario file, a name given in
code is a UsageError and one from the file a ScenarioError, and `judge` holds a run to exactly the table's
terms. scenarios/README.md documents every key with its default."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from mmsim.errors import ScenarioError, UsageError
from mmsim.scenario.loader import parse_scenario
from mmsim.scenario.types import Check
from mmsim.testing import PATH_ERROR, check_settings, judge, runner_for

ROOT = Path(__file__).resolve().parent.parent
LINE = '[path]\ntype = "line"\nstart = [0.55, -0.15, 0.95]\nend = [0.75, -0.15, 0.95]\n'  # done in 1.4 s


def parse(check: str, top: str = "duration = 20.0\n", source: str = "cases/case.toml"):
    return parse_scenario(top + LINE + "[check]\n" + check, source)


def test_the_defaults_are_the_commands_own():
    assert parse("").check == Check() == Check("guarded", "analytic", None, True, None, 0.0)


def test_a_controllers_file_is_found_beside_the_scenario_file():
    assert parse('controller = "ctrl/mine.py:Mine"\n').check.controller == "cases/ctrl/mine.py:Mine"
    assert parse('controller = "../mine.py:Mine"\n').check.controller == "mine.py:Mine"
    assert parse('controller = "/abs/mine.py:Mine"\n').check.controller == "/abs/mine.py:Mine"
    assert parse('controller = "my_pkg.mine:Mine"\n').check.controller == "my_pkg.mine:Mine"  # a module: as given


@pytest.mark.parametrize("check, field, message", [
    ("ik = 3\n", "check.ik", "must be a string, got an integer 3"),
    ('controller = " "\n', "check.controller", "must not be empty"),
    ("duration = 0\n", "check.duration", "must be > 0"),
    ("duration = inf\n", "check.duration", "must be finite"),
    ("complete = 1\n", "check.complete", "must be true or false"),
    ("max_path_error_m = -0.01\n", "check.max_path_error_m", "must be > 0"),
    ("max_path_error_m = 0.01\nafter_s = -1\n", "check.after_s", "must be >= 0"),
    ("after_s = 1.0\n", "check.after_s", "set check.max_path_error_m too"),
    ("max_path_error_m = 0.01\nafter_s = 20.0\n", "check.after_s", "must be < the run's 20.0 s"),
    ("max_path_error_m = 0.01\nafter_s = 5.0\nduration = 5.0\n", "check.after_s", "must be < the run's 5.0 s"),
    ("seed = 1\n", "check.seed", "unknown key; allowed keys here: after_s, complete, controller, duration, ik"),
], ids=["ik_type", "empty_controller", "zero_duration", "inf_duration", "complete_type", "negative_bound",
        "negative_after", "after_without_bound", "after_at_the_end", "after_at_the_checks_end", "unknown_key"])
def test_rejections_name_the_field(check, field, message):
    with pytest.raises(ScenarioError) as e:
        parse(check)
    assert e.value.field == field and message in e.value.message


def test_an_unknown_name_is_the_files_error_when_the_file_gave_it_and_the_callers_otherwise():
    sc = parse('controller = "nobody"\nik = "fast"\n')
    with pytest.raises(ScenarioError) as e:
        check_settings(sc, ik="mink")
    assert str(e.value).startswith("cases/case.toml: check.controller: unknown controller 'nobody'")
    with pytest.raises(ScenarioError, match=r"check\.ik: unknown IK 'fast'"):
        check_settings(sc, controller="paper")
    assert check_settings(sc, controller="paper", ik="mink") == dataclasses.replace(sc.check, controller="paper", ik="mink")
    with pytest.raises(UsageError, match="unknown controller 'other'") as e:
        check_settings(parse(""), controller="other")
    assert not isinstance(e.value, ScenarioError)
    with pytest.raises(UsageError, match=r"after_s = 30\.0 for cases/case\.toml: the path error would never count"):
        check_settings(parse(""), max_path_error_m=0.01, after_s=30.0)
    with pytest.raises(UsageError, match=r"max_path_error_m = nan for cases/case\.toml: must be a finite number > 0"):
        check_settings(parse(""), max_path_error_m=float("nan"))


def test_judge_holds_a_run_to_the_tables_terms():
    short = parse("", top="duration = 0.3\n")  # 0.3 s: the wrist is still on its way, within 35 mm of the line
    result = runner_for(short, short.check).run()
    assert result.verdict.status == "incomplete"
    assert judge(result, Check()).failure == "incomplete"
    assert judge(result, Check(complete=False)).held
    assert judge(result, Check(complete=False, max_path_error_m=0.1)).held
    tight = judge(result, Check(complete=False, max_path_error_m=0.001))
    assert tight.failure == PATH_ERROR and tight.exit_status == 1 and "from the path at t =" in tight.reason
    # From after_s on only: the wrist, which starts 34 mm from the line, is nearer to it by then.
    late = judge(result, Check(complete=False, max_path_error_m=0.001, after_s=0.2))

    def mm_and_t(reason):
        return tuple(float(x) for x in re.fullmatch(r"the wrist was (\S+) mm from the path at t = (\S+) s, .*", reason).groups())

    (worst, t0), (late_worst, t1) = mm_and_t(tight.reason), mm_and_t(late.reason)
    assert late.failure == PATH_ERROR and t0 < 0.2 <= t1 and late_worst < worst


def test_the_path_error_bound_is_the_wrists_own_distance_from_the_path():
    """Just above the worst distance of the simulated wrist from the segment it holds, just below it fails;
    the distance is computed here from the wrist's positions, not by mmsim's path tracking."""
    sc = parse("", top="duration = 0.3\n")
    result = runner_for(sc, sc.check).run()
    a, b = np.array([0.55, -0.15, 0.95]), np.array([0.75, -0.15, 0.95])
    w = result.wrist.astype(np.float64)
    u = np.clip((w - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    worst = float(np.max(np.linalg.norm(w - (a + u[:, None] * (b - a)), axis=1)))
    assert worst > 0.01  # the wrist starts centimetres from the line
    assert judge(result, Check(complete=False, max_path_error_m=1.01 * worst)).held
    assert judge(result, Check(complete=False, max_path_error_m=0.99 * worst)).failure == PATH_ERROR


def test_the_schema_page_lists_every_key_with_its_default():
    section = (ROOT / "scenarios" / "README.md").read_text().split("## `[check]`", 1)[1].split("\n## ", 1)[0]
    rows = dict(re.findall(r"^\| `(\w+)` \| [^|]* \| [^|]* \| ([^|]*) \|", section, flags=re.MULTILINE))
    shown = {str: lambda v: f'`"{v}"`', bool: lambda v: str(v).lower(), float: repr, type(None): lambda v: "none"}
    assert {k: v.strip() for k, v in rows.items()} == {
        f.name: shown[type(f.default)](f.default) for f in dataclasses.fields(Check)}
