"""Where evaluations run: in this process, on a local process pool, or on a Dask cluster.

An evaluator maps a picklable function over items and yields the results *in input order* as
they become available, so a caller can record each one as soon as it and all before it are
done (``history.csv`` is written in that order); the pool and Dask also yield them as they
finish (``imap(..., ordered=False)``). Every evaluator is a context manager that releases its
workers on exit. This is the one execution layer: a study's runs go through it too, one run
an item (:mod:`wm_bo.experiment.study`), with the same retries, time limits and parent watch.

Faults, for the process pool and Dask (the serial evaluator runs in the caller's process: its
death is the run's, which ``--resume`` continues, and it cannot stop a simulation that hangs):

- A worker that dies mid-evaluation (killed, by the kernel's out-of-memory killer too, or a
  crash in native code) costs that evaluation only. It is retried on a fresh worker up to
  ``retries`` times; after that the caller's ``failed(item, reason, elapsed_s)`` gives its
  result (the objective records a failed evaluation with the reason), and the other items
  go on.
- An evaluation running longer than ``timeout_s`` is stopped by killing its worker, and
  ``failed`` records it with a reason starting ``timeout``. It is not retried: a simulation
  that hangs once hangs again.
- The timeout counts from the moment an item starts on a worker, not from its submission, and
  only the time in which this process was running (:mod:`wm_bo.run_clock`): a job paused as a
  whole (Ctrl-Z, a batch scheduler's suspend) is not a hang when it is continued.
  The process pool has one item in flight per worker, which starts at once. Dask keeps a
  second task waiting on each worker thread, so that the worker need not wait a round trip
  to the client between evaluations; each task reports its own start (a Dask event), and
  only a started task is timed. A task lost with its worker before it started (it was
  waiting behind the one that died) is submitted again without counting as a retry, up to
  ``UNSTARTED_LOSSES`` times.
- A Dask scheduler that goes away stops the run with :class:`~wm_bo.errors.RunStoppedError`;
  what finished is already recorded.

Each retry and each timeout is reported as a :class:`~wm_bo.errors.FaultWarning`.
"""

from __future__ import annotations

import logging
import math
import multiprocessing
import os
import signal
import threading
import time
import warnings
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor
from concurrent.futures import wait as wait_futures
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any, Protocol, TypeVar

from wm_bo.errors import FaultWarning, MissingExtraError, RunStoppedError, UserInputError
from wm_bo.parent_watch import watch_parent
from wm_bo.run_clock import running_time

T = TypeVar("T")
R = TypeVar("R")

EVALUATOR_KINDS: tuple[str, ...] = ("serial", "process", "dask")
DEFAULT_RETRIES = 1
POLL_S = 0.5
"""Longest wait (s) before the driver looks at the clock (timeouts) and the scheduler again."""
WORKER_ENVIRON = {
    "MALLOC_MMAP_THRESHOLD_": 32 * 2**20,
    "MALLOC_TRIM_THRESHOLD_": 64 * 2**20,
    "OMP_NUM_THREADS": 1,
    "MKL_NUM_THREADS": 1,
    "OPENBLAS_NUM_THREADS": 1,
}
"""The environment a Dask nanny gives its worker (``distributed.nanny.pre-spawn-environ``).

Dask's default sets ``MALLOC_TRIM_THRESHOLD_ = 65536``, which also freezes glibc's mmap
threshold at 128 KiB: every array of an evaluation's time series (MBs) is then a fresh
``mmap`` whose pages fault in again, about 14 ms of a 0.30 s evaluation (measured on one core
side by side with and without the variable). These values are the ones glibc's dynamic
thresholds grow to in a process pool's worker (32 MiB, twice that to trim); the thread counts
are Dask's own. ``docs/cluster.md`` gives them for workers started by hand."""
LOAD_TIMEOUT_S = 60.0
"""How long (s) a fresh pool worker may take to import what an evaluation needs (torch and
MuJoCo take a few seconds) before the evaluation's own ``timeout_s`` starts anyway."""
UNSTARTED_LOSSES = 3
"""How often an item may be lost before it started without that counting as an attempt.

A bound, because a task whose worker dies within milliseconds of its start may die before
its start event leaves the worker, and would otherwise be resubmitted for ever."""
START_TOPIC = "wm-bo-task-started"
"""The Dask event topic on which each task reports ``(key, worker address)`` as it starts."""
WORKER_PROFILE = False
"""``distributed.worker.profile.enabled`` for the workers: Dask's statistical profiler off.

It samples the worker's stacks every 10 ms, each time taking the GIL from the evaluation: 16
evaluations on a 1-worker local cluster took 5.6 % longer than serially with it and 1.5 %
without it (medians of 4, side by side; slow outliers of up to 0.5 s against 0.31 s came
with it). It feeds the dashboard's profile page only."""
WORKER_INTERVALS = {
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "5s",
    "distributed.worker.memory.monitor-interval": "1s",
}
"""Periodic checks of Dask's servers, at longer intervals than Dask's (20 ms, 0.5 s, 0.1 s).

Every Dask process (worker, nanny, scheduler) wakes its event loop at these intervals: to
measure how late its own tick is, to sample the system's CPU and memory for the dashboard,
to check the worker's memory against its limit. At Dask's intervals that cost 37-44 ms of
CPU per evaluation on a 2-worker local cluster (the worker processes' CPU beyond the
evaluations', plus the scheduler's and client's), 25-31 ms at these (4 interleaved pairs of
24 evaluations on 2 cores, one-off), CPU that a machine whose cores all evaluate takes from
the evaluations. A memory limit is then enforced within a second instead of 0.1 s."""
TASKS_PER_THREAD = 2
"""Dask tasks in flight per worker thread for evaluations (:meth:`DaskEvaluator.capacity`).

A second one waits on the worker, so that it starts without a round trip to the client once
the first ends: 0.3 s evaluations would otherwise leave the worker idle for part of each.
Tasks of minutes (a study's runs) take one: a run waiting behind another on a busy worker
would not start on one that becomes idle meanwhile."""
CONNECT_TIMEOUT_S = 10.0
"""How long (s) a Dask client tries to reach a scheduler before the address counts as wrong."""
END_WORKER_S = 5.0
"""How long (s) a Dask worker without a nanny may take to end itself after a timeout."""
NO_WORKERS_S = 60.0
"""How long (s) a Dask scheduler may have no worker while evaluations wait before the run stops.

Long enough for a nanny to start a fresh worker (seconds) or a user to start one; without a
limit a run whose workers are all gone would wait for ever."""

