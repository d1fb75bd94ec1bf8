"""TuRBO-1's trust region: the search region of an infill batch, a box around the incumbent."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor


@dataclass(frozen=True)
class TrustRegion:
    """TuRBO-1's trust region: the acquisition is maximised in a box around the best point.

    From Eriksson et al., "Scalable Global Optimization via Local Bayesian Optimization"
    (NeurIPS 2019), as BoTorch's TuRBO tutorial writes it: a box centred at the incumbent, of
    side ``length`` in the unit cube shared out by the GP's ARD lengthscales (their geometric
    mean is 1), doubled after ``success_tolerance`` improving batches in a row, halved after
    ``failure_tolerance`` batches without one, and reset to ``length_init`` once below
    ``length_min`` (the data are kept; TuRBO's restart draws a new design instead). The GP is
    still fitted to all the data. The length is a function of the values so far alone
    (:meth:`length`), so a resumed run finds the same box. With ``global_every``, every
    ``global_every``-th infill batch is maximised over the whole box instead (not TuRBO's: a
    way out of the incumbent's basin); its result counts towards the length like any other.

    Attributes:
        length_init: Side length after the initial design (unit cube).
        length_min: Below this the length is reset.
        length_max: Upper limit of the length.
        success_tolerance: Improving batches in a row that double the length.
        failure_tolerance: Batches in a row without improvement that halve it; None:
            ``ceil(max(4 / q, d / q))``, the tutorial's.
        global_every: Maximise every ``global_every``-th infill batch (the 1st is batch 1)
            over the whole box; None: never.

    """

    length_init: float = 0.8
    length_min: float = 0.5**7
    length_max: float = 1.6
    success_tolerance: int = 3
    failure_tolerance: int | None = None
    global_every: int | None = None

    def __post_init__(self) -> None:
        if not 0 < self.length_min <= self.length_init <= self.length_max:
            raise ValueError("trust region lengths must satisfy 0 < min <= init <= max")
        if self.success_tolerance < 1 or (
            self.failure_tolerance is not None and self.failure_tolerance < 1
        ):
            raise ValueError("trust region tolerances must be >= 1")
        if self.global_every is not None and self.global_every < 2:
            raise ValueError("trust region global_every must be >= 2 (or None)")

    def is_global(self, batch: int) -> bool:
        """Whether infill batch ``batch`` (0-based) searches the whole box."""
        return self.global_every is not None and (batch + 1) % self.global_every == 0

    def length(self, y: Tensor, n_init: int, q: int, d: int) -> float:
        """The side length for the next batch, replayed over the batches after ``n_init``.

        Args:
            y: Every value so far (non-finite for failures), in order.
            n_init: Where the infill batches start.
            q: Points per batch.
            d: Dimension.

        """
        failure_tolerance = self.failure_tolerance or math.ceil(max(4.0 / q, d / q))
        length, successes, failures = self.length_init, 0, 0
        finite = torch.where(torch.isfinite(y), y, torch.full_like(y, math.inf))
        best = float(finite[:n_init].min()) if n_init > 0 else math.inf
        for start in range(n_init, y.numel(), q):
            batch = float(finite[start : start + q].min())
            # (inf - inf is NaN: the first finite batch after only failures is a success.)
            first_finite = math.isinf(best) and math.isfinite(batch)
            if first_finite or batch < best - 1e-3 * abs(best):
                successes, failures = successes + 1, 0
            else:
                successes, failures = 0, failures + 1
            best = min(best, batch)
            if successes == self.success_tolerance:
                length, successes = min(2.0 * length, self.length_max), 0
            elif failures == failure_tolerance:
                length, failures = length / 2.0, 0
            if length < self.length_min:
                length = self.length_init
        return length

    def box(
        self, X: Tensor, y: Tensor, bounds: Tensor, lengthscales: Tensor, length: float
    ) -> Tensor:
        """``2 x d`` box of side ``length`` (unit cube) around the best point, clipped.

        Args:
            X: ``n x d`` points (units of ``bounds``).
            y: ``n`` values; the best finite one is the centre.
            bounds: ``2 x d`` search box.
            lengthscales: ``d`` ARD lengthscales of the GP (unit cube).
            length: The side length.

        """
        lower, width = bounds[0], bounds[1] - bounds[0]
        finite = torch.where(torch.isfinite(y), y, torch.full_like(y, math.inf))
        centre = (X[int(torch.argmin(finite))] - lower) / width
        weights = lengthscales / lengthscales.mean()
        weights = weights / weights.prod().pow(1.0 / weights.numel())
        unit = torch.stack(
            [
                (centre - weights * length / 2).clamp(0, 1),
                (centre + weights * length / 2).clamp(0, 1),
            ]
        )
        return lower + width * unit


def as_trust_region(value: TrustRegion | Mapping[str, Any] | bool | None) -> TrustRegion | None:
    """``True``: the defaults; a mapping: its fields; ``False`` or None: no trust region."""
    if value is True:
        return TrustRegion()
    if isinstance(value, Mapping):
        return TrustRegion(**value)
    return value or None
