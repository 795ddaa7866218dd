"""`mmsim.parallel`: this process and the worker processes share the tasks and the results come back in the
tasks' order, the shared object crosses once to each worker process, a process holds no queue near the end,
and an error on either side ends the call.

The tasks here coordinate through files in a temporary folder (a task waits for another to have run
elsewhere), so what they check does not depend on the machine's speed; DEADLINE_S only keeps a broken pool
from hanging the suite (a wait that runs out makes the test fail, it is never what passes it).
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from mmsim.parallel import Interrupted, in_flight, run_parallel

DEADLINE_S = 120.0


class Shared:
    """What every task gets: a folder and the calling process's id. Counts, in the process that pickles it,
    how often it was pickled (each time it is sent to a worker process)."""

    pickled = 0

    def __init__(self, folder: Path, parent: int):
        self.folder, self.parent = Path(folder), parent

    def __reduce__(self):
        Shared.pickled += 1
        return Shared, (self.folder, self.parent)


def _mark(shared: Shared, k: int) -> None:
    """Task k ran in this process."""
    (shared.folder / f"{k}.{os.getpid()}").touch()


def _ran(shared: Shared, here: bool) -> int:
    """How many tasks have run in the calling process (here) or in the others."""
    return sum((int(p.suffix[1:]) == shared.parent) == here for p in shared.folder.iterdir())


def _wait_for(condition) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.01)


def whose(shared: Shared, k: int) -> tuple[int, int]:
    """(k, the process that ran it); task 0 waits until the other side (this process or not) has run one."""
    _mark(shared, k)
    if k == 0:
        _wait_for(lambda: _ran(shared, os.getpid() != shared.parent) > 0)
    return k, os.getpid()


def test_this_process_and_a_worker_process_share_the_tasks_and_the_results_keep_their_order(tmp_path):
    Shared.pickled = 0
    results = run_parallel(whose, Shared(tmp_path, os.getpid()), [(k,) for k in range(12)], workers=2)
    assert [k for k, _ in results] == list(range(12))
    pids = {pid for _, pid in results}
    assert os.getpid() in pids and len(pids) == 2  # this process and one worker process
    assert Shared.pickled == 1  # once, to the one worker process, not once per task it ran


def last_ones(shared: Shared, k: int) -> int:
    """In this process: wait until a worker process has run a task. In a worker process: wait until this
    process has run two, which it can only if the worker process holds no second task."""
    _mark(shared, k)
    if os.getpid() == shared.parent:
        _wait_for(lambda: _ran(shared, False) > 0)
    else:
        _wait_for(lambda: _ran(shared, True) >= 2)
    return os.getpid()


def test_near_the_end_a_worker_process_holds_one_task_at_a_time(tmp_path):
    pids = run_parallel(last_ones, Shared(tmp_path, os.getpid()), [(k,) for k in range(3)], workers=2)
    assert sorted(pid == os.getpid() for pid in pids) == [False, True, True]


def test_a_worker_process_holds_a_second_task_only_while_plenty_are_left():
    assert in_flight(1, 2, 100) == 2 and in_flight(3, 4, 100) == 6  # one running, one waiting, each
    assert in_flight(1, 2, 4) == 1 and in_flight(1, 2, 0) == 1 and in_flight(3, 4, 8) == 3


def fail_on(shared: Shared, k: int, side: str) -> int:
    """Raises where `side` says (`here`: in this process; `there`: in a worker process); on the other side
    it waits until a task ran on this one, so that both sides take part."""
    here = os.getpid() == shared.parent
    _mark(shared, k)
    if here == (side == "here"):
        raise ValueError(f"task {k} failed {side}")
    _wait_for(lambda: _ran(shared, not here) > 0)
    return k


@pytest.mark.parametrize("side", ["here", "there"])
def test_an_error_in_a_task_on_either_side_ends_the_call(tmp_path, side):
    with pytest.raises(ValueError, match=f"failed {side}"):
        run_parallel(fail_on, Shared(tmp_path, os.getpid()), [(k, side) for k in range(8)], workers=2)


def test_an_interrupt_keeps_the_finished_results_in_their_places(tmp_path):
    calls = []

    def progress(done, total):
        calls.append(done)
        raise KeyboardInterrupt  # Ctrl-C as the first task ends

    with pytest.raises(Interrupted) as stop:
        run_parallel(whose, Shared(tmp_path, os.getpid()), [(k,) for k in range(12)], workers=2, progress=progress)
    results = stop.value.results
    assert calls == [1] and len(results) == 12
    kept = [k for k, r in enumerate(results) if r is not None]
    assert kept and all(results[k][0] == k for k in kept)
