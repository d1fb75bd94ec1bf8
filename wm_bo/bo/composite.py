"""Composite objectives: the objective is the max of ``m`` modelled outputs, a GP per output.

Astudillo and Frazier, "Bayesian Optimization of Composite Functions" (ICML 2019); the loop's
docstring, "Composite objectives".
"""

from __future__ import annotations

import math
from dataclasses import replace

import torch
from botorch.models import ModelListGP
from torch import Tensor

from wm_bo.bo.failures import FailurePolicy, training_data
from wm_bo.bo.surrogate import FittedGP, GPOptions, fit_gp


def composite_value(Y: Tensor) -> Tensor:
    """The objective of ``n x m`` outputs: their max per row, non-finite if any output is."""
    y = Y.amax(dim=-1)
    return torch.where(torch.isfinite(Y).all(dim=-1), y, torch.full_like(y, math.nan))


def fit_outputs(
    X: Tensor,
    y: Tensor,
    Y: Tensor,
    bounds: Tensor,
    options: GPOptions,
    policy: FailurePolicy,
    seed: int,
) -> tuple[FittedGP, ModelListGP]:
    """A GP per output of a composite, each on the points the failure policy keeps.

    Args:
        X: ``n x d`` points.
        y: ``n`` objective values (the max of each row of ``Y``; non-finite: failed).
        Y: ``n x m`` outputs.
        bounds: ``2 x d`` box.
        options: The GP options of every output's fit.
        policy: The failure policy.
        seed: The fits' seed.

    Returns:
        The GP of the output that is the max at the best point (what the records carry and
        the trust region's shape follows), ok only if every output's fit is, its fit time the
        sum of all fits; and the list of all.

    """
    fits = []
    for k in range(Y.shape[-1]):
        train_X, train_yk = training_data(X, Y[:, k], policy)
        fits.append(fit_gp(train_X, train_yk, bounds, options, seed=seed))
    finite = torch.where(torch.isfinite(y), y, torch.full_like(y, math.inf))
    active = int(torch.argmax(Y[int(torch.argmin(finite))]))
    fit = replace(
        fits[active], ok=all(f.ok for f in fits), fit_time_s=sum(f.fit_time_s for f in fits)
    )
    return fit, ModelListGP(*(f.model for f in fits))
