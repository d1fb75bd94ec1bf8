"""Initial design: a seeded Latin hypercube in the box (MATLAB ``lhsdesign``), and the unit cube."""

from __future__ import annotations

import numpy as np
import torch
from scipy.stats import qmc
from torch import Tensor


def unit_bounds(d: int) -> Tensor:
    """``2 x d`` float64 bounds of the unit cube ``[0, 1]^d``.

    The box a case study's BO and a study's methods work in; each maps it to its variables'
    own box.

    Args:
        d: Number of dimensions.

    Returns:
        A ``2 x d`` float64 tensor: zeros, then ones.

    """
    return torch.stack([torch.zeros(d), torch.ones(d)]).double()


def latin_hypercube(n: int, bounds: Tensor, *, seed: int) -> Tensor:
    r"""Draw a Latin hypercube design of ``n`` points in a box.

    Each dimension is cut into ``n`` strata of equal width and every stratum holds exactly
    one point, placed uniformly at random inside it (``scramble=True``, as ``lhsdesign``
    without a criterion). The strata are permuted independently per dimension.

    Args:
        n: Number of points.
        bounds: A ``2 x d`` tensor of lower and upper bounds (units of the problem).
        seed: Seed of the generator; the same seed gives the same design.

    Returns:
        An ``n x d`` tensor with the dtype and device of ``bounds``.

    """
    d = bounds.shape[-1]
    sampler = qmc.LatinHypercube(d=d, rng=np.random.default_rng(seed))
    unit = torch.as_tensor(sampler.random(n), dtype=bounds.dtype, device=bounds.device)
    return bounds[0] + (bounds[1] - bounds[0]) * unit
