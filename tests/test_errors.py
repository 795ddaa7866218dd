"""mmsim's errors (`mmsim.errors`) cross process boundaries as themselves: every MmsimError subclass pickles
and unpickles with its type, message and attributes, so an error a worker raises arrives in the parent as
that error (`mmsim.parallel`), not as a broken process pool."""

from __future__ import annotations

import copy
import pickle

import pytest

from mmsim.errors import MmsimError, OutputError, PathError, ScenarioError, SingularJacobianError

# The constructor arguments of the errors whose __init__ is their own (not Exception's message alone). A new
# subclass with its own __init__ must be added here: the test below fails for it until it is.
EXAMPLES = {
    ScenarioError: [("scenarios/line.toml", "start.arm_deg[0]", "beyond its limits"),
                    ("scenario 'case'", "", "no field to name")],
    PathError: [("waypoints", "must be finite, got (nan, 0.0, 1.0)", 2), ("radius", "must be > 0, got -1.0")],
    OutputError: [("the recording: the disk is full", "the summary: the folder went away"), ()],
    SingularJacobianError: [("elbow", 1.5e-4, 1e-3)],
}


def _all_subclasses(cls: type) -> list[type]:
    out = []
    for sub in cls.__subclasses__():
        out += [sub, *_all_subclasses(sub)]
    return out


ERRORS = sorted({MmsimError, *_all_subclasses(MmsimError)}, key=lambda c: c.__name__)


def _examples(cls: type) -> list[MmsimError]:
    """Instances of cls: from EXAMPLES for the nearest class in its MRO that is there, else a message alone
    (failing when a class on the way has an __init__ of its own that EXAMPLES does not know)."""
    for k in cls.__mro__:
        if k in EXAMPLES:
            return [cls(*args) for args in EXAMPLES[k]]
        assert k is MmsimError or "__init__" not in vars(k), (
            f"{k.__name__} has an __init__ of its own: add its arguments to EXAMPLES")
        if k is MmsimError:
            break
    return [cls("a message")]


def _same(a: BaseException, b: BaseException) -> None:
    assert type(a) is type(b)
    assert str(a) == str(b) and a.args == b.args
    assert vars(a) == vars(b)


@pytest.mark.parametrize("cls", ERRORS, ids=[c.__name__ for c in ERRORS])
def test_every_error_pickles_with_its_message_and_attributes(cls):
    """Every subclass, found by walking MmsimError's subclasses: the same type, message, args and attributes
    after a pickle round trip (every protocol) and a copy; the exit status is the class's."""
    for err in _examples(cls):
        for protocol in range(pickle.HIGHEST_PROTOCOL + 1):
            back = pickle.loads(pickle.dumps(err, protocol))
            _same(back, err)
            assert back.exit_status == err.exit_status
        _same(copy.copy(err), err)
        _same(copy.deepcopy(err), err)


def test_the_attributes_come_back_by_name():
    """The attributes the callers read (the loader names the file's key from a PathError's parameter and
    index; the CLI prints a ScenarioError's field)."""
    err = pickle.loads(pickle.dumps(ScenarioError("a.toml", "path.radius", "must be > 0")))
    assert (err.path, err.field, err.message) == ("a.toml", "path.radius", "must be > 0")
    err = pickle.loads(pickle.dumps(PathError("waypoints", "must be finite", 2)))
    assert (err.parameter, err.index, err.message) == ("waypoints", 2, "must be finite")
    assert isinstance(err, ValueError) and str(err) == "waypoints[2] must be finite"
    err = pickle.loads(pickle.dumps(OutputError("a", "b")))
    assert err.messages == ("a", "b") and str(err) == "a; b"
    err = pickle.loads(pickle.dumps(SingularJacobianError("elbow", 1.5e-4, 1e-3)))
    assert (err.kind, err.measure_m, err.tol_m) == ("elbow", 1.5e-4, 1e-3)


def test_a_scenario_error_in_a_worker_arrives_as_itself(tmp_path):
    """run_parallel with two worker processes, each loading a scenario the loader refuses: the parent gets the
    ScenarioError (file, field and message), not a BrokenProcessPool."""
    from mmsim.parallel import run_parallel
    from mmsim.scenario.loader import load_scenario

    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\nduration = -1.0\n\n[path]\ntype = "line"\nstart = [0.55, -0.15, 1.0]\n'
                   'end = [3.55, -0.15, 1.0]\n')
    with pytest.raises(ScenarioError) as info:
        run_parallel(load_scenario, str(bad), [(), ()], workers=2)
    assert info.value.path == str(bad) and info.value.field == "duration"
    assert str(info.value).startswith(f"{bad}: duration: ")
