"""Independent runs in worker processes or on a Ray cluster: the one home of the machinery that
`mmsim sweep` (its trials) and `mmsim compare` (its scenario-controller pairs) share.

    results = run_parallel(fn, shared, tasks, workers=2)   # [fn(shared, *task) for task in tasks], in order

`fn` is a module-level function (workers import it by name); `shared` is what every task needs (a scenario),
sent once to each worker process (by its initializer, not with every task) and once to the Ray object store.
Results come back in the order of the tasks, whatever order the workers finish in; `progress(done, total)`
is called, in the calling thread, as each finishes.

`workers` counts the processes that compute, this one included: with K of them, K - 1 worker processes and
a thread of this process take the tasks in their order, each the next one as soon as it is free (a process
holds one more queued while plenty are left, none near the end), so no worker waits at the end for another
with a queue, and this process's thread is at work while the worker processes start.

Processes start from a forkserver where the platform has one (the server imports MuJoCo and mmsim once per
calling process, and every worker forks from it ready to run; no fork of a process that may hold MuJoCo or
threads), else they are spawned. Workers ignore Ctrl-C: the parent stops handing out tasks, cancels those
queued and waits for those running (its own thread's included).

A worker process that dies (SIGKILL from the OOM killer, a segfault, os._exit in a user's controller) costs
the task it was running, whose result is then `lost(shared, task, reason)`; the tasks queued to it run in a
fresh process. Each death takes one task, so a task that kills every process still ends the call.
"""

from __future__ import annotations

import collections
import concurrent.futures
import multiprocessing
import os
import queue
import signal
import threading
from collections.abc import Callable, Sequence
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from mmsim import DISTRIBUTION
from mmsim.errors import RunError, UsageError

RAY_HINT = f"pip install '{DISTRIBUTION}[cluster]'"
PRELOADED = ("mmsim.sim.runner",)  # what the forkserver imports before any worker forks from it

Progress = Callable[[int, int], None]  # (tasks done, tasks in all)
Lost = Callable[[Any, tuple, str], Any]  # (shared, task, reason): the result of a task whose process died


class Interrupted(KeyboardInterrupt):
    """Ctrl-C or SIGTERM while tasks ran: `results` holds, in the tasks' order, what the finished ones returned
    and None for the others (those running when it came are waited for and kept)."""

    def __init__(self, results: list):
        super().__init__()
        self.results = results


def worker_count(workers: int | None, n_tasks: int) -> int:
    """The processes to use: `workers` (default os.cpu_count()), never more than there are tasks, at least 1."""
    return max(1, min(workers or os.cpu_count() or 1, n_tasks or 1))


def run_parallel(fn: Callable[..., Any], shared: Any, tasks: Sequence[tuple], *, workers: int | None = None,
                 ray_address: str | None = None, progress: Progress | None = None, what: str = "task",
                 lost: Lost | None = None) -> list:
    """[fn(shared, *task) for task in tasks], computed in worker processes or on Ray, in the tasks' order.

    workers: processes that compute, this one included (default os.cpu_count(); 1 runs everything in this
    process, in the calling thread); ray_address: None for local processes, "" for a local Ray runtime
    (started and shut down here), otherwise a Ray cluster's address.
    what: the word for one task in error messages ("trial"). An exception in a task ends the whole call; an
    interrupt raises `Interrupted` with the results of the tasks that finished.
    lost(shared, task, reason): the result of a task whose worker process died, reason the sentence that says
    how ("the worker process running it died (killed by signal 9, SIGKILL)"); None: a RunError ends the call.
    """
    workers = worker_count(workers, len(tasks))
    report = progress or (lambda done, total: None)
    results: list = [None] * len(tasks)  # filled as tasks finish, so an interrupt keeps them
    try:
        if ray_address is not None:
            _run_on_ray(fn, shared, tasks, workers, ray_address, report, what, results, lost)
        elif workers == 1:
            for k, task in enumerate(tasks):
                results[k] = fn(shared, *task)
                report(k + 1, len(tasks))
        else:
            _run_in_pool(fn, shared, tasks, workers, report, results, _lost_or_error(lost, shared, what))
    except Interrupted:
        raise
    except KeyboardInterrupt:
        raise Interrupted(results) from None
    return results


def _pool_context(preload: Sequence[str]) -> multiprocessing.context.BaseContext:
    """forkserver where there is one (no fork of a process that may hold MuJoCo or threads), else spawn."""
    methods = multiprocessing.get_all_start_methods()
    if "forkserver" not in methods:
        return multiprocessing.get_context("spawn")
    ctx = multiprocessing.get_context("forkserver")
    # The server imports mmsim (numpy, MuJoCo) once; every worker forks from it ready to run.
    ctx.set_forkserver_preload(list(preload))
    return ctx