Failed = Callable[[Any, str, float], Any]
"""``failed(item, reason, elapsed_s)``: the result that stands for an item lost to a fault."""


class EvaluationLostError(RunStoppedError):
    """An item lost to a fault (worker death past the retries, a timeout) with no ``failed``."""


class Evaluator(Protocol):
    """What the objective needs from an evaluator."""

    workers: int

    def imap(
        self, fn: Callable[[T], R], items: Iterable[T], failed: Failed | None = None
    ) -> Iterator[R]:
        """Apply ``fn`` to every item; yield the results in input order."""
        ...

    def close(self) -> None:
        """Release the workers."""
        ...

    def __enter__(self) -> Evaluator: ...

    def __exit__(self, *exc: object) -> None: ...


class _Closing:
    """Context-manager plumbing shared by the evaluators."""

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the workers (nothing to release by default)."""


class SerialEvaluator(_Closing):
    """Evaluate one item after the other in this process (no start-up cost, no parallelism)."""

    workers = 1

    def imap(
        self, fn: Callable[[T], R], items: Iterable[T], failed: Failed | None = None
    ) -> Iterator[R]:
        """Apply ``fn`` to every item lazily, in order (``failed`` is never needed)."""
        return map(fn, items)


def available_cores() -> int:
    """CPU cores this process may use (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


MAX_WORKERS_PER_CORE = 4
"""Most local worker processes per available core (``evaluator.workers``, ``--workers``)."""


def max_workers() -> int:
    """Most local worker processes: :data:`MAX_WORKERS_PER_CORE` per available core."""
    return MAX_WORKERS_PER_CORE * available_cores()


def workers_allowed() -> str:
    """What a worker count may be, as the ``allowed:`` part of an error says it."""
    return (
        f"an integer in [0, {max_workers()}] (0: all cores; at most {MAX_WORKERS_PER_CORE} "
        "per core)"
    )


def check_workers(workers: int | None, where: str = "workers") -> int:
    """Return ``workers`` (``None`` as 0) if it is a sane count of local processes.

    More than :data:`MAX_WORKERS_PER_CORE` per core only wait for one another, and each holds
    torch and MuJoCo (~0.3 GB): thousands of them run the machine out of memory, so such a
    count is a typo, not a plan. A cluster's workers come through its address instead.

    Args:
        workers: The count (0 or ``None``: every available core).
        where: What the error names (a config key, an option).

    Raises:
        UserInputError: outside ``[0, max_workers()]``.

    """
    value = 0 if workers is None else workers
    if not 0 <= value <= max_workers():
        raise UserInputError(f"{where} = {workers!r} is out of range; allowed: {workers_allowed()}")
    return value


class _Backend(Protocol):
    """Workers as the fault-tolerant driver sees them; a handle is one submitted item."""

    def capacity(self) -> int:
        """How many items may be in flight now."""
        ...

    def submit(self, fn: Callable[[Any], Any], item: Any) -> Any:
        """Start ``fn(item)`` on an idle worker; return its handle."""
        ...

    def wait(self, handles: list[Any], timeout_s: float) -> list[Any]:
        """The handles that finished (or failed) within ``timeout_s``."""
        ...

    def collect(self, handle: Any) -> tuple[bool, Any]:
        """``(True, result)``, or ``(False, why the worker was lost)``.

        An exception that ``fn`` itself raised is re-raised: it is a bug, not a fault.
        """
        ...

    def stop(self, handle: Any) -> None:
        """Stop the evaluation of ``handle`` by killing its worker."""
        ...

    def running_since(self, handles: list[Any]) -> dict[Any, float]:
        """:func:`~wm_bo.run_clock.running_time` at which each started handle started."""
        ...

    def abandon(self, handles: list[Any]) -> None:
        """Drop items whose results are no longer wanted (an interrupted or closed batch)."""
        ...

    def check(self) -> None:
        """Raise :class:`RunStoppedError` if the workers can no longer be reached."""
        ...


@dataclass(frozen=True)
class FaultText:
    """What the fault warnings call an item of a batch, and what they add to a retry's.

    Attributes:
        name: ``name(item)``, e.g. ``"run washer_5dv/wmbo_ei/seed_0"``; ``None``:
            ``"evaluation i of a batch of n"``.
        on_retry: Appended to a retry's warning: what a retried item does (a study's run
            resumes from its last row).

    """

    name: Callable[[Any], str] | None = None
    on_retry: str = ""


EVALUATIONS = FaultText()
"""The evaluations of a batch, by their place in it."""


class _Driver:
    """Run ``fn`` over ``items`` on ``backend``, surviving faults (the module's docstring).

    Args:
        backend: Where the items run.
        fn: A picklable function of one item.
        items: The items.
        retries: Retries of an item whose worker died.
        timeout_s: Time limit of one item from its start (s); ``None``: none.
        failed: ``failed(item, reason, elapsed_s)``, the result of an item lost to a fault;
            ``None``: :class:`EvaluationLostError` instead.
        text: How the fault warnings name an item.

    """

    def __init__(
        self,
        backend: _Backend,
        fn: Callable[[Any], Any],
        items: Iterable[Any],
        retries: int,
        timeout_s: float | None,
        failed: Failed | None,
        text: FaultText,
    ) -> None:
        self.backend = backend
        self.fn = fn
        self.todo = list(items)
        self.retries = retries
        self.timed = timeout_s is not None
        self.limit = math.inf if timeout_s is None else timeout_s
        self.failed = failed
        self.text = text
        self.queue = deque(range(len(self.todo)))
        self.attempts = [0] * len(self.todo)
        self.unstarted = [0] * len(self.todo)  # losses before the item started on a worker
        self.running: dict[Any, tuple[int, float]] = {}  # handle: (item, time submitted)

    def results(self, ordered: bool) -> Iterator[Any]:
        """The items' results, in input order or as they finish."""
        waiting: dict[int, Any] = {}
        nxt = 0
        try:
            while self.queue or self.running:
                for i, value in self._step():
                    if ordered:
                        waiting[i] = value
                    else:
                        yield value
                while nxt in waiting:
                    yield waiting.pop(nxt)
                    nxt += 1
        finally:
            # An interrupted batch (Ctrl-C, an error, a caller that stopped early) leaves no
            # simulation behind.
            self.backend.abandon(list(self.running))

    def _name(self, i: int) -> str:
        if self.text.name is not None:
            return self.text.name(self.todo[i])
        return f"evaluation {i + 1} of a batch of {len(self.todo)}"

    def _lose(self, i: int, reason: str, elapsed_s: float) -> tuple[int, Any]:
        if self.failed is None:
            raise EvaluationLostError(f"item {i} of the batch was lost: {reason}")
        return i, self.failed(self.todo[i], reason, elapsed_s)

    def _step(self) -> list[tuple[int, Any]]:
        """Fill the workers, wait (to the first time limit at most), collect, time out."""
        backend = self.backend
        while self.queue and len(self.running) < backend.capacity():
            i = self.queue.popleft()
            self.attempts[i] += 1
            self.running[backend.submit(self.fn, self.todo[i])] = (i, running_time())
        since = backend.running_since(list(self.running)) if self.timed else {}
        wait_s = POLL_S
        if since:
            wait_s = min(wait_s, max(0.0, min(since.values()) + self.limit - running_time()))
        done = [self._collect(handle) for handle in backend.wait(list(self.running), wait_s)]
        backend.check()
        now = running_time()
        for handle, t0 in since.items():
            # One that ended since the wait is collected on the next pass, not stopped.
            if handle in self.running and now - t0 > self.limit and not handle.done():
                done.append(self._time_out(handle, now - t0))
        return [d for d in done if d is not None]

    def _collect(self, handle: Any) -> tuple[int, Any] | None:
        """A finished handle's ``(item, result)``; None if the item goes back to the queue."""
        i, t0 = self.running.pop(handle)
        started = handle in self.backend.running_since([handle])
        ok, value = self.backend.collect(handle)
        if ok:
            return i, value
        if not started and self.unstarted[i] < UNSTARTED_LOSSES:
            # It waited behind the evaluation whose worker died: not an attempt.
            self.unstarted[i] += 1
            self.attempts[i] -= 1
            self.queue.appendleft(i)
            return None
        if self.attempts[i] <= self.retries:
            then = f"; {self.text.on_retry}" if self.text.on_retry else ""
            warnings.warn(
                f"{self._name(i)}: {value}; retrying it on a fresh worker (retry "
                f"{self.attempts[i]} of {self.retries}){then}",
                FaultWarning,
                stacklevel=4,
            )
            self.queue.appendleft(i)
            return None
        tries = f"{self.attempts[i]} attempt{'s' * (self.attempts[i] > 1)}"
        return self._lose(i, f"worker lost: {value} ({tries})", running_time() - t0)

    def _time_out(self, handle: Any, elapsed_s: float) -> tuple[int, Any]:
        """Stop an item past the time limit: its worker is stopped, the item lost."""
        i, _ = self.running.pop(handle)
        self.backend.stop(handle)
        warnings.warn(
            f"{self._name(i)} ran past evaluator.timeout_s = {self.limit:g} s; its worker was "
            "stopped",
            FaultWarning,
            stacklevel=4,
        )
        return self._lose(i, f"timeout: still running after {self.limit:g} s", elapsed_s)


class _Faulty(_Backend, Protocol):
    """A backend with its fault settings: what :meth:`_Driven.imap` needs of ``self``."""

    retries: int
    timeout_s: float | None


class _Driven(_Closing):
    """``imap`` of an evaluator that is its own :class:`_Backend`."""

    def imap(
        self: _Faulty,
        fn: Callable[[T], R],
        items: Iterable[T],
        failed: Failed | None = None,
        *,
        text: FaultText = EVALUATIONS,
        ordered: bool = True,
    ) -> Iterator[R]:
        """Apply ``fn`` to every item, surviving faults; yield the results in input order.

        Args:
            fn: A picklable function of one item.
            items: The items.
            failed: ``failed(item, reason, elapsed_s)``, the result of an item lost to a
                worker's death (after the retries) or to the timeout; ``None`` raises
                :class:`EvaluationLostError` instead.
            text: How the fault warnings name an item (default: by its place in the batch).
            ordered: False: each result as soon as it is there instead (long items whose
                order does not matter: a study's runs).

        """
        driver = _Driver(self, fn, items, self.retries, self.timeout_s, failed, text)
        return driver.results(ordered)


def _loaded(fn: Callable[[Any], Any], item: Any) -> None:
    """Nothing: its arguments' unpickling is the point (:meth:`_PoolWorker.load`)."""


def _ignore_sigint() -> None:
    # Ctrl-C reaches the whole process group: the parent stops the run (and these workers);
    # a worker's own KeyboardInterrupt would only print a traceback per worker.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _init_pool_worker(parent: int) -> None:
    _ignore_sigint()
    watch_parent(parent)  # a worker must not outlive a run killed by SIGKILL


class _PoolWorker:
    """One worker process, as a one-process pool: its death or its kill touches one item."""

    def __init__(self) -> None:
        # spawn: the parent may hold torch's thread pools, which a fork would copy broken.
        self.pool = ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context("spawn"),
            initializer=_init_pool_worker,
            initargs=(os.getpid(),),
        )
        ready = self.pool.submit(os.getpid)
        # The pool starts its process inside submit, so the process is known at once: its pid
        # and its kill need no word from the worker, which one that hangs as it starts (in
        # its imports) never sends. (``_processes``: CPython's pid -> Process table.)
        processes = list(getattr(self.pool, "_processes", None) or {})
        self._process = self.pool._processes[processes[0]] if processes else None
        self._ready = ready

    @property
    def pid(self) -> int:
        """The worker's process id."""
        if self._process is not None and self._process.pid is not None:
            return self._process.pid
        return self._ready.result()

    def load(self, fn: Callable[[Any], Any], item: Any, timeout_s: float | None) -> None:
        """Unpickle ``fn`` and ``item`` in the worker once, importing their modules.

        A fresh worker's first call would otherwise spend its imports (torch, MuJoCo: seconds)
        inside the evaluation's time limit. Waits at most ``timeout_s`` (s; None: no limit), so
        that an import that hangs still ends in the evaluation's timeout.
        """
        self.pool.submit(_loaded, fn, item).result(timeout=timeout_s)

    def kill(self) -> None:
        """Kill the process (whatever it is doing) and release the pool."""
        if self._process is not None:
            self._process.kill()  # SIGKILL; nothing if it was already reaped (no pid reuse)
        else:
            try:
                os.kill(self._ready.result(), signal.SIGKILL)
            except (ProcessLookupError, BrokenProcessPool):
                pass
        self.pool.shutdown(wait=True, cancel_futures=True)


