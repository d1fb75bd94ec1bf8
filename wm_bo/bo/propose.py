"""One infill batch from the data so far: :func:`propose`, composed of the loop's parts.

The parts, each a module with one job, in the order their random draws are made: the outcomes
the GP is fitted to (:mod:`~wm_bo.bo.outcomes`), the failure policy's training data
(:mod:`~wm_bo.bo.failures`), the surrogate (:mod:`~wm_bo.bo.surrogate`), the acquisition
(:mod:`~wm_bo.bo.acquisition`), the failure model, the search region (the box, or a trust
region's box around the best point: :mod:`~wm_bo.bo.trust_region`) and the batch and its
optimiser (:mod:`~wm_bo.bo.batch`). Every draw is seeded from ``(seed, batch)`` alone, so a
batch depends only on the seed and the data before it.
"""

from __future__ import annotations

import math
import time
import warnings
from dataclasses import dataclass

import torch
from botorch.acquisition import AcquisitionFunction
from torch import Tensor

from wm_bo.bo.acquisition import AcquisitionContext, build_acquisition
from wm_bo.bo.batch import believer_batch, maximize_acquisition
from wm_bo.bo.failures import PredictedFeasible, failure_model, training_data
from wm_bo.bo.inputs import MinimizeInputs
from wm_bo.bo.outcomes import model_outcomes
from wm_bo.bo.seeds import derive_seed
from wm_bo.bo.surrogate import FittedGP, GPHyperparameters, fit_gp

# propose's warning points at the caller of minimize: minimize -> _run -> _infill -> propose.
_CALLER_OF_MINIMIZE = 5


@dataclass(frozen=True)
class Proposal:
    """An infill batch and how it was chosen.

    Attributes:
        X: ``n x d`` points, units of the box.
        acq_values: ``n`` values of the acquisition at each point alone (NaN: random).
        fit: The GP that chose them, or None (too few distinct values: random points).
        acq_time_s: Wall time of the acquisition's optimisation, seconds.

    """

    X: Tensor
    acq_values: Tensor
    fit: FittedGP | None
    acq_time_s: float


def propose(
    inputs: MinimizeInputs,
    X: Tensor,
    y: Tensor,
    batch: int,
    n: int,
    gp_start: GPHyperparameters | None = None,
) -> Proposal:
    """Fit the GP to ``X`` (``k x d``), ``y`` (``k``) and pick infill batch ``batch``'s points.

    Args:
        inputs: The run's checked arguments.
        X: The points evaluated before the batch.
        y: Their values (non-finite: failed).
        batch: The batch's number (0 for the first infill batch): it seeds every draw.
        n: Points to propose.
        gp_start: Hyperparameters the GP fit starts from (a warm start), or None.

    Returns:
        The batch.

    """
    seed = derive_seed(inputs.seed, 1, batch)
    region = inputs.trust_region
    length = (
        None
        if region is None or region.is_global(batch)
        else region.length(y, inputs.settings.n_init, inputs.settings.q, X.shape[-1])
    )
    with torch.random.fork_rng():
        torch.manual_seed(seed)
        y_model = model_outcomes(y, inputs.gp)
        train_X, train_y = training_data(X, y_model, inputs.settings.failure_policy)
        if train_y.numel() < 2 or train_y.unique().numel() < 2:
            warnings.warn(
                "fewer than two distinct finite values: proposing random points",
                stacklevel=_CALLER_OF_MINIMIZE,
            )
            return _random_proposal(inputs.box, n, seed)
        fit = fit_gp(train_X, train_y, inputs.box, inputs.gp, seed=seed, start=gp_start)
        context = AcquisitionContext(
            model=fit.model,
            train_X=train_X,
            train_y=train_y,
            best_f=float(y_model[torch.isfinite(y_model)].min()),
            bounds=inputs.box,
            q=inputs.settings.q,
            seed=seed,
        )
        search = inputs.box
        if region is not None and length is not None:
            box = inputs.box
            lengthscales = torch.as_tensor(fit.lengthscales, dtype=box.dtype, device=box.device)
            search = region.box(X, y_model, box, lengthscales, length)
        points, values, seconds = _batch(inputs, context, X, y_model, search, n)
    return Proposal(points.detach(), values, fit, seconds)


def _batch(
    inputs: MinimizeInputs,
    context: AcquisitionContext,
    X: Tensor,
    y: Tensor,
    search: Tensor,
    n: int,
) -> tuple[Tensor, Tensor, float]:
    """``n`` points that maximise the acquisition in ``search``, their values, the time (s).

    A joint batch's acquisition is built before the failure model is fitted (the order of the
    random draws); a believer batch asks for the ``q = 1`` acquisition of each point, the last
    short batch too.
    """
    settings = inputs.settings
    joint = (
        None
        if inputs.believer
        else build_acquisition(settings.acquisition, context, dict(settings.acquisition_options))
    )
    feasible = failure_model(X, y, inputs.box, inputs.gp, settings.failure_policy, context.seed)

    def acquisition(
        ctx: AcquisitionContext, built: AcquisitionFunction | None = None
    ) -> AcquisitionFunction:
        options = dict(settings.acquisition_options)
        acq = built if built is not None else build_acquisition(settings.acquisition, ctx, options)
        return acq if feasible is None else PredictedFeasible(acq, feasible)

    def maximize(acq: AcquisitionFunction, k: int, seed: int) -> Tensor:
        return maximize_acquisition(
            acq, search, k, optimizer=settings.optimizer, ga=inputs.ga, seed=seed
        )

    start = time.perf_counter()
    if joint is None:
        points, values = believer_batch(
            acquisition, lambda acq, seed: maximize(acq, 1, seed), context, n
        )
        return points, values, time.perf_counter() - start
    acq = acquisition(context, joint)
    points = maximize(acq, n, context.seed)
    seconds = time.perf_counter() - start
    with torch.no_grad():
        values = acq(points.unsqueeze(-2)).reshape(-1)
    return points, values, seconds


def _random_proposal(bounds: Tensor, n: int, seed: int) -> Proposal:
    """``n`` seeded uniform points in ``bounds``: the batch when no GP can be fitted."""
    generator = torch.Generator().manual_seed(seed)
    unit = torch.rand(n, bounds.shape[-1], generator=generator, dtype=bounds.dtype)
    return Proposal(
        bounds[0] + (bounds[1] - bounds[0]) * unit.to(bounds.device),
        torch.full((n,), math.nan, dtype=bounds.dtype, device=bounds.device),
        None,
        0.0,
    )
