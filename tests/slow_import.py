"""A module whose import takes 2 s in a worker process (as torch's and MuJoCo's take seconds).

For the test that a fresh pool worker's imports do not count against ``timeout_s``; it
imports at once in the test process itself.
"""

import multiprocessing
import time

if multiprocessing.parent_process() is not None:
    time.sleep(2.0)


def double(x: float) -> float:
    """``2 x``, at once."""
    return 2 * x