class ProcessEvaluator(_Driven):
    """A pool of worker processes on this machine that survives the death of a worker.

    Each worker is a one-process ``ProcessPoolExecutor`` (started with ``spawn``), so that a
    worker that dies or is killed (:meth:`imap`'s timeout) breaks only its own item; the pool
    replaces it with a fresh one. Workers start on the first ``imap`` and are reused until
    :meth:`close`, so their start-up (about a second each, in parallel) is paid once.

    Args:
        workers: Number of processes; ``None`` or 0 for every available core; at most
            :data:`MAX_WORKERS_PER_CORE` per core.
        retries: How many times an item whose worker died is retried on a fresh worker.
        timeout_s: Stop an evaluation running longer than this (s); ``None``: no limit.

    Raises:
        UserInputError: for a worker count outside :func:`check_workers`' range.

    """

    def __init__(
        self,
        workers: int | None = None,
        *,
        retries: int = DEFAULT_RETRIES,
        timeout_s: float | None = None,
    ) -> None:
        # The last guard before processes start: no caller can spawn thousands of them.
        self.workers = check_workers(workers) or available_cores()
        self.retries = retries
        self.timeout_s = timeout_s
        self._idle: list[_PoolWorker] = []
        self._busy: dict[Future[Any], _PoolWorker] = {}
        self._since: dict[Future[Any], float] = {}

    # --- the driver's backend ---

    def capacity(self) -> int:
        """How many items may be in flight: one per worker."""
        return self.workers

    def submit(self, fn: Callable[[Any], Any], item: Any) -> Future[Any]:
        """Start ``fn(item)`` on an idle worker (a fresh one if none is idle)."""
        if not self._idle:
            # Start every missing worker at once, so that their start-ups overlap, and wait
            # for them and their imports: the timeout is to count the evaluation alone.
            missing = self.workers - len(self._busy)
            self._idle = [_PoolWorker() for _ in range(max(1, missing))]
            for started in self._idle:
                self._load(started, fn, item)
        worker = self._idle.pop()
        try:
            future = worker.pool.submit(fn, item)
        except BrokenProcessPool:  # it died while idle
            worker.kill()
            worker = _PoolWorker()
            self._load(worker, fn, item)
            future = worker.pool.submit(fn, item)
        self._busy[future] = worker
        self._since[future] = running_time()  # the worker is up: it starts at once
        return future

    def _load(self, worker: _PoolWorker, fn: Callable[[Any], Any], item: Any) -> None:
        """Have a fresh worker import what ``fn(item)`` needs (see :meth:`_PoolWorker.load`)."""
        try:
            limit = None if self.timeout_s is None else max(self.timeout_s, LOAD_TIMEOUT_S)
            worker.load(fn, item, limit)
        except Exception:  # a dead worker, a bad pickle, a hung import: the call reports it
            pass

    def wait(self, handles: list[Future[Any]], timeout_s: float) -> list[Future[Any]]:
        """The futures done within ``timeout_s``."""
        return list(wait_futures(handles, timeout_s, return_when=FIRST_COMPLETED).done)

    def collect(self, handle: Future[Any]) -> tuple[bool, Any]:
        """The result, or why the worker was lost (it is then replaced)."""
        worker = self._busy.pop(handle)
        self._since.pop(handle, None)
        err = handle.exception()
        if isinstance(err, BrokenProcessPool):
            pid = worker.pid
            worker.kill()
            return False, f"worker process {pid} died"
        self._idle.append(worker)
        return True, handle.result()

    def stop(self, handle: Future[Any]) -> None:
        """Kill the worker of ``handle``; a fresh one replaces it on the next submit."""
        worker = self._busy.pop(handle, None)
        self._since.pop(handle, None)
        if worker is not None:
            worker.kill()

    def running_since(self, handles: list[Future[Any]]) -> dict[Future[Any], float]:
        """When each item was handed to its (running) worker."""
        return {h: self._since[h] for h in handles if h in self._since}

    def abandon(self, handles: list[Future[Any]]) -> None:
        """Kill the workers of ``handles``: a running call cannot be cancelled otherwise."""
        for handle in handles:
            self.stop(handle)

    def check(self) -> None:
        """Local processes: nothing to lose contact with."""

    # --- the evaluator (imap: _Driven's) ---

    def pids(self) -> list[int]:
        """Process ids of the workers started so far (busy and idle)."""
        return [w.pid for w in [*self._idle, *self._busy.values()]]

    def close(self) -> None:
        """Stop the workers, killing any that is still evaluating."""
        for worker in [*self._busy.values(), *self._idle]:
            worker.kill()
        self._busy.clear()
        self._idle.clear()


