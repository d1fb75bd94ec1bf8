"""A study's runs on a Dask cluster (``wm-bo study --scheduler``; the optional ``dask`` extra).

Each (problem, method, seed) is one Dask task: :func:`wm_bo.experiment.study_run.run_one` on a
worker, writing its run folder there. The study folder must therefore be on a file system that
every worker sees at the same path (one machine, or a shared mount), and every worker needs the
project's environment, as for ``evaluator.kind = "dask"`` (README, "Running on a cluster").

Faults: a worker that dies takes only its run with it. The run's rows are on disk, so the task
is submitted again (``retries`` times) and the fresh worker resumes the run from its last row:
the final history is that of an uninterrupted run. A run that dies more often is reported as
an error of that run; the study goes on, and ``--resume`` continues it later. A scheduler that
goes away stops the study with :class:`~wm_bo.errors.RunStoppedError`; finished rows are on
disk. If the study process itself stops, the queued runs are released with its client, and a
run already on a worker goes on to its end (its folder lock keeps a ``--resume`` that starts
meanwhile from writing it twice).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator
from typing import Any

from wm_bo.errors import FaultWarning, MissingExtraError, RunStoppedError
from wm_bo.evaluators import CONNECT_TIMEOUT_S, DEFAULT_RETRIES, POLL_S, connect
from wm_bo.experiment.imports import import_modules
from wm_bo.experiment.study_run import run_task
from wm_bo.parent_watch import current_guard

Work = tuple[Any, str, "str | None"]
"""A task, its run folder and the study's cache folder (``(Task, str, str | None)``), as the
process pool gets them."""


def dask_work(args: Work) -> tuple[str, str, str]:
    """One run on a Dask worker; returns ``(key, status, error)`` as the pool's worker does."""
    import torch

    task, run_dir, cache = args
    # As in the pool's workers: one thread per run (runs share the cores), which also keeps a
    # resumed run's floating point equal to an uninterrupted one's.
    torch.set_num_threads(1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        guard = current_guard()  # a Dask worker's parent is its nanny: no guard
        import_modules(task.imports, "imports")
        return task.key, *run_task(task.problem, task.method_spec, task.seed, run_dir, guard, cache)


class DaskRuns:
    """Runs submitted to a Dask scheduler, their results as they finish.

    Args:
        address: The scheduler (``tcp://host:port``).
        work: The runs, as :data:`Work` items.
        retries: How many times a run whose worker died is submitted again (it resumes).

    Raises:
        MissingExtraError: if ``dask.distributed`` is not installed.
        UserInputError: if no scheduler answers at ``address``.

    """

    def __init__(self, address: str, work: list[Work], retries: int = DEFAULT_RETRIES) -> None:
        try:
            import dask.distributed  # noqa: F401 - the extra's presence
        except ImportError as err:
            raise MissingExtraError(
                "wm-bo study --scheduler needs the optional extra: pip install 'wm-bo[dask]'"
            ) from err
        self.address = address
        self.retries = retries
        self.client = connect(address, "--scheduler")
        self._work = {item[0].key: item for item in work}
        self._tries = dict.fromkeys(self._work, 0)
        self._run_of: dict[Any, str] = {}  # Dask task key: run key
        self._pending = [self._submit(key) for key in self._work]

    def _submit(self, key: str) -> Any:
        self._tries[key] += 1
        # pure=False: a resubmitted run is a new task, not the failed one's cached result.
        future = self.client.submit(dask_work, self._work[key], pure=False)
        self._run_of[future.key] = key
        return future

    def results(self) -> Iterator[tuple[str, str, str]]:
        """``(key, status, error)`` of each run as it finishes (a lost run's status: error)."""
        from dask.distributed import KilledWorker, wait

        while self._pending:
            try:
                wait(self._pending, timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                pass
            except Exception:  # noqa: BLE001 - cancelled futures: the status check says why
                pass
            if self.client.status != "running":
                raise RunStoppedError(
                    f"lost the Dask scheduler at {self.address} (client {self.client.status}); "
                    "every finished row is on disk: start the scheduler and workers again and "
                    "rerun with --resume"
                )
            for future in [f for f in self._pending if f.done()]:
                self._pending.remove(future)
                key = self._run_of.pop(future.key)
                if future.status == "finished":
                    yield future.result()
                    continue
                err = future.exception() if future.status == "error" else None
                if isinstance(err, KilledWorker) and self._tries[key] <= self.retries:
                    warnings.warn(
                        f"run {key}: its Dask worker died; submitted again (retry "
                        f"{self._tries[key]} of {self.retries}), it resumes from its last row",
                        FaultWarning,
                        stacklevel=2,
                    )
                    self._pending.append(self._submit(key))
                    continue
                if isinstance(err, KilledWorker):
                    reason = "its Dask worker died"
                elif err is not None:  # dask_work reports a run's own errors: this is Dask's
                    reason = " ".join(f"{type(err).__name__}: {err}".split())
                else:
                    reason = f"the scheduler dropped the run ({future.status})"
                tries = self._tries[key]
                yield (
                    key,
                    "error",
                    f"{reason} ({tries} attempt{'s' * (tries > 1)}); --resume continues it",
                )

    def close(self) -> None:
        """Release the runs not finished (queued ones do not start) and close the client."""
        if self._pending:
            self.client.cancel(self._pending)
        self.client.close(timeout=CONNECT_TIMEOUT_S)
