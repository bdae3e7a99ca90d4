"""The campaign engine, streaming: ``jobs`` items in flight, the next one asked for as each finishes.

:func:`stream_items` runs ``func`` over items that a ``feed`` hands out one at a time, so that a caller can
decide the next item from the results so far (a tuning study asks its sampler for a trial as soon as one is
told): a worker never waits for a batch's slowest item. Three places to run, as
:func:`aeroelastic_control.studies.campaign_engine.map_items`:

* this process (``jobs <= 1``, no scheduler): feed, run, ``on_done``, in turn (so a seeded study is the same
  trial for trial as one run by hand);
* a local pool of ``jobs`` worker processes forked from this one (:class:`ForkPool`): started in ~0.01 s (a
  Dask ``LocalCluster`` takes 4-5 s to start and as long to close on this machine: more than a short study's
  runs), each worker one item at a time over a pipe. A worker has what this process had imported when it forked:
  start the pool once the items' modules are imported (``tune``: once its scenarios are built, so that only their
  controllers' modules are, not every controller type's), a module imported later is imported by each worker. A worker that
  dies mid-item is replaced and the item run again on the new one; an item that killed
  :data:`ALLOWED_FAILURES` workers goes to ``on_error`` (a ``failed`` row), as Dask's ``KilledWorker``. The
  workers ignore SIGINT: Ctrl-C is the parent's, which stops and ends them. Fork is only safe from a process
  without threads: the pool is for the command-line studies (``tune``), started before anything else runs
  threads;
* the running Dask cluster at ``scheduler``: ``as_completed`` with ``add``, one future per item, one item in
  flight per worker thread (a killed worker's item is rescheduled by Dask).
"""

from __future__ import annotations

import atexit
import multiprocessing
import os
import signal
from multiprocessing.connection import wait
from typing import Any, Callable, Sequence, TypeVar

from aeroelastic_control.studies.campaign_engine import MapResult, _client, connect, max_jobs, require_dask
from aeroelastic_control.core.errors import exception_line

T = TypeVar("T")
R = TypeVar("R")

#: Deaths of a worker one item may cause before it is failed (Dask's ``distributed.scheduler.allowed-failures``).
ALLOWED_FAILURES = 3


class WorkerDied(RuntimeError):
    """An item whose worker process died :data:`ALLOWED_FAILURES` times while running it."""


#: The parent's ends of every worker's pipe: a new worker closes its copies (else a worker would hold a pipe of
#: its own or a sibling's open, and none would see EOF when the parent is killed outright).
_PARENT_ENDS: list[Any] = []


def _serve(conn: Any) -> None:
    """A pool worker: ``(func, item)`` in, ``(True, result)`` or ``(False, exception)`` out, until EOF (the
    parent closed the pipe, or died: then the worker exits too, even mid-study)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C reaches the whole process group: it is the parent's
    for end in _PARENT_ENDS:
        end.close()
    while True:
        try:
            func, item = conn.recv()
        except (EOFError, OSError):
            os._exit(0)  # the parent closed the pipe, or died: no atexit hooks of the parent's in a fork
        try:
            out: tuple[bool, Any] = (True, func(item))
        except Exception as exc:  # the item's failure is its result
            out = (False, exc)
        try:
            conn.send(out)
        except OSError:  # the parent is gone
            os._exit(0)
        except Exception as exc:  # a result or exception that does not pickle: sent as one line
            conn.send((False, RuntimeError(exception_line(exc))))


class _Worker:
    def __init__(self, context: Any) -> None:
        self.conn, child = context.Pipe()
        self.proc = context.Process(target=_serve, args=(child,), daemon=True)
        _PARENT_ENDS.append(self.conn)
        self.proc.start()
        child.close()
        self.item: Any = None
        self.busy = False
        self.deaths = 0
        """Workers the item has killed before this one."""

    def submit(self, func: Callable[[Any], Any], item: Any, deaths: int = 0) -> None:
        self.item, self.busy, self.deaths = item, True, deaths
        self.conn.send((func, item))

    def stop(self) -> None:
        if self.conn in _PARENT_ENDS:
            _PARENT_ENDS.remove(self.conn)
        try:
            self.conn.close()
        except OSError:
            pass
        if self.proc.is_alive():
            self.proc.terminate()
        self.proc.join(timeout=5)


class ForkPool:
    """``jobs`` forked worker processes (see the module docstring), kept for the process's next map."""

    def __init__(self, jobs: int) -> None:
        self.context = multiprocessing.get_context("fork")
        self.workers = [_Worker(self.context) for _ in range(jobs)]

    def replace(self, worker: _Worker) -> _Worker:
        worker.stop()
        fresh = _Worker(self.context)
        self.workers[self.workers.index(worker)] = fresh
        return fresh

    def close(self) -> None:
        for worker in self.workers:
            worker.stop()
        self.workers = []


_POOLS: dict[int, ForkPool] = {}


def pool(jobs: int) -> ForkPool:
    """This process's pool of ``jobs`` workers (started on first use, closed at exit)."""
    if jobs not in _POOLS:
        _POOLS[jobs] = ForkPool(jobs)
        atexit.register(close_pool, jobs)
    return _POOLS[jobs]


def close_pool(jobs: int) -> None:
    held = _POOLS.pop(jobs, None)
    if held is not None:
        held.close()


