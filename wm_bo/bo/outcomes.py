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


def model_outcomes(y: Tensor, Y: Tensor | None, options: GPOptions) -> tuple[Tensor, Tensor | None]:
    """The values ``y`` (``n``) and outputs ``Y`` (``n x m`` or None) the GP is fitted to.

    The log first, then the clip: both are monotone, so the best point (and the trust region
    around it) is the same on every scale.

    Raises:
        ValueError: with ``log_outcome``, for a finite value ``<= 0``.

    """
    if options.log_outcome:
        y, Y = log_of(y), None if Y is None else log_of(Y)
    if options.winsorize:
        if Y is not None:
            # Each output clipped no lower than the incumbent (the best row's max, y's min),
            # so that clipping never makes a row look better than the best one.
            finite = torch.isfinite(y)
            Y = winsorized(Y, floor=float(y[finite].min()) if finite.any() else None)
        y = winsorized(y)
    return y, Y


def winsorized(values: Tensor, floor: float | None = None) -> Tensor:
    """Values clipped at Tukey's upper fence of their finite ones, for ``GPOptions.winsorize``.

    Args:
        values: ``n`` values, or ``n x m`` (each column clipped at its own fence);
            non-finite ones (failures) are kept as they are and take no part in the fence.
        floor: No fence lower than this (a composite's incumbent: the best row's outputs are
            all at or below it and stay as they are).

    Returns:
        The same shape: each finite value ``min(v, q3 + 1.5 (q3 - q1))``, with ``q1`` the
        nearest value at or below the 25th percentile and ``q3`` the nearest at or above the
        75th (Ax's ``_get_tukey_cutoffs``); unclipped where ``q1 == q3`` (and no ``floor``
        lies above them). Only exact equality counts: a tiny spread is a tight fence.

    """
    if values.dim() == 2:
        return torch.stack([winsorized(column, floor) for column in values.T], dim=-1)
    finite = torch.isfinite(values)
    if finite.sum() < 2:
        return values
    kept = values[finite]
    q1 = torch.quantile(kept, 0.25, interpolation="lower")
    q3 = torch.quantile(kept, 0.75, interpolation="higher")
    if q3 == q1 and (floor is None or floor <= q3):
        # No spread to set a fence by (most values equal, a plateau): Tukey's fence would be
        # that value, and clipping at it would flatten every value above it (a plateau at the
        # minimum would leave the GP nothing but one value). Ax clips there; we do not. A
        # composite's floor above the plateau still sets the fence, as with any spread.
        return values
    fence = q3 + 1.5 * (q3 - q1)
    if floor is not None:
        fence = fence.clamp(min=floor)
    return torch.where(finite, values.clamp(max=fence), values)


def log_of(values: Tensor) -> Tensor:
    """``log`` of the finite values (non-finite ones kept), for ``GPOptions.log_outcome``.

    Raises:
        ValueError: for a finite value ``<= 0``.

    """
    finite = torch.isfinite(values)
    if (values[finite] <= 0).any():
        raise ValueError(
            "gp.log_outcome models log f: every finite value of f (of every output, with a "
            "composite) must be > 0, got "
            f"{float(values[finite].min()):g}"
        )
    return torch.where(finite, values.log(), values)
