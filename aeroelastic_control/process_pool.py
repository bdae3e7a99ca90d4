"""The one process pool of the studies: run a picklable function over items, in ``jobs`` processes.

The report's cases and figures (:mod:`aeroelastic_control.report`) and the
flight-envelope study (:mod:`aeroelastic_control.envelope`) fan out through
:func:`run_pool`. Items are started in the order given (callers sort them
longest first); each result is handed to ``on_done`` as it finishes.

Ctrl-C keeps what is done: the workers ignore SIGINT (only this process
sees it), the items not started are cancelled, the ones running are waited
for (each is one short run), and :func:`run_pool` returns every finished
result with ``interrupted`` set. With ``jobs == 1`` everything runs in this
process and a ``KeyboardInterrupt`` stops it between items the same way.
"""

from __future__ import annotations

import signal
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any, Callable, Generic, Sequence, TypeVar

T = TypeVar("T")
R = TypeVar("R")


@dataclass
class PoolResult(Generic[R]):
    """What :func:`run_pool` finished: results in the order they finished, and whether Ctrl-C cut it short."""

    results: list[R] = field(default_factory=list)
    interrupted: bool = False


def _ignore_sigint() -> None:
    """Worker initialiser: Ctrl-C is the parent's to handle (it cancels what is not started)."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def run_pool(func: Callable[[T], R], items: Sequence[T], jobs: int = 1,
             on_done: Callable[[R], None] | None = None) -> PoolResult[R]:
    """``func`` over ``items`` in ``jobs`` processes (in this process when ``jobs <= 1``).

    Parameters
    ----------
    func:
        A module-level function (picklable) that returns a picklable result; it should not raise (an
        exception in a worker propagates here).
    items:
        Picklable arguments, started in this order.
    jobs:
        Number of worker processes.
    on_done:
        Called in this process with each result as it finishes.
    """
    out: PoolResult[R] = PoolResult()

    def done(result: R) -> None:
        out.results.append(result)
        if on_done is not None:
            on_done(result)

    if jobs <= 1:
        try:
            for item in items:
                done(func(item))
        except KeyboardInterrupt:
            out.interrupted = True
        return out
    pool = ProcessPoolExecutor(max_workers=jobs, initializer=_ignore_sigint)
    futures: list[Future[Any]] = []
    handled: set[int] = set()
    try:
        futures = [pool.submit(func, item) for item in items]
        for f in as_completed(futures):
            handled.add(id(f))
            done(f.result())
    except KeyboardInterrupt:
        out.interrupted = True
        pool.shutdown(wait=True, cancel_futures=True)
        for f in futures:  # runs that were under way when Ctrl-C came finish and are kept
            if id(f) not in handled and f.done() and not f.cancelled() and f.exception() is None:
                done(f.result())
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
    return out
