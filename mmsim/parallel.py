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
from typing import Any

from mmsim import DISTRIBUTION
from mmsim.errors import RunError, UsageError

RAY_HINT = f"pip install '{DISTRIBUTION}[cluster]'"
PRELOADED = ("mmsim.sim.runner",)  # what the forkserver imports before any worker forks from it

Progress = Callable[[int, int], None]  # (tasks done, tasks in all)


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
                 ray_address: str | None = None, progress: Progress | None = None, what: str = "task") -> list:
    """[fn(shared, *task) for task in tasks], computed in worker processes or on Ray, in the tasks' order.

    workers: processes that compute, this one included (default os.cpu_count(); 1 runs everything in this
    process, in the calling thread); ray_address: None for local processes, "" for a local Ray runtime
    (started and shut down here), otherwise a Ray cluster's address.
    what: the word for one task in error messages ("trial"). An exception in a task ends the whole call; an
    interrupt raises `Interrupted` with the results of the tasks that finished.
    """
    workers = worker_count(workers, len(tasks))
    report = progress or (lambda done, total: None)
    results: list = [None] * len(tasks)  # filled as tasks finish, so an interrupt keeps them
    try:
        if ray_address is not None:
            _run_on_ray(fn, shared, tasks, workers, ray_address, report, what, results)
        elif workers == 1:
            for k, task in enumerate(tasks):
                results[k] = fn(shared, *task)
                report(k + 1, len(tasks))
        else:
            _run_in_pool(fn, shared, tasks, workers, report, results)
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


def _run_in_pool(fn, shared, tasks, workers, report, results: list) -> None:
    """`workers - 1` worker processes and a thread of this process share the tasks, handed out as they free up.

    Three threads: the calling one waits for results and reports them (Ctrl-C lands there); `here` runs tasks
    in this process; `dispatch` owns the pool, so that no interrupt cuts a worker process's start in two.
    """
    children = workers - 1
    pending = collections.deque(range(len(tasks)))  # the tasks nobody has taken yet, in their order
    lock = threading.Lock()
    futures: dict[int, concurrent.futures.Future] = {}  # every task taken, by index
    finished: queue.SimpleQueue = queue.SimpleQueue()  # (index, None) as tasks end; (-1, error) if dispatch fails
    freed: queue.SimpleQueue = queue.SimpleQueue()  # a task in the pool ended, or a wake-up to stop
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
        def callback(_: concurrent.futures.Future) -> None:
            finished.put((k, None))
            freed.put(k)
        return callback

    def dispatch() -> None:  # the worker processes' share, handed out one or two at a time
        try:
            with concurrent.futures.ProcessPoolExecutor(
                    children, mp_context=_pool_context((*PRELOADED, fn.__module__)),
                    initializer=_start_worker, initargs=(fn, shared)) as pool:  # fn, shared: once per process
                in_pool = 0  # tasks handed to the processes and not ended
                while not stop.is_set():
                    while in_pool < in_flight(children, workers, len(pending)) and (k := take()) is not None:
                        future = futures[k] = pool.submit(_run_task, *tasks[k])
                        future.add_done_callback(ended(k))
                        in_pool += 1
                    if in_pool == 0:  # nothing left to hand out, nothing out
                        return
                    freed.get()
                    in_pool -= 1
                pool.shutdown(wait=True, cancel_futures=True)  # those running finish: their results are kept
        except BaseException as err:  # the pool could not start or broke: the calling thread raises it
            finished.put((-1, err))

    threads = [threading.Thread(target=target, name=f"mmsim-parallel-{target.__name__}", daemon=True)
               for target in (here, dispatch)]
    for thread in threads:
        thread.start()  # `here` is at work before the worker processes have started

    def wind_down() -> None:
        stop.set()
        freed.put(-1)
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


def _run_on_ray(fn, shared, tasks, workers, address, report, what, results: list) -> None:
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
            try:
                results[index[finished[0]]] = ray.get(finished[0])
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