def _lost_or_error(lost: Lost | None, shared: Any, what: str) -> Callable[[tuple, str], concurrent.futures.Future]:
    """A finished future for a task whose worker process died: lost's result, or a RunError without it."""
    def outcome(task: tuple, reason: str) -> concurrent.futures.Future:
        future: concurrent.futures.Future = concurrent.futures.Future()
        if lost is None:
            future.set_exception(RunError(f"a {what} failed: {reason}"))
        else:
            future.set_result(lost(shared, task, reason))
        return future
    return outcome


class _Worker:
    """One worker process (a pool of one, so that a death names its task), the tasks handed to it in their
    order, and a fresh process in place of one that died."""

    def __init__(self, fn, shared):
        self.start = (fn, shared)
        self.pool: concurrent.futures.ProcessPoolExecutor | None = None
        self.processes: list = []  # the pool's process, kept to read its exit status after a death
        self.held: collections.deque = collections.deque()  # the tasks handed to it and not ended, in order
        self.queued_to_dead: set[int] = set()  # those held that were queued behind a task whose process died

    def submit(self, k: int, task: tuple) -> concurrent.futures.Future:
        if self.pool is None:
            fn, _ = self.start
            self.pool = concurrent.futures.ProcessPoolExecutor(
                1, mp_context=_pool_context((*PRELOADED, fn.__module__)),
                initializer=_start_worker, initargs=self.start)  # fn, shared: once per process
        try:
            future = self.pool.submit(_run_task, *task)
        except BrokenProcessPool:
            if self.held:  # it died running one, whose end is on its way to `dispatch`: k waits for that
                raise
            self.close()  # it died idle: a fresh one takes k
            self.pool, self.processes = None, []
            return self.submit(k, task)
        self.processes = self.processes or list(getattr(self.pool, "_processes", {}).values())
        self.held.append(k)
        return future

    def died(self, k: int) -> str:
        """Its process died running task k: how, as k's reason. The pool is closed (every task it held has
        ended with it), the next task starts a fresh one."""
        self.close()
        self.queued_to_dead = set(self.held) - {k}
        code = self.processes[0].exitcode if self.processes else None
        self.pool, self.processes = None, []
        if code is None:
            return "the worker process running it died"
        if code < 0:
            name = signal.Signals(-code).name if -code in signal.valid_signals() else "?"
            return f"the worker process running it died (killed by signal {-code}, {name})"
        return f"the worker process running it died (exited with status {code})"

    def close(self) -> None:
        """Cancel the tasks queued, wait for the one running (its result is kept)."""
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)


