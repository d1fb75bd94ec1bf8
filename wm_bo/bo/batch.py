"""An infill batch from an acquisition: its optimiser, and the Kriging believer.

:func:`maximize_acquisition` runs the acquisition optimiser the settings name (our GA,
BoTorch's ``optimize_acqf`` or a callable); :func:`believer_batch` builds a batch one
``q = 1`` point at a time (``wm_bo.bo.loop``'s docstring, "Batches").
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from botorch.acquisition import AcquisitionFunction
from botorch.optim import optimize_acqf
from torch import Tensor

from wm_bo.bo.acquisition import AcquisitionContext
from wm_bo.bo.ga import GAOptions, optimize_acqf_ga
from wm_bo.bo.seeds import derive_seed
from wm_bo.bo.settings import Optimizer


def maximize_acquisition(
    acq: AcquisitionFunction,
    bounds: Tensor,
    n: int,
    *,
    optimizer: Optimizer,
    ga: GAOptions,
    seed: int,
) -> Tensor:
    """``n x d`` points in ``bounds`` (``2 x d``) that maximise ``acq`` jointly.

    Args:
        acq: The acquisition.
        bounds: The search box.
        n: Points.
        optimizer: ``"ga"`` (ours, with ``ga``), ``"lbfgsb"`` (``optimize_acqf``, 20 restarts
            from 1024 raw samples) or a callable ``(acq, bounds, n, *, seed)``.
        ga: The GA's options.
        seed: The optimiser's seed (the GA's and a callable's).

    """
    if optimizer == "ga":
        X, _ = optimize_acqf_ga(acq, bounds, n, options=ga, seed=seed)
        return X
    if optimizer == "lbfgsb":
        X, _ = optimize_acqf(acq, bounds, n, num_restarts=20, raw_samples=1024, sequential=n > 1)
        return X
    if isinstance(optimizer, str):
        raise ValueError(f"optimizer must be 'ga', 'lbfgsb' or a callable, got {optimizer!r}")
    X, _ = optimizer(acq, bounds, n, seed=seed)
    X = torch.as_tensor(X, dtype=bounds.dtype, device=bounds.device)
    return X.reshape(n, -1).clamp(bounds[0], bounds[1])


def believer_batch(
    acquisition: Callable[[AcquisitionContext], AcquisitionFunction],
    maximize: Callable[[AcquisitionFunction, int], Tensor],
    context: AcquisitionContext,
    n: int,
) -> tuple[Tensor, Tensor]:
    """A Kriging-believer batch: ``n x d`` points and each one's acquisition value.

    Point ``j`` maximises the ``q = 1`` acquisition of the GP conditioned on points
    ``0 .. j-1`` at their posterior means (``condition_on_observations``: the hyperparameters
    stay, the variance there falls to the noise), with ``best_f`` lowered to a believed mean
    below it. Point 0 is the one a ``q = 1`` batch would pick (same data, same seed).

    Args:
        acquisition: Builds the ``q = 1`` acquisition of a context.
        maximize: ``maximize(acq, seed)``: one point that maximises ``acq`` (``1 x d``).
        context: The batch's context (its model, data and seed).
        n: Points.

    """
    model, train_X, train_y, best_f = (
        context.model,
        context.train_X,
        context.train_y,
        context.best_f,
    )
    points, values = [], []
    for j in range(n):
        seed = context.seed if j == 0 else derive_seed(context.seed, j)
        ctx = AcquisitionContext(model, train_X, train_y, best_f, context.bounds, 1, seed)
        acq = acquisition(ctx)
        x = maximize(acq, seed)
        with torch.no_grad():
            values.append(acq(x.unsqueeze(-2)).reshape(()))
            mean = model.posterior(x).mean.reshape(1, 1)  # type: ignore[attr-defined]
        points.append(x)
        if j + 1 < n:
            model = model.condition_on_observations(x, mean)
            train_X = torch.cat([train_X, x])
            train_y = torch.cat([train_y, mean.reshape(1)])
            best_f = min(best_f, float(mean))
    return torch.cat(points), torch.stack(values)