def _local_cluster(workers: int | None) -> Any:
    """A ``LocalCluster`` of ``workers`` one-thread worker processes (0 or None: every core).

    Its scheduler does not retry on its own (the evaluator does), and its workers start with
    the project's environment and settings (``docs/cluster.md``'s scheduler settings).
    """
    import dask
    from dask.distributed import LocalCluster

    settings = {
        "distributed.scheduler.allowed-failures": 0,
        # A task beyond the driver's two per worker thread would wait at the scheduler, not
        # on a busy worker.
        "distributed.scheduler.worker-saturation": 1.0,
        "distributed.nanny.pre-spawn-environ": WORKER_ENVIRON,
        "distributed.worker.profile.enabled": WORKER_PROFILE,
        **WORKER_INTERVALS,
    }
    with dask.config.set(settings):
        return LocalCluster(
            n_workers=check_workers(workers) or available_cores(),
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            # The faults it logs are reported once, as FaultWarnings, by imap.
            silence_logs=logging.CRITICAL,
            preload=[__name__],  # dask_setup below, in every worker
        )


class DaskEvaluator(_Driven):
    """Evaluations on a Dask cluster (the optional ``dask`` extra).

    Every worker needs this package and its dependencies installed (the same environment as
    the client): tasks are ``wm_bo.objective.evaluate_design`` calls (or a study's runs),
    pickled by reference. A worker that dies is replaced by its nanny; the evaluation it held
    is retried by this evaluator, up to ``retries`` times. A local cluster's scheduler is set
    up so that it does not retry on its own (``distributed.scheduler.allowed-failures = 0``);
    start an external scheduler the same way (``docs/cluster.md``) for the
    same count.

    Args:
        address: Scheduler address (``tcp://host:port``); empty for a ``LocalCluster`` on
            this machine.
        workers: Workers of the local cluster (ignored with an address); 0 for all cores; at
            most :data:`MAX_WORKERS_PER_CORE` per core.
        retries: How many times an item whose worker died is retried.
        timeout_s: Stop an evaluation running longer than this (s; its worker is restarted);
            ``None``: no limit.
        tasks_per_thread: Tasks in flight per worker thread (see :meth:`capacity`).
        address_option: Where ``address`` came from, as the error of a wrong one names it.
        needed_by: What needs Dask, as the error of a missing extra names it.
        kept: What is safe when the run stops (a lost scheduler, no worker left), as the
            error says it.

    Raises:
        MissingExtraError: if ``dask.distributed`` is not installed, with the command that
            adds it.
        UserInputError: if no scheduler answers at ``address``, or for a local cluster's
            worker count outside :func:`check_workers`' range.

    """

    def __init__(
        self,
        address: str = "",
        workers: int | None = None,
        *,
        retries: int = DEFAULT_RETRIES,
        timeout_s: float | None = None,
        tasks_per_thread: int = TASKS_PER_THREAD,
        address_option: str = "evaluator.address, --scheduler",
        needed_by: str = "evaluator 'dask'",
        kept: str = "every finished evaluation is recorded",
    ) -> None:
        try:
            from dask.distributed import Client
        except ImportError as err:
            raise MissingExtraError(
                f"{needed_by} needs the optional extra: pip install 'wm-bo[dask]'"
            ) from err
        self.address = address
        self.retries = retries
        self.timeout_s = timeout_s
        self.tasks_per_thread = tasks_per_thread
        self.kept = kept
        self._cluster = None
        # The faults the client logs (a lost scheduler, with tracebacks) reach the user once,
        # as imap's FaultWarnings and RunStoppedError.
        self._client_log = logging.getLogger("distributed.client")
        self._client_log_level = self._client_log.level
        self._client_log.setLevel(logging.CRITICAL)
        if address:
            self._client = connect(address, address_option)
        else:
            self._cluster = _local_cluster(workers)
            self._client = Client(self._cluster)
            address = self._cluster.scheduler_address
        self.address = address
        self.workers = max(1, sum(self._client.nthreads().values()))
        self._capacity = (self.workers, time.monotonic())
        self._no_workers_since: float | None = None
        self._mine: set[str] = set()  # keys of the tasks in flight
        self._since: dict[str, float] = {}  # task key: when its start event arrived
        self._where: dict[str, str] = {}  # task key: the worker that runs it
        try:
            self._listen()
        except BaseException:
            self.close()  # no client or local cluster left behind
            raise

    def _listen(self) -> None:
        """Subscribe to the tasks' start events, and wait until the scheduler forwards them.

        The subscription travels on the client's batched stream, a task's start on the
        worker's: an event sent before the scheduler had the subscription would be lost, so
        a probe event is logged until it comes back.
        """
        heard = threading.Event()

        def on_event(event: tuple[float, Any]) -> None:
            # Runs in the client's event-loop thread; dict updates are atomic under the GIL.
            msg = event[1]
            if isinstance(msg, dict) and msg.get("probe") == self._client.id:
                heard.set()
            elif isinstance(msg, dict) and msg.get("key") in self._mine:
                self._since.setdefault(msg["key"], running_time())
                self._where[msg["key"]] = msg["worker"]

        self._client.subscribe_topic(START_TOPIC, on_event)
        deadline = time.monotonic() + CONNECT_TIMEOUT_S
        while not heard.is_set():
            if time.monotonic() > deadline:
                raise RunStoppedError(
                    f"the Dask scheduler at {self.address} did not forward events within "
                    f"{CONNECT_TIMEOUT_S:g} s"
                )
            try:
                self._client.log_event(START_TOPIC, {"probe": self._client.id})
            except OSError as err:  # the scheduler went away meanwhile
                raise RunStoppedError(f"lost the Dask scheduler at {self.address}: {err}") from None
            heard.wait(0.05)

    # --- the driver's backend ---

    def capacity(self) -> int:
        """``tasks_per_thread`` tasks per worker thread the scheduler knows now.

        The thread count is looked up every ``POLL_S``. With the default of two, the second
        task waits on the worker (these are not root-ish tasks, so the scheduler sends them on
        at once), so that the worker starts it as soon as the first is done instead of after
        a round trip through the client; more would gain nothing and would be queued at the
        scheduler instead.
        """
        self.check()
        return self.tasks_per_thread * max(1, self._capacity[0])

    def _poll_workers(self) -> None:
        """Refresh the scheduler's worker-thread count (at most every ``POLL_S``)."""
        n, when = self._capacity
        now = time.monotonic()
        if now - when <= POLL_S:
            return
        n = sum(self._client.nthreads().values())
        self._capacity = (n, now)
        # The clock runs only while tasks wait: between batches (a GP fit) no worker is needed.
        if n or not self._mine:
            self._no_workers_since = None
        elif self._no_workers_since is None:
            self._no_workers_since = running_time()  # a paused job is not a scheduler left alone

    def submit(self, fn: Callable[[Any], Any], item: Any) -> Any:
        """Submit one task, which reports its start."""
        if not self._mine:
            # A batch starts: the no-worker clock counts from now, not from a poll before the
            # GP fit between batches.
            self._no_workers_since = None
        # pure=False: two equal designs are still two evaluations (and two history rows).
        future = self._client.submit(_announced, fn, item, pure=False)
        self._mine.add(future.key)
        return future

    def _forget(self, key: str) -> None:
        self._mine.discard(key)
        self._since.pop(key, None)
        self._where.pop(key, None)

    def wait(self, handles: list[Any], timeout_s: float) -> list[Any]:
        """The futures done within ``timeout_s``."""
        from distributed.client import FuturesCancelledError, wait

        try:
            wait(handles, timeout=max(timeout_s, 0.01), return_when="FIRST_COMPLETED")
        except TimeoutError:
            pass
        except FuturesCancelledError:  # e.g. the scheduler went away: collect() says so
            pass
        return [h for h in handles if h.done()]

    def collect(self, handle: Any) -> tuple[bool, Any]:
        """The result, or why the worker was lost."""
        from dask.distributed import KilledWorker

        if handle.status == "error":
            err = handle.exception()
            if isinstance(err, KilledWorker):
                self._forget(handle.key)
                return False, "its Dask worker died"
        elif handle.status != "finished":  # cancelled, lost: the scheduler went away
            self.check()
            self._forget(handle.key)
            return False, f"the scheduler dropped the task ({handle.status})"
        self._forget(handle.key)
        return True, handle.result()

    def running_since(self, handles: list[Any]) -> dict[Any, float]:
        """When each task's start event reached this client; a task not yet started: absent."""
        return {h: self._since[h.key] for h in handles if h.key in self._since}

    def stop(self, handle: Any) -> None:
        """Cancel the task and restart the worker that runs it (its nanny starts a new one).

        A task waiting on that worker goes back to the scheduler, or is lost and submitted
        again by the driver, unstarted, without counting as an attempt.
        """
        where = self._where.get(handle.key)
        self._forget(handle.key)
        try:
            self._client.cancel(handle)
            if not where:
                return
            info = self._client.scheduler_info(n_workers=-1)["workers"].get(where)
            if info is None:  # the worker is gone already
                return
            if info.get("nanny") is None:
                self._end_without_nanny(where)
                return
            self._client.restart_workers([where], raise_for_error=False)
        except (OSError, KeyError):
            # The scheduler went away (check() says so), or the worker did (a KeyError
            # inside restart_workers): either way it no longer runs the task.
            pass

    def _end_without_nanny(self, where: str) -> None:
        """End a worker that no nanny can restart, or at least take it out of the cluster.

        A thread cannot be stopped, and nothing restarts the process: left alone, its one
        thread would hold the stopped task for ever. The worker's event loop ends the process
        (``client.run``), unless the process is frozen (a SIGSTOP, a C call holding the GIL):
        ``client.run`` would then wait for ever, so it gets ``END_WORKER_S`` in a thread, and
        the scheduler is told to drop the worker, which then gets no more tasks.
        """

        def end() -> None:
            try:
                self._client.run(_end_worker, workers=[where], on_error="ignore")
            except Exception:  # noqa: BLE001 - the scheduler or the worker went away
                pass

        threading.Thread(target=end, daemon=True, name="wm-bo-end-worker").start()
        # client.run says nothing either way (its errors ignored, an ended worker never
        # answers): the worker has ended when the scheduler no longer lists it.
        deadline = time.monotonic() + END_WORKER_S
        ended = False
        while not ended and time.monotonic() < deadline:
            time.sleep(0.1)
            ended = where not in self._client.scheduler_info(n_workers=-1)["workers"]
        if not ended:

            async def drop(dask_scheduler: Any, address: str) -> None:
                # Defined here, so that it travels by value: the scheduler's host need not
                # have wm-bo installed.
                if address in dask_scheduler.workers:
                    await dask_scheduler.remove_worker(
                        address, stimulus_id="wm-bo-timeout", close=True
                    )

            self._client.run_on_scheduler(drop, address=where)
        what = (
            "so it was ended to stop the evaluation"
            if ended
            else f"and did not answer within {END_WORKER_S:g} s (a frozen process?), so the "
            "scheduler was told to drop it"
        )
        warnings.warn(
            f"the Dask worker {where} has no nanny to restart it (started with --no-nanny), "
            f"{what}; start workers with their nanny (the default) to keep their number",
            FaultWarning,
            stacklevel=3,
        )

    def abandon(self, handles: list[Any]) -> None:
        """Cancel the tasks (a worker finishes a task it has started; the result is dropped)."""
        for handle in handles:
            self._forget(handle.key)
        if handles and self._client.status == "running":
            self._client.cancel(handles)

    def check(self) -> None:
        """Raise :class:`RunStoppedError` if the workers can no longer be reached.

        That is, the client lost its scheduler, or the scheduler has had no worker for
        ``NO_WORKERS_S`` while tasks of this evaluator wait.
        """
        if self._client.status != "running":
            raise RunStoppedError(
                f"lost the Dask scheduler at {self.address} (client {self._client.status}); "
                f"{self.kept}: start the scheduler and workers again and rerun with --resume"
            )
        try:
            self._poll_workers()
        except OSError as err:
            raise RunStoppedError(f"lost the Dask scheduler at {self.address}: {err}") from None
        since = self._no_workers_since
        if self._mine and since is not None and running_time() - since > NO_WORKERS_S:
            raise RunStoppedError(
                f"the Dask scheduler at {self.address} has had no worker for "
                f"{NO_WORKERS_S:g} s; {self.kept}: start workers "
                "(with their nanny, the default) and rerun with --resume"
            )

    # --- the evaluator (imap: _Driven's) ---

    def close(self) -> None:
        """Close the client and the local cluster, if any."""
        self._client.close(timeout=CONNECT_TIMEOUT_S)
        if self._cluster is not None:
            self._cluster.close()
        self._client_log.setLevel(self._client_log_level)


