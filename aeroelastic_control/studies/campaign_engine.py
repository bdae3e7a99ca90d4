"""The campaign engine: every run a pure function of its scenario document, on Dask or in this process.

:func:`run_row` turns one task (a point's scenario document) into one row: the point's index and run id,
a column per axis (its dotted key), a column per metric (named as in ``run --json``, nested keys dotted),
``status`` (``completed``, ``diverged``, ``failed``) and ``error`` (the exception of a run that raised, or
where the plant diverged). A run that raises is a ``failed`` row with its error, never lost or retried.

:func:`map_items` is the one engine of the studies (campaigns, the report's cases and figures, the flight
envelope): a function over items in this process (``jobs == 1``, no scheduler) or on Dask: a
``dask.distributed.LocalCluster`` of ``jobs`` worker processes (one thread each, ``OPENBLAS_NUM_THREADS=1``),
or the running cluster at ``scheduler`` (``tcp://host:8786``). A worker that dies mid-run has its runs
rescheduled by Dask; a run that keeps killing workers comes back as a ``failed`` row (``KilledWorker``).
The local cluster is kept for the rest of the process (the report maps several times) and closed at exit.
:func:`run_tasks` maps :func:`run_row` over a campaign's tasks.
Rows are handed to ``on_row`` as they finish, in any order; :func:`sorted_rows` puts them in point order,
so the result is the same on one worker or many.

Results on disk (:class:`Journal`): ``DIR/journal.jsonl``, one JSON row per line, appended and flushed as
each run finishes (Ctrl-C, or a killed process, loses no finished run; a torn last line is ignored), and
``DIR/results.parquet``, the journal's rows of the campaign in point order, written at the end (and on
Ctrl-C, with what is done). ``--resume`` reads the journal and skips the run ids it holds.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib
import json
import logging
import math
import os
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable, Generic, Iterable, Iterator, Mapping, Sequence, TextIO, TypeVar

from aeroelastic_control.core.dotted import flatten
from aeroelastic_control.core.errors import ConfigError, exception_line
from aeroelastic_control.core.registry import CONTROLLER_TYPES
from aeroelastic_control.core.run_status import COMPLETED, DIVERGED, FAILED, INTERRUPTED
from aeroelastic_control.simulation.in_process import run_in_process
from aeroelastic_control.simulation.scenario import Scenario

#: The files of a campaign's output directory.
JOURNAL, RESULTS = "journal.jsonl", "results.parquet"
#: Environment of the local cluster's workers: one BLAS thread each (the runs are the parallelism).
WORKER_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
#: Dask settings of the local cluster's workers, each measured on a campaign's short runs (a run's CPU time
#: in a worker against the same run in a plain process; bench/bench_campaign.py):
LOCAL_WORKER_CONFIG = {
    # Dask's nanny starts its workers with MALLOC_TRIM_THRESHOLD_=65536 (freed memory goes back to the system
    # at once): that doubles a run's CPU time (numpy's many small temporaries, mapped and unmapped again and
    # again). The workers keep glibc's own, dynamic threshold instead.
    "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
    # The worker's statistical profiler samples every thread's stack every 10 ms (+6 % CPU per run), and
    # its event loop's 20 ms tick and 0.1-0.5 s monitors take the GIL from the run (+3 %): none of them is
    # needed by a study, which has no dashboard to show them on.
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}

T = TypeVar("T")
R = TypeVar("R")


@dataclass(frozen=True)
class RunTask:
    """Everything one run needs (picklable): the point, its scenario document, the metrics to keep."""

    index: int
    run_id: str
    overrides: tuple[tuple[str, Any], ...]
    doc: dict
    base_dir: str
    metrics: tuple[str, ...]


def tasks_of(spec: Any, points: Iterable[Any] | None = None) -> list[RunTask]:
    """The tasks of a :class:`~aeroelastic_control.studies.campaign_spec.CampaignSpec` (all its points, or ``points``)."""
    return [RunTask(p.index, p.run_id, p.overrides, spec.document(p), spec.base_dir, spec.metrics)
            for p in (spec.points() if points is None else points)]


def _row(task: RunTask, status: str, error: str = "", metrics: Mapping[str, Any] | None = None) -> dict[str, Any]:
    row: dict[str, Any] = {"point": task.index, "run_id": task.run_id}
    row.update({key: value for key, value in task.overrides})
    row.update({m: (metrics or {}).get(m) for m in task.metrics})
    row.update(status=status, error=error)
    return row


def run_row(task: RunTask) -> dict[str, Any]:
    """One run of the campaign, in this process: its row (see the module docstring). Never raises for a bad run.

    A run cut short by Ctrl-C comes back with status ``interrupted``: not a result (it is not kept).
    """
    try:
        # warnings=False: a row keeps no warnings, and working them out costs an MPC a prediction model per run
        run = run_in_process(Scenario.from_dict(task.doc, base_dir=task.base_dir, warnings=False))
    except Exception as exc:  # a run that cannot run is a failed row with its reason
        return failed_row(task, exc)
    error = f"plant diverged at {run.diverged_at_s:.2f} s" if run.status == DIVERGED else (run.failure or "")
    return _row(task, run.status, error, flatten(run.to_json()))


def failed_row(task: RunTask, exc: BaseException) -> dict[str, Any]:
    """The row of a run that raised, or whose worker failed it (e.g. ``KilledWorker``)."""
    return _row(task, FAILED, exception_line(exc))


def sorted_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """Rows in point order, one per run id (the first kept)."""
    seen: dict[str, dict[str, Any]] = {}
    for row in rows:
        seen.setdefault(row["run_id"], dict(row))
    return sorted(seen.values(), key=lambda r: r["point"])


# --------------------------------------------------------------------------- running
@dataclass
class MapResult(Generic[R]):
    """What :func:`map_items` finished: the results in the order of their items (whatever order they finished
    in, so the same on one worker or many), and whether Ctrl-C cut it short (then only the items finished)."""

    results: list[R] = field(default_factory=list)
    interrupted: bool = False


def map_items(func: Callable[[T], R], items: Sequence[T], jobs: int = 1,
              on_done: Callable[[R], None] | None = None, *, scheduler: str | None = None,
              on_error: Callable[[T, BaseException], R] | None = None, batch: int | None = 1) -> MapResult[R]:
    """``func`` over ``items``: in this process (``jobs <= 1`` and no ``scheduler``), else on Dask.

    The one engine of the studies (campaigns, the report, the envelope, the kernel schedule). ``func`` is a
    module-level function (pickled by reference) of a picklable item; items are submitted in the order given
    (callers put the longest first) and each result goes to ``on_done`` as it finishes (in any order);
    ``results`` holds them in the order of ``items``. An exception of ``func`` (or a worker that died too
    often: ``KilledWorker``) goes to ``on_error(item, exc)`` for a result standing in for it, or propagates
    when there is none. Ctrl-C stops it: the results finished are kept, the rest cancelled, ``interrupted``
    set. Without Dask installed only ``jobs == 1`` runs (:class:`NeedsDask` otherwise, before any item).
    ``batch``: items per Dask task (None: guided sizes, :func:`batch_spans`), for many short items, whose
    per-task cost would otherwise eat the speed-up; results stay per item.
    """
    finished: dict[int, R] = {}

    def done(index: int, result: R) -> None:
        finished[index] = result
        if on_done is not None:
            on_done(result)

    interrupted = False
    if scheduler is None and jobs <= 1:
        try:
            for index, item in enumerate(items):
                try:
                    result = func(item)
                except Exception as exc:
                    if on_error is None:
                        raise
                    result = on_error(item, exc)
                done(index, result)
        except KeyboardInterrupt:
            interrupted = True
    else:
        interrupted = not _map_on_dask(func, items, done, jobs, scheduler, on_error, batch)
    return MapResult([finished[i] for i in sorted(finished)], interrupted)


class NeedsDask(ConfigError):
    """``--jobs N > 1`` or ``--scheduler`` without Dask installed (the ``campaign`` extra)."""


JOBS_PER_CPU = 4
"""Most local workers per CPU of the machine (``--jobs``): each is a process of its own running one run at a
time, so more than a few per CPU only adds start-up time and memory (a worker holds ~150 MB)."""
SCHEDULER_TIMEOUT_S = 3.0
"""How long a connection to ``--scheduler`` is tried before it is an error, s."""


def max_jobs() -> int:
    """The most local workers (``--jobs``) this machine runs: :data:`JOBS_PER_CPU` per CPU."""
    return JOBS_PER_CPU * (os.cpu_count() or 1)


def require_dask(jobs: int, scheduler: str | None = None) -> None:
    """Raise :class:`NeedsDask` (one line naming the flag) when ``jobs``/``scheduler`` need Dask and it is
    not installed, and a :class:`ConfigError` for more ``jobs`` than :func:`max_jobs`; callers check before
    their first run."""
    if jobs > max_jobs():
        raise ConfigError(f"--jobs: at most {max_jobs()} local workers on this machine ({JOBS_PER_CPU} per CPU, "
                          f"{os.cpu_count() or 1} CPUs), got {jobs}")
    if scheduler is None and jobs <= 1:
        return
    try:
        import dask.distributed  # an optional dependency (the campaign extra): probing for it is the point
    except ImportError:
        flag = "--jobs" if scheduler is None else "--scheduler"
        raise NeedsDask(f"{flag}: more than one worker runs on Dask, which is not installed: "
                        "pip install '.[campaign]' (or use --jobs 1)") from None


#: Local clusters of this process by worker count, kept for the next study (the report maps several times).
_LOCAL: dict[int, Any] = {}


def _client(jobs: int, scheduler: str | None) -> tuple[Any, bool]:
    """A Dask client: of the running cluster at ``scheduler`` (to be closed after use), or of this process's
    local cluster of ``jobs`` workers (kept)."""
    # dask is an optional dependency (the campaign extra): only a parallel or remote study needs it.
    import dask
    from dask.distributed import Client, LocalCluster

    if scheduler is not None:
        return connect(scheduler), True
    if jobs not in _LOCAL:
        # Logs at CRITICAL only: a worker still heartbeating while the cluster closes (Ctrl-C, or a loaded
        # machine) logged a traceback at ERROR; a run's own failure is its row, a dead worker a KilledWorker.
        with dask.config.set(LOCAL_WORKER_CONFIG), _sigint_deferred() as caught:
            cluster = LocalCluster(n_workers=jobs, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   silence_logs=logging.CRITICAL, env=dict(WORKER_ENV))
            _LOCAL[jobs] = (cluster, Client(cluster))
            atexit.register(_close_local, jobs)
        if caught:  # Ctrl-C while the cluster started: closed whole, then the interruption
            _close_local(jobs)
            raise KeyboardInterrupt
    return _LOCAL[jobs][1], False


@contextlib.contextmanager
def _sigint_deferred() -> Iterator[list[int]]:
    """Ctrl-C (SIGINT) noted, not raised, while the block runs; the caller acts on it after.

    A KeyboardInterrupt inside ``LocalCluster(...)`` left a half-made cluster, and Dask's own exit hook then
    failed on it with tracebacks (``AssertionError: Status.init``, ``Nanny failed to start``, "dictionary
    changed size during iteration"). Only the main thread receives Python's signals; elsewhere this does
    nothing.
    """
    caught: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return
    previous = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield caught
    finally:
        signal.signal(signal.SIGINT, previous)


def connect(scheduler: str) -> Any:
    """A Dask client of the running cluster at ``scheduler``; a one-line :class:`ConfigError` naming the
    address when it is malformed or nothing answers there within :data:`SCHEDULER_TIMEOUT_S`."""
    from dask.distributed import Client  # an optional dependency, as above

    try:
        return Client(scheduler, timeout=f"{SCHEDULER_TIMEOUT_S:g}s")
    except (ValueError, TypeError) as exc:  # a malformed address
        raise ConfigError(f"--scheduler {scheduler}: not a Dask scheduler address, e.g. tcp://host:8786 "
                          f"({' '.join(str(exc).split())[:200]})") from None
    except OSError as exc:  # refused, or timed out
        raise ConfigError(f"--scheduler {scheduler}: no Dask scheduler answered there within "
                          f"{SCHEDULER_TIMEOUT_S:g} s ({' '.join(str(exc).split())[:200]})") from None


def import_run_modules() -> None:
    """Import what a run needs, as a worker's first run would: every controller type's module (this module,
    and with it the runner and the scenarios, comes with the task itself)."""
    for entry in CONTROLLER_TYPES.values():
        importlib.import_module(entry.module)


#: The import tasks :func:`start_workers` submitted, by worker count.
_WARMING: dict[int, list[Any]] = {}


def start_workers(jobs: int, scheduler: str | None = None) -> None:
    """Start the local cluster of ``jobs`` workers now (nothing for ``jobs <= 1`` or a running ``scheduler``)
    and have each worker import the run modules in the background, while this process goes on checking its
    study: a worker's imports (about 1.5 s) then overlap this process's checks instead of delaying the first
    runs. :func:`map_items` later uses the same cluster. Raises :class:`NeedsDask` as :func:`require_dask`."""
    require_dask(jobs, scheduler)
    if scheduler is not None:
        connect(scheduler).close()  # a wrong address is an error now, before anything is written
        return
    if jobs <= 1:
        return
    client, _ = _client(jobs, None)
    # One task per worker, bound to it; the futures are kept (a released future is cancelled).
    _WARMING[jobs] = [client.submit(import_run_modules, workers=[address], allow_other_workers=False, pure=False)
                      for address in client.scheduler_info()["workers"]]


def _close_local(jobs: int) -> None:
    cluster, client = _LOCAL.pop(jobs, (None, None))
    _WARMING.pop(jobs, None)
    if client is not None:
        client.close()
        cluster.close()


#: The most items one Dask task carries when :func:`map_items` sizes its batches itself.
MAX_BATCH = 10


def batch_spans(n: int, workers: int, batch: int | None) -> list[tuple[int, int]]:
    """The ``(start, stop)`` item spans of the Dask tasks: ``batch`` items each, or with ``batch=None`` guided
    sizes: a quarter of the remaining items per worker, at most :data:`MAX_BATCH` and at least 1, so the
    tasks shrink toward the end and no worker is left with a long batch while the other idles (the tail
    of a campaign whose last runs are its longest)."""
    spans: list[tuple[int, int]] = []
    start = 0
    while start < n:
        size = batch if batch is not None else max(1, min(MAX_BATCH, (n - start) // (4 * workers)))
        spans.append((start, min(n, start + size)))
        start += size
    return spans


def run_batch(func: Callable[[T], R], batch: Sequence[T]) -> list[tuple[bool, Any]]:
    """One Dask task: ``func`` over ``batch`` in order, each as ``(True, result)`` or ``(False, exception)``."""
    out: list[tuple[bool, Any]] = []
    for item in batch:
        try:
            out.append((True, func(item)))
        except Exception as exc:  # recorded for the item; the batch goes on
            out.append((False, exc))
    return out


def _map_on_dask(func: Callable[[T], R], items: Sequence[T], done: Callable[[int, R], None], jobs: int,
                 scheduler: str | None, on_error: Callable[[T, BaseException], R] | None,
                 batch: int | None) -> bool:
    """:func:`map_items` on Dask (``done(index of the item, result)``); False when Ctrl-C cut it short."""
    require_dask(jobs, scheduler)
    # dask is an optional dependency (the campaign extra), as above.
    from dask.distributed import as_completed

    client, remote = _client(jobs, scheduler)
    spans = batch_spans(len(items), max(1, sum(client.nthreads().values())), batch)
    futures: list[Any] = []
    finished = False

    def settle(index: int, ok: bool, value: Any) -> None:
        if not ok:  # the item raised, or its worker died too often (KilledWorker)
            if on_error is None:
                raise value
            value = on_error(items[index], value)
        done(index, value)

    try:
        by_key = {}
        for start, stop in spans:
            future = client.submit(run_batch, func, list(items[start:stop]), pure=False)
            by_key[future.key] = (start, stop)
            futures.append(future)
        for future in as_completed(futures):
            start, stop = by_key[future.key]
            try:
                outcomes = future.result()
            except Exception as exc:  # the whole task failed (its worker died too often: KilledWorker)
                outcomes = [(False, exc)] * (stop - start)
            for offset, (ok, value) in enumerate(outcomes):
                settle(start + offset, ok, value)
        finished = True
    except KeyboardInterrupt:
        pass
    finally:
        try:
            client.cancel(futures)
        except Exception:  # shutting down after Ctrl-C or an error: what finished is kept already
            pass
        if remote:
            client.close()
        elif not finished:
            _close_local(jobs)  # a cluster cut short is not reused
    return finished


def run_tasks(tasks: Sequence[RunTask], on_row: Callable[[dict[str, Any]], None], *, jobs: int = 1,
              scheduler: str | None = None) -> bool:
    """Run ``tasks``, each row to ``on_row`` as it finishes; False when Ctrl-C cut it short."""
    interrupted = False

    def row_done(row: dict[str, Any]) -> None:
        nonlocal interrupted
        if row["status"] == INTERRUPTED:  # Ctrl-C inside a run in this process: not a result, and the end
            interrupted = True
            raise KeyboardInterrupt
        on_row(row)

    if not tasks:
        return True
    # Many short runs: batched Dask tasks (the rows still come one by one, each journaled as it is settled).
    result = map_items(run_row, tasks, jobs, row_done, scheduler=scheduler, on_error=failed_row, batch=None)
    return not (result.interrupted or interrupted)


# --------------------------------------------------------------------------- the output directory
class Journal:
    """The append-only journal of a campaign's rows (``DIR/journal.jsonl``), flushed row by row."""

    def __init__(self, out_dir: str) -> None:
        self.path = os.path.join(out_dir, JOURNAL)

    def rows(self) -> list[dict[str, Any]]:
        """The rows written so far (a torn last line, from a killed process, is skipped)."""
        if not os.path.isfile(self.path):
            return []
        out = []
        with open(self.path, encoding="utf-8") as fh:
            for line in fh:
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    continue
                if isinstance(row, dict) and "run_id" in row:
                    out.append(row)
        return out

    def append(self, row: Mapping[str, Any]) -> None:
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            os.fsync(fh.fileno())


def _column_type(values: Sequence[Any]) -> Any:
    # pyarrow is an optional dependency (the campaign extra): only writing the Parquet file needs it.
    import pyarrow as pa

    present = [v for v in values if v is not None]
    if not present:
        return pa.null()
    if all(isinstance(v, bool) for v in present):
        return pa.bool_()
    if all(isinstance(v, int) and not isinstance(v, bool) for v in present):
        return pa.int64()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
        return pa.float64()
    return pa.string()


def write_parquet(rows: Sequence[Mapping[str, Any]], columns: Sequence[str], path: str) -> None:
    """``rows`` as a Parquet file, one column per name in ``columns`` (types inferred: bool, int64, float64,
    else text; a value of a text column that is not text is written as JSON)."""
    # pyarrow is an optional dependency (the campaign extra), as above.
    import pyarrow as pa
    import pyarrow.parquet as pq

    arrays = {}
    for name in columns:
        values = [row.get(name) for row in rows]
        kind = _column_type(values)
        if kind == pa.float64():
            values = [None if v is None else float(v) for v in values]
        elif kind == pa.string():
            values = [v if v is None or isinstance(v, str) else json.dumps(v) for v in values]
        arrays[name] = pa.array(values, type=kind)
    pq.write_table(pa.table(arrays) if arrays else pa.table({}), path)


def read_parquet_rows(path: str) -> list[dict[str, Any]]:
    """The rows of a results file, as dicts (for comparisons and tests)."""
    # pyarrow is an optional dependency (the campaign extra), as above.
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def same_rows(a: Sequence[Mapping[str, Any]], b: Sequence[Mapping[str, Any]], ignore: Callable[[str], bool]) -> bool:
    """Whether two row lists are equal to the bit, NaN equal to NaN, columns for which ``ignore`` is true skipped."""
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        keys = [k for k in x if not ignore(k)]
        if sorted(keys) != sorted(k for k in y if not ignore(k)):
            return False
        for k in keys:
            u, v = x[k], y[k]
            if isinstance(u, float) and isinstance(v, float) and math.isnan(u) and math.isnan(v):
                continue
            if u != v or type(u) is not type(v):
                return False
    return True


# --------------------------------------------------------------------------- progress
class Progress:
    """A progress line on stderr: runs done of the total, failed, elapsed, estimated time left."""

    def __init__(self, total: int, already: int = 0, stream: TextIO | None = None, every_s: float = 0.5) -> None:
        self.total, self.done, self.failed, self.new = total, already, 0, 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.every_s = every_s if self.tty else max(every_s, 5.0)
        self.start = self.first = time.perf_counter()
        self.last = -math.inf

    def row(self, row: Mapping[str, Any]) -> None:
        if self.new == 0:  # the estimate counts from the first run done (not the cluster's start-up)
            self.first = time.perf_counter()
        self.done += 1
        self.new += 1
        self.failed += row.get("status") not in (COMPLETED, DIVERGED)
        now = time.perf_counter()
        if now - self.last >= self.every_s or self.done == self.total:
            self.last = now
            self.show(now)

    def line(self, now: float | None = None) -> str:
        now = now or time.perf_counter()
        elapsed = now - self.start
        left = self.total - self.done
        eta = (now - self.first) / (self.new - 1) * left if self.new > 1 else math.nan
        width = 24
        fill = int(width * self.done / self.total) if self.total else width
        eta_text = "—" if not math.isfinite(eta) else _duration(eta)
        return (f"campaign [{'#' * fill}{'.' * (width - fill)}] {self.done}/{self.total} runs, {self.failed} failed, "
                f"{_duration(elapsed)} elapsed, ETA {eta_text}")

    def show(self, now: float | None = None) -> None:
        end = "\r" if self.tty and self.done < self.total else "\n"
        print(("\r" if self.tty else "") + self.line(now), end=end, file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty and self.done < self.total:
            print(file=self.stream, flush=True)


def _duration(seconds: float) -> str:
    seconds = max(0.0, seconds)
    if seconds < 60:
        return f"{seconds:.0f} s"
    minutes, sec = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}h{minutes:02d}m" if hours else f"{minutes}m{sec:02d}s"
