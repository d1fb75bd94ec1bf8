"""Seeds of sub-streams: every random choice of a run is a pure function of its seed and keys."""

from __future__ import annotations

import numpy as np


def derive_seed(seed: int, *keys: int) -> int:
    """A 32-bit seed for a sub-stream, a pure function of ``(seed, *keys)``."""
    return int(np.random.SeedSequence([seed, *keys]).generate_state(1)[0])
