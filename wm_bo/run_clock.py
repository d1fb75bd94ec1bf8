"""A clock of the time this process has been running: a paused job is not a hung evaluation.

Ctrl-Z, a batch scheduler's suspend or ``kill -STOP`` to a process group stop a run and its
workers together; ``time.monotonic()`` runs on meanwhile, so an evaluation in flight would look
as if it had run for the whole pause. :class:`RunClock` runs only while this process runs: a
thread reads the monotonic clock every :data:`TICK_S`, and a gap between two readings longer
than :data:`MAX_GAP_S` (no thread of the process was scheduled) counts as one tick. A worker
stopped or deadlocked alone still times out: its parent, and this clock, run on.
"""

from __future__ import annotations

import os
import threading
import time

TICK_S = 0.1
"""How often (s) the clock's thread reads the monotonic clock."""
MAX_GAP_S = 2.0
"""A gap between readings longer than this (s) was a pause of the process, not running time.

Twenty ticks: a loaded machine delays a thread by milliseconds, a pause lasts seconds."""


class RunClock:
    """Seconds this process has been running since the clock started, pauses left out."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._last = time.monotonic()
        self._elapsed = 0.0
        self._thread = threading.Thread(target=self._tick, name="wm-bo-run-clock", daemon=True)
        self._thread.start()

    def _advance(self) -> float:
        with self._lock:
            now = time.monotonic()
            gap = now - self._last
            self._elapsed += gap if gap <= MAX_GAP_S else TICK_S
            self._last = now
            return self._elapsed

    def _tick(self) -> None:
        while True:
            time.sleep(TICK_S)
            self._advance()

    def now(self) -> float:
        """The running time (s); a difference of two readings is the running time between."""
        return self._advance()


_CLOCK: RunClock | None = None
_CLOCK_LOCK = threading.Lock()


def _forget_in_child() -> None:
    # A forked child has no clock thread: it starts a clock of its own on its first reading.
    global _CLOCK, _CLOCK_LOCK
    _CLOCK, _CLOCK_LOCK = None, threading.Lock()


os.register_at_fork(after_in_child=_forget_in_child)


def running_time() -> float:
    """The reading (s) of a :class:`RunClock` of this process, started on the first call."""
    global _CLOCK
    with _CLOCK_LOCK:
        if _CLOCK is None:
            _CLOCK = RunClock()
    return _CLOCK.now()
