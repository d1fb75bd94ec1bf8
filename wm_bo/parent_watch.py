"""A worker process's watch on the process that started it: a worker never outlives its run.

Every local worker (an evaluation's pool worker, a study's run worker) is started by the run's
process and must end with it, also when the run is killed by SIGKILL or the kernel's
out-of-memory killer, which give the run no chance to stop its workers. Two tools, one test
(the worker's parent pid has changed: the worker was re-parented):

- :func:`watch_parent`, in a worker's initializer: a thread that ends the worker within
  :data:`PARENT_POLL_S` of its parent's death, whatever the worker is doing (waiting for work,
  simulating).
- :meth:`ParentGuard.check`, between the steps of a long task (a study's run, before each
  evaluation): it raises :class:`ParentGoneError` at once, so that the task writes nothing
  more once its parent is gone. :func:`current_guard` is the guard of this process.

A Dask worker's parent is its nanny, not the run: a task there has no guard (``None``).
"""

from __future__ import annotations

import os
import threading
import time

PARENT_POLL_S = 1.0
"""How often (s) a watched worker looks whether the process that started it is still there."""


class ParentGoneError(Exception):
    """The process that started this worker is gone: the task stops where it is."""


class ParentGuard:
    """Whether the parent of this process is still the one that started it.

    Args:
        parent: The parent's pid; None disables the check (a task in the run's own process,
            or on a Dask worker).

    """

    def __init__(self, parent: int | None) -> None:
        self.parent = parent

    def gone(self) -> bool:
        """True once the parent has died (this process was re-parented)."""
        return self.parent is not None and os.getppid() != self.parent

    def check(self) -> None:
        """Raise :class:`ParentGoneError` if the parent is gone."""
        if self.gone():
            raise ParentGoneError("the process that started this worker is gone")


_CURRENT = ParentGuard(None)


def current_guard() -> ParentGuard:
    """The guard :func:`watch_parent` installed in this process (a disabled one elsewhere)."""
    return _CURRENT


def watch_parent(parent: int) -> None:
    """Watch ``parent`` from a thread: end this process once it is gone (a worker initializer).

    A pool worker waits for work on a pipe whose writing end it holds itself (multiprocessing
    hands a worker both ends of its queue), so the parent's death never reaches it as an end
    of file: after a SIGKILL of the run, its workers would otherwise sleep for ever, each
    holding torch and MuJoCo. Also makes ``ParentGuard(parent)`` this process's
    :func:`current_guard`.

    Args:
        parent: The pid of the process that started this one.

    """
    global _CURRENT
    _CURRENT = ParentGuard(parent)
    threading.Thread(target=_end_when_gone, args=(_CURRENT,), daemon=True).start()


def _end_when_gone(guard: ParentGuard) -> None:
    while not guard.gone():
        time.sleep(PARENT_POLL_S)
    os._exit(1)