def start(jobs: int, scheduler: str | None = None) -> None:
    """Check ``--jobs``/``--scheduler`` and start the workers now: a one-line :class:`ConfigError` for too many
    jobs or no scheduler there. Called once the study's scenarios are built (their controllers' modules imported),
    before the checks of its values, which run on the workers: they start with all of it."""
    check_jobs(jobs, scheduler)
    if scheduler is not None:
        connect(scheduler).close()
    elif jobs > 1:
        pool(jobs)


def check_jobs(jobs: int, scheduler: str | None = None) -> None:
    """A one-line :class:`ConfigError` for more ``jobs`` than :func:`max_jobs`, or a ``scheduler`` without Dask."""
    if jobs > max_jobs() or scheduler is not None:  # the checks (and messages) of the campaign's --jobs
        require_dask(jobs, scheduler)


def stream_items(func: Callable[[T], R], feed: Callable[[], T | None], on_done: Callable[[T, R], None],
                 jobs: int = 1, *, scheduler: str | None = None,
                 on_error: Callable[[T, BaseException], R] | None = None) -> bool:
    """``func`` over the items ``feed()`` hands out (None: none now), ``jobs`` in flight (or one per thread of
    the cluster at ``scheduler``); each result to ``on_done(item, result)`` as it finishes, then ``feed`` is
    asked again. Ends when nothing is in flight and ``feed`` has none; False when Ctrl-C cut it short (the
    items in flight are dropped). An exception of ``func`` goes to ``on_error(item, exc)`` for its result,
    or propagates when there is none."""

    def settle(item: T, ok: bool, value: Any) -> None:
        if not ok:
            if on_error is None:
                raise value
            value = on_error(item, value)
        on_done(item, value)

    try:
        if scheduler is not None:
            _stream_on_dask(func, feed, settle, scheduler)
        elif jobs > 1:
            _stream_on_pool(func, feed, settle, jobs)
        else:
            while (item := feed()) is not None:
                try:
                    ok, value = True, func(item)
                except Exception as exc:
                    ok, value = False, exc
                settle(item, ok, value)
    except BaseException as exc:
        if scheduler is None and jobs > 1:
            close_pool(jobs)  # its workers may be mid-item: not reused
        if isinstance(exc, KeyboardInterrupt):
            return False
        raise
    return True


def _stream_on_pool(func: Callable[[T], R], feed: Callable[[], T | None], settle: Callable[[T, bool, Any], None],
                    jobs: int) -> None:
    workers = pool(jobs)
    while True:
        for worker in workers.workers:
            if not worker.busy and (item := feed()) is not None:
                worker.submit(func, item)
        busy = [w for w in workers.workers if w.busy]
        if not busy:
            return
        ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy]))
        for worker in busy:
            if worker.conn in ready:
                try:
                    ok, value = worker.conn.recv()
                except (EOFError, OSError):  # died before its answer was whole: as below
                    ready.add(worker.proc.sentinel)
                else:
                    worker.busy = False
                    settle(worker.item, ok, value)
                    continue
            if worker.proc.sentinel in ready:
                fresh = workers.replace(worker)
                if worker.deaths + 1 >= ALLOWED_FAILURES:
                    settle(worker.item, False, WorkerDied(f"the worker running it died {ALLOWED_FAILURES} times "
                                                          f"(exit code {worker.proc.exitcode})"))
                else:
                    fresh.submit(func, worker.item, worker.deaths + 1)


def _stream_on_dask(func: Callable[[T], R], feed: Callable[[], T | None], settle: Callable[[T, bool, Any], None],
                    scheduler: str) -> None:
    # dask is an optional dependency (the campaign extra): only --scheduler streams on it.
    from dask.distributed import as_completed

    client, _ = _client(0, scheduler)
    slots = max(1, sum(client.nthreads().values()))
    flying: dict[str, tuple[Any, Any]] = {}
    queue = as_completed()
    try:
        def fill() -> None:
            while len(flying) < slots and (item := feed()) is not None:
                future = client.submit(func, item, pure=False)
                flying[future.key] = (future, item)
                queue.add(future)

        fill()
        for future in queue:
            _, item = flying.pop(future.key)
            try:
                ok, value = True, future.result()
            except Exception as exc:  # the item raised, or its worker died too often (KilledWorker)
                ok, value = False, exc
            settle(item, ok, value)
            fill()
    finally:
        try:
            client.cancel([f for f, _ in flying.values()])
        except Exception:  # shutting down after Ctrl-C or an error
            pass
        client.close()


def map_list(func: Callable[[T], R], items: Sequence[T], jobs: int = 1, *, scheduler: str | None = None,
             on_error: Callable[[T, BaseException], R] | None = None) -> MapResult[R]:
    """:func:`stream_items` over a list: the results in item order (as ``map_items``)."""
    order = iter([(func, index, item) for index, item in enumerate(items)])
    finished: dict[int, R] = {}

    def done(packed: tuple[Any, int, T], result: R) -> None:
        finished[packed[1]] = result

    def failed(packed: tuple[Any, int, T], exc: BaseException) -> R:
        if on_error is None:
            raise exc
        return on_error(packed[2], exc)

    complete = stream_items(call_packed, lambda: next(order, None), done, jobs, scheduler=scheduler, on_error=failed)
    return MapResult([finished[i] for i in sorted(finished)], not complete)


def call_packed(packed: tuple[Callable[[T], R], int, T]) -> R:
    """``func(item)`` of a ``(func, index, item)`` (a module-level function: it pickles by reference)."""
    return packed[0](packed[2])