def connect(address: str, field: str) -> Any:
    """A Dask ``Client`` of the scheduler at ``address``.

    Args:
        address: ``tcp://host:port``.
        field: Where the address came from, for the error (e.g. ``"--scheduler"``).

    Raises:
        UserInputError: if no scheduler answers within ``CONNECT_TIMEOUT_S``.

    """
    from dask.distributed import Client

    try:
        return Client(address, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError) as err:
        raise UserInputError(
            f"no Dask scheduler answers at {address} ({field}) within {CONNECT_TIMEOUT_S:g} s "
            f"({err}); allowed: the address of a running scheduler, e.g. tcp://host:8786"
        ) from None


def _end_worker() -> None:
    """End the worker process at once (run in its event loop, beside a hung task's thread)."""
    os._exit(1)


def _announced(fn: Callable[[T], R], item: T) -> R:
    """``fn(item)`` on a Dask worker, after telling the client that it starts now."""
    from distributed import get_worker

    worker = get_worker()
    worker.log_event(START_TOPIC, {"key": worker.get_current_task(), "worker": worker.address})
    return fn(item)


def dask_setup(worker: object) -> None:
    """Dask preload hook: a local cluster's workers leave Ctrl-C to the run, as the pool's do.

    They share the terminal's process group, so Ctrl-C reaches them too; the run then closes
    the cluster. A worker that handled it itself would print a traceback and be restarted.
    """
    _ignore_sigint()


def make_evaluator(
    kind: str = "process",
    workers: int | None = None,
    address: str = "",
    *,
    retries: int = DEFAULT_RETRIES,
    timeout_s: float | None = None,
) -> Any:
    """Build an evaluator by name.

    Args:
        kind: ``"serial"``, ``"process"`` (local pool) or ``"dask"``.
        workers: Worker count for ``"process"`` and a local Dask cluster; 0/None for all cores.
        address: Dask scheduler address (``"dask"`` only).
        retries: Retries of an item whose worker died (``"process"``, ``"dask"``).
        timeout_s: Time limit of one evaluation (s; ``"process"``, ``"dask"``); None: none.

    Returns:
        An :class:`Evaluator`.

    """
    if kind == "serial":
        return SerialEvaluator()
    if kind == "process":
        return ProcessEvaluator(workers, retries=retries, timeout_s=timeout_s)
    if kind == "dask":
        return DaskEvaluator(address, workers, retries=retries, timeout_s=timeout_s)
    raise UserInputError(f"evaluator {kind!r} is not known; allowed: {', '.join(EVALUATOR_KINDS)}")
