"""Where evaluations run: in this process, on a local process pool, or on a Dask cluster.

An evaluator maps a picklable function over items and yields the results *in input order* as
they become available, so a caller can record each one as soon as it and all before it are
done (``history.csv`` is written in that order). Every evaluator is a context manager that
releases its workers on exit.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Protocol, TypeVar

T = TypeVar("T")
R = TypeVar("R")

EVALUATOR_KINDS: tuple[str, ...] = ("serial", "process", "dask")


class Evaluator(Protocol):
    """What the objective needs from an evaluator."""

    workers: int

    def imap(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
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

    def imap(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
        """Apply ``fn`` to every item lazily, in order."""
        return map(fn, items)


def available_cores() -> int:
    """CPU cores this process may use (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


class ProcessEvaluator(_Closing):
    """A pool of worker processes on this machine.

    Workers are started with ``spawn``: the parent may hold torch's thread pools, which a
    ``fork`` would copy in an unusable state. The pool starts lazily on the first ``imap`` and
    is reused until :meth:`close`, so its start-up (about a second per worker) is paid once.

    Args:
        workers: Number of processes; ``None`` or 0 for every available core.

    """

    def __init__(self, workers: int | None = None) -> None:
        if workers is not None and workers < 0:
            raise ValueError(f"workers={workers} is out of range; allowed: 0 (all cores) or more")
        self.workers = workers or available_cores()
        self._pool: ProcessPoolExecutor | None = None

    def imap(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
        """Submit every item at once; yield the results in input order."""
        if self._pool is None:
            self._pool = ProcessPoolExecutor(
                max_workers=self.workers, mp_context=multiprocessing.get_context("spawn")
            )
        return self._pool.map(fn, items)

    def close(self) -> None:
        """Shut the pool down, cancelling work not yet started."""
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None


class DaskEvaluator(_Closing):
    """Evaluations on a Dask cluster (the optional ``dask`` extra).

    Args:
        address: Scheduler address; empty for a ``LocalCluster`` on this machine.
        workers: Workers of the local cluster (ignored with an address); 0 for all cores.

    Raises:
        MissingExtraError: if ``dask.distributed`` is not installed, with the command that
            adds it.

    """

    def __init__(self, address: str = "", workers: int | None = None) -> None:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as err:
            raise ImportError(
                "evaluator 'dask' needs the optional extra: pip install 'wm-bo[dask]'"
            ) from err
        if address:
            self._cluster = None
            self._client = Client(address)
        else:
            n = workers or available_cores()
            self._cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True)
            self._client = Client(self._cluster)
        self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))

    def imap(self, fn: Callable[[T], R], items: Iterable[T]) -> Iterator[R]:
        """Submit every item to the cluster; yield the results in input order."""
        # pure=False: two equal designs are still two evaluations (and two history rows).
        futures = self._client.map(fn, list(items), pure=False)
        return (f.result() for f in futures)

    def close(self) -> None:
        """Close the client and the local cluster, if any."""
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()


def make_evaluator(kind: str = "process", workers: int | None = None, address: str = "") -> Any:
    """Build an evaluator by name.

    Args:
        kind: ``"serial"``, ``"process"`` (local pool) or ``"dask"``.
        workers: Worker count for ``"process"`` and a local Dask cluster; 0/None for all cores.
        address: Dask scheduler address (``"dask"`` only).

    Returns:
        An :class:`Evaluator`.

    """
    if kind == "serial":
        return SerialEvaluator()
    if kind == "process":
        return ProcessEvaluator(workers)
    if kind == "dask":
        return DaskEvaluator(address, workers)
    raise ValueError(f"evaluator {kind!r} is not known; allowed: {', '.join(EVALUATOR_KINDS)}")
