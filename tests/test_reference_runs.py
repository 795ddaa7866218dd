"""Results unchanged by the faster loop: every shipped scenario under every shipped controller gives, over its
first seconds, the verdict, the summary and the arrays stored before the loop was made faster
(tests/reference_runs.py), bit for bit or within the tolerances stated there. The full-length check of
every pair is `python tests/reference_runs.py --check`."""

from __future__ import annotations

import pytest

from reference_runs import CONTROLLERS, SOLVER_DEPENDENT, differences, environment, fingerprint, load, run, scenario_names

STORED = load()
SAME_PACKAGES = STORED["environment"] == environment()
PAIRS = [(s, c) for s in scenario_names() for c in CONTROLLERS]


def test_every_pair_is_stored():
    assert sorted(STORED["short"]) == sorted(f"{s}/{c}" for s, c in PAIRS)


@pytest.mark.parametrize("scenario, controller", PAIRS, ids=[f"{s}-{c}" for s, c in PAIRS])
def test_the_run_is_the_stored_one(scenario, controller):
    if controller in SOLVER_DEPENDENT and not SAME_PACKAGES:
        pytest.skip(f"its QP's solutions depend on the packages' versions: stored with {STORED['environment']}, "
                    f"here {environment()}")
    want = STORED["short"][f"{scenario}/{controller}"]
    got = fingerprint(run(scenario, controller, STORED["short_s"]))
    assert differences(want, got) == []
