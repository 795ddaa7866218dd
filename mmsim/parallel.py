"""Independent runs in worker processes or on a Ray cluster: the one home of the machinery that
`mmsim sweep` (its trials) and `mmsim compare` (its scenario-controller pairs) share.

    results = run_parallel(fn, shared, tasks, workers=2)   # [fn(shared, *task) for task in tasks], in order

`fn` is a module-level function (workers import it by name); `shared` is what every task needs (a scenario),
sent once per task to a process and once to the Ray object store. Results come back in the order of the
tasks, whatever order the workers finish in; `progress(done, total)` is called as each finishes.

Processes start from a forkserver where the platform has one (the server imports MuJoCo and mmsim once, and
every worker forks from it ready to run; no fork of a process that may hold MuJoCo or threads), else they
are spawned. Workers ignore Ctrl-C: the parent cancels the tasks not started and waits for the others.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import signal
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

    workers: processes (default os.cpu_count(); 1 runs in this process); ray_address: None for local
    processes, "" for a local Ray runtime (started and shut down here), otherwise a Ray cluster's address.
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


def _ignore_sigint() -> None:
    """Workers leave Ctrl-C to the parent, which cancels the tasks not started and waits for the others."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_in_pool(fn, shared, tasks, workers, report, results: list) -> None:
    done = 0
    preload = (*PRELOADED, fn.__module__)
    with concurrent.futures.ProcessPoolExecutor(workers, mp_context=_pool_context(preload),
                                                initializer=_ignore_sigint) as pool:
        futures = {pool.submit(fn, shared, *task): k for k, task in enumerate(tasks)}
        try:
            for future in concurrent.futures.as_completed(futures):
                results[futures[future]] = future.result()
                done += 1
                report(done, len(tasks))
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)  # the tasks running finish: their results are kept
            for future, k in futures.items():
                if results[k] is None and future.done() and not future.cancelled() and future.exception() is None:
                    results[k] = future.result()
            raise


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
