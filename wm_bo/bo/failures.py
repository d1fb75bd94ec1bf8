"""What the GP learns from a failed evaluation (``wm_bo.bo.loop``'s docstring, "Failed").

``failure_policy="worst"`` shows the GP a failed point at the worst finite value seen so far;
``"exclude"`` leaves it out, and a second GP of the failure labels (+1 failed, −1 succeeded)
then masks the acquisition wherever it predicts a failure more likely than not (MATLAB
``bayesopt``'s error model, used as a hard constraint so that it works for acquisitions of
any sign).
"""

from __future__ import annotations

from dataclasses import replace
from typing import Literal

import torch
from botorch.acquisition import AcquisitionFunction
from torch import Tensor

from wm_bo.bo.fast_posterior import CachedMoments
from wm_bo.bo.surrogate import GPOptions, fit_gp

FailurePolicy = Literal["worst", "exclude"]
"""What the GP sees of a failed evaluation (the module's docstring)."""

INFEASIBLE_VALUE = -1e12
"""The acquisition where a failure is predicted: below any real value, and finite because
``optimize_acqf`` cannot start from -inf."""


def training_data(X: Tensor, y: Tensor, policy: FailurePolicy = "worst") -> tuple[Tensor, Tensor]:
    """Apply the failed-evaluation policy to the data the GP is fitted to.

    Args:
        X: ``n x d`` evaluated points.
        y: ``n`` values, non-finite where an evaluation failed.
        policy: ``"worst"``: replace non-finite values by the largest finite one;
            ``"exclude"``: drop those points.

    Returns:
        ``m x d`` points and ``m`` finite values (``m = 0`` if no value is finite).

    """
    finite = torch.isfinite(y)
    if policy == "exclude" or not finite.any():
        return X[finite], y[finite]
    if policy == "worst":
        return X, torch.where(finite, y, y[finite].max())
    raise ValueError(f"failure_policy must be 'worst' or 'exclude', got {policy!r}")


def failure_model(
    X: Tensor, y: Tensor, bounds: Tensor, options: GPOptions, policy: FailurePolicy, seed: int
) -> CachedMoments | None:
    """The GP of the failure labels of ``X`` (``n x d``, values ``y``), or None.

    None unless ``policy`` is ``"exclude"`` and some value is non-finite: with ``"worst"``
    the objective's GP already sees the failures.
    """
    failed = ~torch.isfinite(y)
    if policy != "exclude" or not failed.any():
        return None
    labels = failed.to(X.dtype) * 2 - 1
    # A plain GP of the +-1 labels whatever the objective's GP is: no log (the labels are
    # not positive), no clip.
    plain = replace(options, log_outcome=False, winsorize=False)
    return CachedMoments(fit_gp(X, labels, bounds, plain, seed=seed).model)


class PredictedFeasible(AcquisitionFunction):
    """An acquisition set to :data:`INFEASIBLE_VALUE` where a failure GP predicts failure.

    Args:
        base: The acquisition.
        failure: The failure labels' GP (:func:`failure_model`).

    """

    def __init__(self, base: AcquisitionFunction, failure: CachedMoments):
        super().__init__(base.model)
        self.base = base
        self.failure_model = failure

    # BoTorch declares X_pending a plain attribute; here it is the wrapped acquisition's.
    @property
    def X_pending(self) -> Tensor | None:  # type: ignore[override]  # noqa: D102
        return getattr(self.base, "X_pending", None)

    def set_X_pending(self, X_pending: Tensor | None = None) -> None:  # noqa: D102
        self.base.set_X_pending(X_pending)

    def forward(self, X: Tensor) -> Tensor:  # noqa: D102 - ``b x q x d`` -> ``b``
        label, _ = self.failure_model.moments(X)  # b x q x 1, > 0: failure more likely
        return self.base(X).masked_fill((label > 0).flatten(-2).any(-1), INFEASIBLE_VALUE)
