"""What the GP is fitted to: the observed values, or their log, or them clipped at a fence.

``GPOptions.log_outcome`` models ``log f`` (for a positive ``f`` spanning decades);
``GPOptions.winsorize`` clips ``f`` at Tukey's upper fence, as Ax's default does, so that a few
very bad values do not flatten the GP where the optimum is. Both keep a failed (non-finite)
value as it is, for the failure policy to see.
"""

from __future__ import annotations

import torch
from torch import Tensor

from wm_bo.bo.surrogate import GPOptions


def model_outcomes(y: Tensor, options: GPOptions) -> Tensor:
    """The values ``y`` (``n``) as the GP is fitted to them.

    The log first, then the clip: both are monotone, so the best point (and the trust region
    around it) is the same on every scale.

    Raises:
        ValueError: with ``log_outcome``, for a finite value ``<= 0``.

    """
    if options.log_outcome:
        y = log_of(y)
    if options.winsorize:
        y = winsorized(y)
    return y


def winsorized(values: Tensor) -> Tensor:
    """Values clipped at Tukey's upper fence of their finite ones, for ``GPOptions.winsorize``.

    Args:
        values: ``n`` values; non-finite ones (failures) are kept as they are and take no
            part in the fence.

    Returns:
        The same shape: each finite value ``min(v, q3 + 1.5 (q3 - q1))``, with ``q1`` the
        nearest value at or below the 25th percentile and ``q3`` the nearest at or above the
        75th (Ax's ``_get_tukey_cutoffs``); unclipped where ``q1 == q3``. Only exact equality
        counts: a tiny spread is a tight fence.

    """
    finite = torch.isfinite(values)
    if finite.sum() < 2:
        return values
    kept = values[finite]
    q1 = torch.quantile(kept, 0.25, interpolation="lower")
    q3 = torch.quantile(kept, 0.75, interpolation="higher")
    if q3 == q1:
        # No spread to set a fence by (most values equal, a plateau): Tukey's fence would be
        # that value, and clipping at it would flatten every value above it (a plateau at the
        # minimum would leave the GP nothing but one value). Ax clips there; we do not.
        return values
    fence = q3 + 1.5 * (q3 - q1)
    return torch.where(finite, values.clamp(max=fence), values)


def log_of(values: Tensor) -> Tensor:
    """``log`` of the finite values (non-finite ones kept), for ``GPOptions.log_outcome``.

    Raises:
        ValueError: for a finite value ``<= 0``.

    """
    finite = torch.isfinite(values)
    if (values[finite] <= 0).any():
        raise ValueError(
            "gp.log_outcome models log f: every finite value of f must be > 0, got "
            f"{float(values[finite].min()):g}"
        )
    return torch.where(finite, values.log(), values)