def _run_in_pool(fn, shared, tasks, workers, report, results: list, lost) -> None:
    """`workers - 1` worker processes and a thread of this process share the tasks, handed out as they free up.

    Three threads: the calling one waits for results and reports them (Ctrl-C lands there); `here` runs tasks
    in this process; `dispatch` owns the worker processes, so that no interrupt cuts a process's start in
    two, and decides what a task that ended in one of them gave: its result, its exception, or, when its
    process died, `lost(task, reason)` (a finished future); a task queued to a process that died goes back
    to the front of those not taken.
    """
    children = workers - 1
    pending = collections.deque(range(len(tasks)))  # the tasks nobody has taken yet, in their order
    lock = threading.Lock()
    futures: dict[int, concurrent.futures.Future] = {}  # every task taken, by index
    finished: queue.SimpleQueue = queue.SimpleQueue()  # (index, None) as tasks end; (-1, error) if dispatch fails
    freed: queue.SimpleQueue = queue.SimpleQueue()  # (index, future) as a task in a process ends; (-1, None) to stop
    stop = threading.Event()  # an error or an interrupt: nobody takes another task

    def take() -> int | None:
        with lock:
            return pending.popleft() if pending and not stop.is_set() else None

    def here() -> None:  # this process's share: its next task as soon as it is done with one
        while (k := take()) is not None:
            future = futures[k] = concurrent.futures.Future()
            future.set_running_or_notify_cancel()
            try:
                future.set_result(fn(shared, *tasks[k]))
            except BaseException as err:  # the calling thread raises it and stops the others
                future.set_exception(err)
            finished.put((k, None))
            if future.exception() is not None:
                return

    def ended(k: int) -> Callable[[concurrent.futures.Future], None]:
        return lambda future: freed.put((k, future))

    def settle(worker: _Worker, k: int, future: concurrent.futures.Future) -> None:
        """A task handed to `worker` ended: report it, or, if its process died, its lost result or its retry."""
        broken = not future.cancelled() and isinstance(future.exception(), BrokenProcessPool)
        if not broken:
            finished.put((k, None))
        elif k in worker.queued_to_dead:  # never started: a fresh process takes it
            worker.queued_to_dead.discard(k)
            with lock:
                pending.appendleft(k)
        else:  # the one it was running (the first of those it held)
            futures[k] = lost(tasks[k], worker.died(k))
            finished.put((k, None))
        worker.held.remove(k)

    def dispatch() -> None:  # the worker processes' share, handed out one or two at a time
        pool = [_Worker(fn, shared) for _ in range(children)]
        owner: dict[int, _Worker] = {}
        try:
            in_pool = 0  # tasks handed to the processes and not ended
            while not stop.is_set():
                while in_pool < in_flight(children, workers, len(pending)) and (k := take()) is not None:
                    worker = owner[k] = min(pool, key=lambda w: len(w.held))
                    try:
                        future = futures[k] = worker.submit(k, tasks[k])
                    except BrokenProcessPool:  # until its death is settled, k goes back
                        with lock:
                            pending.appendleft(k)
                        break
                    future.add_done_callback(ended(k))
                    in_pool += 1
                if in_pool == 0:  # nothing left to hand out, nothing out
                    return
                k, future = freed.get()
                if k >= 0:
                    in_pool -= 1
                    settle(owner[k], k, future)
        except BaseException as err:  # a process could not start, or lost failed: the calling thread raises it
            finished.put((-1, err))
        finally:
            for worker in pool:  # those running finish: their results are kept
                worker.close()

    threads = [threading.Thread(target=target, name=f"mmsim-parallel-{target.__name__}", daemon=True)
               for target in (here, dispatch)]
    for thread in threads:
        thread.start()  # `here` is at work before the worker processes have started

    def wind_down() -> None:
        stop.set()
        freed.put((-1, None))
        for thread in threads:
            thread.join()

    try:
        for done in range(1, len(tasks) + 1):
            k, error = finished.get()
            if error is not None:
                raise error
            results[k] = futures[k].result()  # an exception in the task ends the call here
            report(done, len(tasks))
    except BaseException:
        wind_down()  # the tasks running finish, here and in the processes
        for k, future in futures.items():
            if results[k] is None and future.done() and not future.cancelled() and future.exception() is None:
                results[k] = future.result()
        raise
    wind_down()


def in_flight(children: int, workers: int, pending: int) -> int:
    """How many tasks the worker processes should hold (running or queued) with `pending` not handed out yet.

    One each, and one more each while there is plenty left, so that a process finds its next task waiting
    when it finishes one (no round trip through this process); near the end none queues, so that the last
    tasks go to whoever is free and no process is left with a queue while the others wait.
    """
    return 2 * children if pending > 2 * workers else children


_WORKER: tuple = ()  # (fn, shared) in a worker process, from its initializer


def _start_worker(fn: Callable[..., Any], shared: Any) -> None:
    """A worker process's start: Ctrl-C is the parent's to handle; fn and shared are kept for every task."""
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent cancels the tasks not started, waits for the others
    _WORKER = (fn, shared)


def _run_task(*task: Any) -> Any:
    fn, shared = _WORKER
    return fn(shared, *task)


def _run_on_ray(fn, shared, tasks, workers, address, report, what, results: list, lost: Lost | None) -> None:
    try:
        import ray
    except ImportError:  # a missing optional package is bad input
        raise UsageError(f"--ray needs Ray, which is not installed: {RAY_HINT}") from None
    started = not ray.is_initialized()
    if started:
        local = {"num_cpus": workers} if not address else {}
        ray.init(address=address or None, include_dashboard=False, log_to_driver=False,
                 logging_level="WARNING", **local)
    try:
        remote = ray.remote(num_cpus=1)(fn)
        shared_ref = ray.put(shared)
        index = {remote.remote(shared_ref, *task): k for k, task in enumerate(tasks)}
        pending = list(index)
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            k = index[finished[0]]
            try:
                results[k] = ray.get(finished[0])
            except ray.exceptions.WorkerCrashedError as err:
                if lost is None:
                    raise RunError(f"a {what} failed on Ray: {_last_line(str(err))}") from err
                results[k] = lost(shared, tasks[k], "the Ray worker process running it died")
            except ray.exceptions.RayError as err:
                raise RunError(f"a {what} failed on Ray: {_last_line(str(err))}") from err
            report(len(tasks) - len(pending), len(tasks))
    finally:
        if started:
            ray.shutdown()


def _last_line(text: str) -> str:
    """The exception at the end of a Ray task's traceback, with a hint when the worker lacks mmsim."""
    last = [ln.strip() for ln in text.splitlines() if ln.strip()][-1]
    missing = "No module named 'mmsim" in last
    return last + (" (the Ray workers need mmsim installed, or the driver's folder on their path)" if missing else "")
