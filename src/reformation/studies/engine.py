"""One engine for every study: tasks on a ``dask.distributed`` cluster, or in this process.

:func:`cluster` opens a :class:`dask.distributed.Client`: on a new ``LocalCluster`` of
worker processes (one thread each, so that the NumPy of one task does not compete with
another's), or, given ``scheduler``, on an existing cluster (``dask scheduler`` and
``dask worker`` anywhere the address reaches). :func:`unordered` runs a function over
items on it and yields the results as they finish, keeping only a window of tasks in
flight, so that neither the scheduler nor this process holds the whole study.

A worker process that dies mid-task (killed, out of memory) loses nothing: the scheduler
gives its tasks to another worker (``distributed.scheduler.allowed-failures`` times, 3 by
default). The caller sees each item's result once; a task is pure (a cell's result depends
only on its input), so a rerun gives the same result.

Modules imported with ``reformation --plugin`` (laws, metrics, dynamics registered by the
user) are imported on every worker too, new and restarted ones included.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

from distributed.diagnostics.plugin import WorkerPlugin

from reformation.config.validation import InputError

__all__ = ["cluster", "unordered", "default_workers"]


def default_workers() -> int:
    """Worker processes of a default local cluster: the CPUs this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                      # no sched_getaffinity (macOS, Windows)
        return max(1, os.cpu_count() or 1)


class _Imports(WorkerPlugin):
    """A worker plugin: import the user's plugin modules on every worker (as ``--plugin`` does here)."""

    name = "reformation-plugins"

    def __init__(self, modules):
        self.modules = tuple(modules)

    def setup(self, worker=None):
        import importlib

        for m in self.modules:
            importlib.import_module(m)


class _NoInterrupt(WorkerPlugin):
    """A worker plugin for a local cluster's workers: ignore SIGINT. Ctrl-C reaches every
    process of the terminal's group; the command that started the cluster handles it (one
    line, then it closes the cluster), so the workers must not print their own tracebacks.
    Workers started while the cluster opens ignore it from birth (:func:`_ignoring_interrupt`);
    this plugin covers those a nanny restarts later."""

    name = "reformation-no-interrupt"

    def setup(self, worker=None):
        import signal
        import threading

        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def _ignoring_interrupt():
    """SIGINT ignored while worker processes are spawned (they inherit it); restored after."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


@contextmanager
def _deferring_interrupt():
    """SIGINT held back while a cluster shuts down: the shutdown finishes (its threads and
    worker processes are gone before the command returns), then the interrupt is raised as
    ``KeyboardInterrupt``, so the command still ends with its own 130. An interrupt during the
    shutdown otherwise left half-closed threads for the interpreter's exit to join, and a
    ``KeyboardInterrupt`` there ends Python with its default SIGINT status."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
    if caught:
        raise KeyboardInterrupt


@contextmanager
def cluster(workers: int | None = None, scheduler: str | None = None, *, quiet: bool = True):
    """A Dask client for the duration of the ``with`` block.

    Parameters
    ----------
    workers : int, optional
        Worker processes of a new local cluster (default :func:`default_workers`).
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:8786``) or a scheduler file
        (``scheduler.json``); then ``workers`` must be left out.
    quiet : bool
        Keep Dask's log messages below errors (a command line prints one line per event).
    """
    import dask

    if scheduler is not None and workers is not None:
        raise InputError(f"workers must be left out with a scheduler (its cluster has its own); got {workers!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError(f"workers must be an integer >= 1; got {workers!r}")
    if quiet:
        import warnings

        warnings.filterwarnings("ignore", message=r"Port \d+ is already in use", category=UserWarning)
        for name in ("distributed", "distributed.nanny", "distributed.scheduler", "distributed.worker",
                     "distributed.core", "distributed.comm"):
            logging.getLogger(name).setLevel(logging.ERROR)
    with dask.config.set(_LOCAL_CONFIG if scheduler is None else {}):
        yield from _open(workers, scheduler, quiet)


#: Set while a local cluster is open (its workers, restarted ones too, read it): the
#: workers' statistical profiler and the 20 ms event-loop tick take the GIL often enough to
#: slow a cell's NumPy by 10-15 % on this machine (benchmarks/bench_studies.py); a study
#: needs neither.
_LOCAL_CONFIG = {"distributed.worker.profile.enabled": False, "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "5s"}


def _open(workers, scheduler, quiet):
    import dask
    from dask.distributed import Client, LocalCluster

    from reformation.config.registry import plugin_modules

    local = None
    try:
        if scheduler is not None:
            if not isinstance(scheduler, str) or not scheduler.strip():
                raise InputError(f"scheduler must be an address like tcp://127.0.0.1:8786 or a scheduler file; "
                                 f"got {scheduler!r}")
            kind = "scheduler_file" if scheduler.endswith(".json") else "address"
            try:
                client = Client(**{kind: scheduler}, timeout=dask.config.get("distributed.comm.timeouts.connect"))
            except (OSError, TimeoutError, ValueError) as exc:
                raise InputError(f"--scheduler {scheduler!r}: cannot reach a Dask scheduler there ({exc})") from None
        else:
            n = default_workers() if workers is None else workers
            with _ignoring_interrupt():
                local = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                     silence_logs=logging.CRITICAL if quiet else logging.WARNING)
            client = Client(local)
        try:
            if local is not None:
                client.register_plugin(_NoInterrupt(), name=_NoInterrupt.name)
            modules = plugin_modules()
            if modules:
                client.register_plugin(_Imports(modules), name=_Imports.name)
            yield client
        finally:
            with _deferring_interrupt():
                client.close()
    finally:
        if local is not None:
            with _deferring_interrupt():
                local.close()


def unordered(fn: Callable, items: Iterable, client=None, *, window: int | None = None,
              key: Callable[[int], str] | None = None) -> Iterator[tuple[int, object]]:
    """Yield ``(i, fn(items[i]))`` as each finishes (any order with a client; in order without).

    Parameters
    ----------
    fn : callable
        A picklable function (a module-level one) of one item.
    items : iterable
        Its inputs.
    client : dask.distributed.Client, optional
        ``None``: run here, one after another.
    window : int, optional
        Tasks in flight at most (default: twice the cluster's threads, at least 4).
    key : callable, optional
        ``key(i)``: the task's name on the cluster (default: Dask's own).

    Leaving the loop early (an exception, ``KeyboardInterrupt``, ``break``) cancels the
    tasks still in flight.
    """
    if client is None:
        for i, item in enumerate(items):
            yield i, fn(item)
        return
    from dask.distributed import as_completed

    if window is None:
        threads = sum(client.nthreads().values()) or 1
        window = max(4, 2 * threads)
    it = iter(enumerate(items))
    pending = as_completed()
    index = {}

    def submit_one() -> bool:
        try:
            i, item = next(it)
        except StopIteration:
            return False
        kw = {"key": key(i)} if key is not None else {"pure": False}
        f = client.submit(fn, item, **kw)
        index[f.key] = i
        pending.add(f)
        return True

    try:
        for _ in range(window):
            if not submit_one():
                break
        for f in pending:
            i = index.pop(f.key)
            result = f.result()
            f.release()
            submit_one()
            yield i, result
    finally:
        live = list(pending.futures)
        if live:
            client.cancel(live)
