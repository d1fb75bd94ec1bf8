"""The BO loop: ``minimize(f, bounds, ...)``, paper Fig 2 (LHS, fit GP, acquisition, GA).

Reproducibility: every random choice of infill batch ``j`` (GA, MC samples, GP-fit restarts,
L-BFGS starts) is seeded from ``(seed, j)`` alone, and the GP fit starts either from its
initial hyperparameters or (``GPOptions.warm_start``, the default with a prior) from the
hyperparameters recorded with the previous batch, exactly the floats its records carry. A
batch therefore depends only on the seed and the records before it, so a run resumed from its
first ``k`` records (points, values and hyperparameters: ``X_init``, ``y_init``,
``hyperparameters_init``) reproduces the rest exactly.

Failed evaluations: ``f`` returns a non-finite value (NaN or ±inf) for a point it could not
evaluate. Such a point stays in the result (``y`` NaN-or-inf, ``best_so_far`` ignores it).
With ``failure_policy="worst"`` (default) the GP sees it with the worst finite value observed
so far, which steers the search away from regions that fail. ``"exclude"`` leaves it out of
the objective's GP, which then learns nothing from it; so that the acquisition does not
propose the failing region again and again, a second GP (same options) is fitted to failure
labels (+1 failed, −1 succeeded) on all points, and the acquisition is set to
``INFEASIBLE_VALUE`` (−1e12) wherever that GP's mean is above 0, i.e. where a failure is
predicted more likely than not (MATLAB ``bayesopt``'s error model, used as a hard constraint
so that it works for acquisitions of any sign).

Batches (``q > 1``): ``batch_strategy="mc"`` (default) asks the acquisition for ``q`` points
jointly, BoTorch's way: a Monte-Carlo acquisition (``qEI``, ``qLogEI``, …; ``"ei"`` becomes
``qEI``) maximised greedily point by point with the points before as pending.
``"believer"`` is the Kriging believer (Ginsbourger, Le Riche and Carraro, "Kriging is
well-suited to parallelize optimization", 2010): each point maximises the ``q = 1``
acquisition (analytic EI for ``"ei"``) of the GP conditioned on the points before it at their
predicted mean, with the hyperparameters kept; cheaper per point than a Monte-Carlo batch, so a
batch spends less time in BO overhead while the workers wait (``experiments/bench_parallel.py``).

Composite objectives (``composite=True``): ``f`` returns ``n x m`` outputs and the
objective is the largest of them (a maximum over parts, as a peak over time windows is).
Astudillo and Frazier, "Bayesian Optimization of Composite Functions" (ICML 2019): a GP per
output, each smooth where the max has a kink (where two parts are equal, and one GP of the
max rounds the kink off), and a Monte-Carlo acquisition of the max of their samples. The fits
start cold each batch (no warm start), so a resumed run
needs only the points and their outputs (``y_init`` ``k x m``); the records carry the
hyperparameters of the output that is the max at the best point, and the trust region is
shaped by its lengthscales.

Structure: :func:`minimize` checks its arguments once (:class:`MinimizeInputs`), then runs the
loop (``_run``): the given points and the initial design (``_start``), then one infill batch
at a time (``_infill``: propose, evaluate, record), each evaluation appended by a
``_Recorder`` that also calls the callback. A proposal (``_propose``) composes the parts, each
a module with one job: the outcomes the GP sees (:mod:`wm_bo.bo.outcomes`), the failure policy
and failure model (:mod:`wm_bo.bo.failures`), the surrogate (:mod:`wm_bo.bo.surrogate`, one GP
per output with :mod:`wm_bo.bo.composite`), the acquisition (:mod:`wm_bo.bo.acquisition`), the
search region (:mod:`wm_bo.bo.trust_region`) and the batch and its optimiser
(:mod:`wm_bo.bo.batch`).
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal, get_args

import torch
from botorch.acquisition import AcquisitionFunction
from botorch.models.model import Model
from torch import Tensor

from wm_bo.bo.acquisition import (
    AcquisitionContext,
    AcquisitionFactory,
    acquisition_misfit,
    build_acquisition,
    composite_acquisitions,
)
from wm_bo.bo.batch import believer_batch, maximize_acquisition
from wm_bo.bo.composite import composite_value, fit_outputs
from wm_bo.bo.failures import PredictedFeasible, failure_model, training_data
from wm_bo.bo.ga import GAOptions
from wm_bo.bo.initial import latin_hypercube
from wm_bo.bo.outcomes import log_of, model_outcomes
from wm_bo.bo.seeds import derive_seed
from wm_bo.bo.settings import (
    RENAMED,
    BatchStrategy,
    BOSettings,
    FailurePolicy,
    Optimizer,
    OptimizerName,
)
from wm_bo.bo.surrogate import FittedGP, GPHyperparameters, GPOptions, fit_gp
from wm_bo.bo.trust_region import TrustRegion

Phase = Literal["given", "initial", "infill"]
Callback = Callable[["EvaluationRecord"], bool | None]

INFEASIBLE_VALUE = -1e12
"""Acquisition value where ``failure_policy="exclude"`` predicts failure: below any real
acquisition value, but finite, since BoTorch's ``optimize_acqf`` cannot pick starting points
among non-finite values."""


@dataclass(frozen=True)
class EvaluationRecord:
    """One evaluation of the objective and how its point was chosen.

    Times and GP hyperparameters belong to the batch that proposed the point and are repeated
    on each of its records. Hyperparameters are in model units: lengthscales of the unit cube
    the box is normalised to, outputscale and noise variance of the standardised outputs.

    Attributes:
        index: Position in ``BOResult.X`` (0-based).
        iteration: 0 for the initial design (and given points), ``j + 1`` for infill batch j.
        phase: ``"given"`` (passed in with its value), ``"initial"`` (LHS or ``X_init``
            without values) or ``"infill"``.
        x: ``d`` point, units of the box.
        y: Objective value; non-finite for a failed evaluation.
        best_so_far: Lowest finite value up to and including this record (NaN if none).
        acquisition: Name of the acquisition that proposed the point (infill only).
        acq_value: That acquisition at ``x`` alone, as maximised (BoTorch convention: −LB
            for ``"lb"``, EI for ``"ei"``, log EI for ``"logei"``); NaN if not infill.
        lengthscales: ``d`` ARD lengthscales of the GP, or None if no GP chose the point
            (initial points; given points without ``hyperparameters_init``).
        outputscale: GP kernel variance (NaN where ``lengthscales`` is None).
        noise: GP noise variance (NaN where ``lengthscales`` is None).
        fit_ok: False if the GP fit (with a composite, any output's) fell back to default
            hyperparameters; None if not infill or if no GP could be fitted (too few finite
            values: a random point).
        fit_time_s: GP fit wall time, seconds.
        acq_time_s: Acquisition optimisation wall time, seconds.
        eval_time_s: Wall time of the ``f`` call that evaluated the point's batch, seconds.
        outputs: With ``composite``, the ``m`` outputs ``f`` returned (``y`` is their max);
            None otherwise.

    """

    index: int
    iteration: int
    phase: Phase
    x: Tensor
    y: float
    best_so_far: float
    acquisition: str | None = None
    acq_value: float = math.nan
    lengthscales: tuple[float, ...] | None = None
    outputscale: float = math.nan
    noise: float = math.nan
    fit_ok: bool | None = None
    fit_time_s: float = 0.0
    acq_time_s: float = 0.0
    eval_time_s: float = 0.0
    outputs: tuple[float, ...] | None = None


@dataclass
class BOResult:
    """Outcome of :func:`minimize`.

    Attributes:
        X: ``n x d`` evaluated points, in order.
        y: ``n`` objective values (non-finite where an evaluation failed).
        history: One record per evaluation.
        Y: With ``composite``, ``n x m`` outputs (``y`` is their max per row); else None.

    """

    X: Tensor
    y: Tensor
    history: list[EvaluationRecord] = field(default_factory=list)
    Y: Tensor | None = None

    @property
    def best_index(self) -> int | None:
        """Index of the lowest finite value, or None if every evaluation failed."""
        finite = torch.isfinite(self.y)
        if not finite.any():
            return None
        return int(torch.where(finite, self.y, math.inf).argmin())

    @property
    def best_x(self) -> Tensor | None:
        """``d`` point of the lowest finite value."""
        i = self.best_index
        return None if i is None else self.X[i]

    @property
    def best_y(self) -> float:
        """Lowest finite value (NaN if every evaluation failed)."""
        i = self.best_index
        return math.nan if i is None else float(self.y[i])


def recorded_hyperparameters(record: EvaluationRecord) -> GPHyperparameters | None:
    """The GP hyperparameters a record carries (None if its point was not chosen by a GP)."""
    if record.lengthscales is None:
        return None
    return GPHyperparameters(tuple(record.lengthscales), record.outputscale, record.noise)


def _warm_start(history: list[EvaluationRecord], end: int) -> GPHyperparameters | None:
    """Hyperparameters of the last fitted batch among the first ``end`` records."""
    for record in reversed(history[:end]):
        hyper = recorded_hyperparameters(record)
        if hyper is not None:
            return hyper
    return None


def _evaluate(
    f: Callable[[Tensor], Any], X: Tensor, dtype: torch.dtype, composite: bool = False
) -> tuple[Tensor, Tensor | None, float]:
    """``f`` at ``X`` (float64), called in ``dtype``; values as ``dtype`` holds them, float64.

    Returns the ``n`` values, with ``composite`` also the ``n x m`` outputs they are the max
    of (else None), and the call's wall time.
    """
    start = time.perf_counter()
    values = f(X.to(dtype=dtype, copy=True))
    seconds = time.perf_counter() - start
    out = torch.as_tensor(values, dtype=X.dtype, device=X.device).detach()
    n = X.shape[0]
    if not composite:
        y = out.reshape(-1)
        if y.numel() != n:
            raise ValueError(f"f returned {y.numel()} values for {n} points")
        return y.to(dtype).to(X.dtype), None, seconds
    if out.ndim != 2 or out.shape[0] != n or out.shape[1] < 1:
        raise ValueError(
            f"with composite=True, f must return {n} x m outputs, got {tuple(out.shape)}"
        )
    Y = out.to(dtype).to(X.dtype)
    return composite_value(Y), Y, seconds


def _options(cls: type, options: Any) -> Any:
    if options is None or isinstance(options, cls):
        return options or cls()
    if isinstance(options, Mapping):
        return cls.from_mapping(options) if hasattr(cls, "from_mapping") else cls(**options)
    raise TypeError(f"expected {cls.__name__}, a mapping or None, got {type(options).__name__}")


def _held(t: Tensor, dtype: torch.dtype) -> Tensor:
    """Float64 values as ``dtype`` holds them (no change for float64)."""
    return t.to(dtype).to(torch.float64)


@dataclass(frozen=True)
class MinimizeInputs:
    """The arguments of :func:`minimize`, checked, with the forms the loop uses.

    Modelled on BoTorch's ``OptimizeAcqfInputs``: the fields are :func:`minimize`'s
    arguments as given (see there), checked on construction, so that the loop checks
    nothing; the properties are their converted forms.

    Raises:
        ValueError: On construction, if the bounds are not a ``2 x d`` box with upper >
            lower, a count or the seed is out of range, ``X_init`` leaves the box,
            ``y_init`` or ``hyperparameters_init`` do not have one entry per row of
            ``X_init``, ``hyperparameters_init`` comes without ``y_init``, or
            ``failure_policy``, ``optimizer`` or ``batch_strategy`` is not known, a
            one-point acquisition (``"ts"``) is asked for Monte-Carlo batches of q > 1, or
            ``composite`` is not known, comes with the believer or with a built-in
            acquisition that has no Monte-Carlo form, or ``y_init`` is not ``k x m`` with it,
            or ``y_init`` holds a finite value <= 0 with ``GPOptions.log_outcome``.
        TypeError: On construction, if the GA or GP options are neither options, a mapping
            nor None.

    """

    f: Callable[[Tensor], Any]
    bounds: Tensor
    settings: BOSettings
    seed: int = 0
    callback: Callback | None = None
    X_init: Tensor | None = None
    y_init: Tensor | None = None
    hyperparameters_init: Sequence[GPHyperparameters | None] | None = None

    def __post_init__(self) -> None:
        box = self.box
        if box.ndim != 2 or box.shape[0] != 2 or not (box[1] > box[0]).all():
            raise ValueError("bounds must be a 2 x d tensor with upper > lower in every column")
        if self.settings.initial_design not in ("lhs", "centre"):
            raise ValueError(
                f"initial_design must be 'lhs' or 'centre', got {self.settings.initial_design!r}"
            )
        if self.n_init < 0 or self.n_iter < 0 or self.q < 1 or self.seed < 0:
            raise ValueError("n_init and n_iter must be >= 0, q >= 1 and seed >= 0")
        if self.failure_policy not in get_args(FailurePolicy):
            raise ValueError(
                f"failure_policy must be 'worst' or 'exclude', got {self.failure_policy!r}"
            )
        if self.batch_strategy not in get_args(BatchStrategy):
            raise ValueError(
                f"batch_strategy must be 'mc' or 'believer', got {self.batch_strategy!r}"
            )
        self._check_composite()
        misfit = acquisition_misfit(
            self.acquisition,
            q=self.q,
            believer=self.batch_strategy == "believer",
            composite=self.composite,
        )
        if misfit == "joint_batch":
            raise ValueError(
                f"acquisition {self.acquisition!r} takes one point at a time; for q > 1 use "
                "batch_strategy='believer'"
            )
        if misfit == "composite":
            raise ValueError(
                f"acquisition {self.acquisition!r} has no Monte-Carlo form for composite=True; "
                f"allowed: {', '.join(composite_acquisitions())} or a factory"
            )
        if not (callable(self.optimizer) or self.optimizer in get_args(OptimizerName)):
            raise ValueError(
                f"optimizer must be 'ga', 'lbfgsb' or a callable, got {self.optimizer!r}"
            )
        _ = self.ga, self.gp  # converted now, so that bad options fail here
        X = self.X_given
        if X is None:
            return
        if ((X < box[0]) | (X > box[1])).any():
            raise ValueError("X_init has points outside bounds")
        if self.y_init is None:
            if self.hyperparameters_init is not None:
                raise ValueError("hyperparameters_init needs y_init (evaluated points)")
            return
        if self.composite and (
            self.Y_given is None or self.Y_given.ndim != 2 or self.Y_given.shape[0] != X.shape[0]
        ):
            raise ValueError("with composite, y_init must be k x m: the outputs of X_init's rows")
        if self.y_given is None or self.y_given.numel() != X.shape[0]:
            raise ValueError("y_init must have one value per row of X_init")
        if len(self.hyper_given) != X.shape[0]:
            raise ValueError("hyperparameters_init must have one entry per row of X_init")
        given = self.Y_given if self.composite else self.y_given
        if self.gp.log_outcome and given is not None:
            log_of(given)  # raises for a value <= 0 now, before anything is evaluated

    def _check_composite(self) -> None:
        if not isinstance(self.settings.composite, bool):
            raise ValueError(f"composite must be True or False, got {self.settings.composite!r}")
        if self.settings.composite and self.batch_strategy == "believer":
            raise ValueError("composite=True takes batch_strategy='mc' (the believer is one GP's)")

    @cached_property
    def dtype(self) -> torch.dtype:
        """Dtype of the points ``f`` gets and of the result: the bounds', float64 if integer."""
        given = torch.as_tensor(self.bounds)
        return given.dtype if given.is_floating_point() else torch.float64

    @cached_property
    def box(self) -> Tensor:
        """``2 x d`` bounds in float64, on their device (the GP's and the GA's box)."""
        return torch.as_tensor(self.bounds).to(torch.float64)

    @cached_property
    def ga(self) -> GAOptions:
        """The GA options as ``GAOptions``."""
        return _options(GAOptions, self.settings.ga)

    @cached_property
    def gp(self) -> GPOptions:
        """The GP options as ``GPOptions``."""
        return _options(GPOptions, self.settings.gp)

    @property
    def n_init(self) -> int:  # noqa: D102 - the settings' fields, as the loop reads them
        return self.settings.n_init

    @property
    def n_iter(self) -> int:  # noqa: D102
        return self.settings.n_iter

    @property
    def acquisition(self) -> str | AcquisitionFactory:  # noqa: D102
        return self.settings.acquisition

    @property
    def acquisition_options(self) -> dict[str, Any]:  # noqa: D102
        return dict(self.settings.acquisition_options)

    @property
    def q(self) -> int:  # noqa: D102
        return self.settings.q

    @property
    def failure_policy(self) -> FailurePolicy:  # noqa: D102
        return self.settings.failure_policy

    @property
    def optimizer(self) -> Optimizer:  # noqa: D102
        return self.settings.optimizer

    @property
    def batch_strategy(self) -> BatchStrategy:  # noqa: D102
        return self.settings.batch_strategy

    @cached_property
    def trust_region(self) -> TrustRegion | None:
        """The search region's trust region, or None for the whole box."""
        return self.settings.region

    @property
    def composite(self) -> bool:
        """Whether ``f`` returns outputs whose max is the objective."""
        return self.settings.composite

    @cached_property
    def acq_name(self) -> str:
        """The name the history records for the acquisition."""
        acq = self.acquisition
        return acq if isinstance(acq, str) else getattr(acq, "__name__", type(acq).__name__)

    @cached_property
    def X_given(self) -> Tensor | None:
        """``k x d`` float64 ``X_init`` as ``dtype`` holds it, on the box's device."""
        if self.X_init is None:
            if self.settings.initial_design != "centre" or self.n_init == 0:
                return None
            return _held(self.box.mean(dim=0, keepdim=True), self.dtype)  # evaluated first
        X = torch.as_tensor(self.X_init, dtype=torch.float64, device=self.box.device)
        return _held(X.reshape(-1, self.box.shape[-1]), self.dtype)

    @cached_property
    def Y_given(self) -> Tensor | None:
        """With ``composite``, ``k x m`` float64 ``y_init`` as ``dtype`` holds it; else None."""
        if self.X_init is None or self.y_init is None or not self.composite:
            return None
        Y = torch.as_tensor(self.y_init, dtype=torch.float64, device=self.box.device)
        return _held(Y, self.dtype)

    @cached_property
    def y_given(self) -> Tensor | None:
        """``k`` float64 ``y_init`` as ``dtype`` holds it; None: ``X_init`` is evaluated.

        With ``composite``, the max of each row of :attr:`Y_given`.
        """
        if self.X_init is None or self.y_init is None:
            return None
        if self.composite:
            Y = self.Y_given
            return None if Y is None or Y.ndim != 2 else composite_value(Y)
        y = torch.as_tensor(self.y_init, dtype=torch.float64, device=self.box.device)
        return _held(y.reshape(-1), self.dtype)

    @cached_property
    def hyper_given(self) -> list[GPHyperparameters | None]:
        """Per given point its recorded hyperparameters (all None if none were given)."""
        if self.hyperparameters_init is not None:
            return list(self.hyperparameters_init)
        return [None] * (0 if self.X_given is None else self.X_given.shape[0])


class _Recorder:
    """The run so far: appends each evaluation as a record, calls the callback, holds a stop.

    Points and values are kept in float64 as the result's dtype holds them; the result is
    converted to that dtype once, at the end.
    """

    def __init__(self, bounds: Tensor, dtype: torch.dtype, callback: Callback | None):
        self.run = BOResult(X=bounds.new_zeros(0, bounds.shape[-1]), y=bounds.new_zeros(0))
        self.dtype = dtype
        self.callback = callback
        self.stop = False

    @property
    def count(self) -> int:
        """Number of evaluations recorded."""
        return self.run.X.shape[0]

    def record(
        self,
        X: Tensor,
        y: Tensor,
        phase: Phase,
        iteration: int,
        Y: Tensor | None = None,
        **fields: Any,
    ) -> None:
        """Append ``X`` (``m x d``) and ``y`` (``m``) as ``m`` records.

        Args:
            X: The evaluated points.
            y: Their values.
            phase: The records' phase.
            iteration: The records' iteration.
            Y: With a composite objective, the points' ``m x p`` outputs.
            **fields: Other ``EvaluationRecord`` fields; a list gives one value per point,
                anything else is the same on every record.

        """
        run = self.run
        if Y is not None and run.Y is not None and Y.shape[-1] != run.Y.shape[-1]:
            raise ValueError(
                f"with composite, every evaluation must give the same number of outputs: "
                f"{run.Y.shape[-1]} so far (y_init included), {Y.shape[-1]} now"
            )
        for i in range(X.shape[0]):
            run.X = torch.cat([run.X, X[i : i + 1]])
            run.y = torch.cat([run.y, y[i : i + 1]])
            if Y is not None:
                run.Y = Y[i : i + 1] if run.Y is None else torch.cat([run.Y, Y[i : i + 1]])
            rec = EvaluationRecord(
                index=run.X.shape[0] - 1,
                iteration=iteration,
                phase=phase,
                x=X[i].to(self.dtype),
                y=float(y[i]),
                best_so_far=run.best_y,
                outputs=None if Y is None else tuple(Y[i].tolist()),
                **{k: v[i] if isinstance(v, list) else v for k, v in fields.items()},
            )
            run.history.append(rec)
            if self.callback is not None:
                try:
                    self.stop = self.callback(rec) is False or self.stop
                except StopIteration:
                    self.stop = True

    def result(self) -> BOResult:
        """The run in the result's dtype."""
        run = self.run
        Y = None if run.Y is None else run.Y.to(self.dtype)
        return BOResult(X=run.X.to(self.dtype), y=run.y.to(self.dtype), history=run.history, Y=Y)


@dataclass(frozen=True)
class _Proposal:
    X: Tensor
    acq_values: Tensor
    fit: FittedGP | None
    acq_time_s: float


# _propose's warning points at the caller of minimize: minimize -> _run -> _infill -> _propose.
_CALLER_OF_MINIMIZE = 5


def _propose(
    inputs: MinimizeInputs,
    X: Tensor,
    y: Tensor,
    n: int,
    iteration_seed: int,
    gp_start: GPHyperparameters | None,
    region_length: float | None = None,
    Y: Tensor | None = None,
) -> _Proposal:
    """Fit the GP to the data ``X``, ``y`` and pick ``n`` new points (one infill batch).

    The parts, in the order their random draws are made: the outcomes the GP is fitted to
    (:mod:`~wm_bo.bo.outcomes`), the failure policy's training data
    (:mod:`~wm_bo.bo.failures`), the surrogate (one GP, or one per output of a composite:
    :mod:`~wm_bo.bo.composite`), the acquisition (:mod:`~wm_bo.bo.acquisition`), the failure
    model, the search region (the box, or with ``region_length`` a trust region's box around
    the best point: :mod:`~wm_bo.bo.trust_region`) and the batch (:mod:`~wm_bo.bo.batch`).
    """
    y, Y = model_outcomes(y, Y, inputs.gp)
    train_X, train_y = training_data(X, y, inputs.failure_policy)
    if train_y.numel() < 2 or train_y.unique().numel() < 2:
        warnings.warn(
            "fewer than two distinct finite values: proposing random points",
            stacklevel=_CALLER_OF_MINIMIZE,
        )
        return _random_proposal(inputs.box, n, iteration_seed)
    if Y is None:
        fit = fit_gp(train_X, train_y, inputs.box, inputs.gp, seed=iteration_seed, start=gp_start)
        model: Model = fit.model
    else:
        fit, model = fit_outputs(
            X, y, Y, inputs.box, inputs.gp, inputs.failure_policy, iteration_seed
        )
    context = AcquisitionContext(
        model=model,
        train_X=train_X,
        train_y=train_y,
        best_f=float(y[torch.isfinite(y)].min()),
        bounds=inputs.box,
        q=inputs.q,
        seed=iteration_seed,
        composite=Y is not None,
    )
    # A believer batch asks the q = 1 acquisition for every point, the last short batch too.
    # A joint one is built before the failure model is fitted (the order of the random draws).
    believer = inputs.batch_strategy == "believer"
    joint = (
        None
        if believer
        else build_acquisition(inputs.acquisition, context, inputs.acquisition_options)
    )
    feasible = failure_model(X, y, inputs.box, inputs.gp, inputs.failure_policy, iteration_seed)

    def acquisition(
        ctx: AcquisitionContext, built: AcquisitionFunction | None = None
    ) -> AcquisitionFunction:
        acq = (
            built
            if built is not None
            else build_acquisition(inputs.acquisition, ctx, inputs.acquisition_options)
        )
        return acq if feasible is None else PredictedFeasible(acq, feasible)

    search = inputs.box
    if inputs.trust_region is not None and region_length is not None:
        lengthscales = torch.as_tensor(fit.lengthscales, dtype=search.dtype, device=search.device)
        search = inputs.trust_region.box(X, y, inputs.box, lengthscales, region_length)

    def maximize(acq: AcquisitionFunction, k: int, seed: int) -> Tensor:
        return maximize_acquisition(
            acq, search, k, optimizer=inputs.optimizer, ga=inputs.ga, seed=seed
        )

    start = time.perf_counter()
    if joint is None:
        candidates, values = believer_batch(
            acquisition, lambda acq, seed: maximize(acq, 1, seed), context, n
        )
        return _Proposal(candidates.detach(), values, fit, time.perf_counter() - start)
    acq = acquisition(context, joint)
    candidates = maximize(acq, n, iteration_seed)
    acq_time = time.perf_counter() - start
    with torch.no_grad():
        values = acq(candidates.unsqueeze(-2)).reshape(-1)
    return _Proposal(candidates.detach(), values, fit, acq_time)


def _random_proposal(bounds: Tensor, n: int, seed: int) -> _Proposal:
    """``n`` seeded uniform points in ``bounds``: the batch when no GP can be fitted."""
    generator = torch.Generator().manual_seed(seed)
    unit = torch.rand(n, bounds.shape[-1], generator=generator, dtype=bounds.dtype)
    return _Proposal(
        bounds[0] + (bounds[1] - bounds[0]) * unit.to(bounds.device),
        torch.full((n,), math.nan, dtype=bounds.dtype, device=bounds.device),
        None,
        0.0,
    )


def _start(inputs: MinimizeInputs, recorder: _Recorder) -> None:
    """Record the given points (or evaluate the user's design), then the rest of the LHS."""
    X, y = inputs.X_given, inputs.y_given
    if X is not None and y is None:
        y, Y, seconds = _evaluate(inputs.f, X, inputs.dtype, inputs.composite)
        recorder.record(X, y, "initial", 0, Y, eval_time_s=seconds)
    elif X is not None and y is not None:
        hyper = inputs.hyper_given
        recorder.record(
            X,
            y,
            "given",
            0,
            inputs.Y_given,
            lengthscales=[None if h is None else tuple(h.lengthscales) for h in hyper],
            outputscale=[math.nan if h is None else h.outputscale for h in hyper],
            noise=[math.nan if h is None else h.noise for h in hyper],
        )
    n_done = recorder.count
    if n_done < inputs.n_init and not recorder.stop:
        design = latin_hypercube(inputs.n_init, inputs.box, seed=derive_seed(inputs.seed, 0))
        design = _held(design[n_done:], inputs.dtype)
        y, Y, seconds = _evaluate(inputs.f, design, inputs.dtype, inputs.composite)
        recorder.record(design, y, "initial", 0, Y, eval_time_s=seconds)


def _infill(inputs: MinimizeInputs, recorder: _Recorder) -> None:
    """Propose, evaluate and record the next infill batch (or the rest of a resumed one)."""
    total = inputs.n_init + inputs.n_iter
    n_done = recorder.count
    batch, offset = divmod(max(n_done - inputs.n_init, 0), inputs.q)
    # A batch starts where the previous one ended; a resume inside a batch recomputes it
    # from the same data and seed and evaluates only its missing points.
    start = n_done - offset
    n = min(inputs.q, total - start)
    iteration_seed = derive_seed(inputs.seed, 1, batch)
    # A composite's fits start cold (module docstring): the records hold one output's GP.
    warm = inputs.gp.warm_starts and not inputs.composite
    gp_start = _warm_start(recorder.run.history, start) if warm else None
    region = inputs.trust_region
    length = (
        None
        if region is None or region.is_global(batch)
        else region.length(recorder.run.y[:start], inputs.n_init, inputs.q, inputs.box.shape[-1])
    )
    with torch.random.fork_rng():
        torch.manual_seed(iteration_seed)
        proposal = _propose(
            inputs,
            recorder.run.X[:start],
            recorder.run.y[:start],
            n,
            iteration_seed,
            gp_start,
            length,
            None if recorder.run.Y is None else recorder.run.Y[:start],
        )
    X_new = _held(proposal.X[offset:], inputs.dtype)
    y_new, Y_new, seconds = _evaluate(inputs.f, X_new, inputs.dtype, inputs.composite)
    fit = proposal.fit
    recorder.record(
        X_new,
        y_new,
        "infill",
        batch + 1,
        Y_new,
        acquisition=inputs.acq_name,
        acq_value=proposal.acq_values[offset:].tolist(),
        lengthscales=None if fit is None else fit.lengthscales,
        outputscale=math.nan if fit is None else fit.outputscale,
        noise=math.nan if fit is None else fit.noise,
        fit_ok=None if fit is None else fit.ok,
        fit_time_s=0.0 if fit is None else fit.fit_time_s,
        acq_time_s=proposal.acq_time_s,
        eval_time_s=seconds,
    )


def _run(inputs: MinimizeInputs) -> BOResult:
    """The BO loop on checked inputs: the start, then infill batches until the budget."""
    recorder = _Recorder(inputs.box, inputs.dtype, inputs.callback)
    _start(inputs, recorder)
    while not recorder.stop and recorder.count < inputs.n_init + inputs.n_iter:
        _infill(inputs, recorder)
    return recorder.result()


# The one function here over 80 lines, by its docstring alone: it is the reference of every
# argument users pass; the body only builds MinimizeInputs (validation) and calls _run (loop).
def minimize(
    f: Callable[[Tensor], Any],
    bounds: Tensor,
    settings: BOSettings | None = None,
    *,
    seed: int = 0,
    callback: Callback | None = None,
    X_init: Tensor | None = None,
    y_init: Tensor | None = None,
    hyperparameters_init: Sequence[GPHyperparameters | None] | None = None,
    **fields: Any,
) -> BOResult:
    r"""Minimise a black-box function on a box by Bayesian optimisation.

    ``n_init`` points of a seeded Latin hypercube, then infill batches of ``q`` points, each
    maximising the acquisition of a GP fitted to all data so far, until ``n_init + n_iter``
    evaluations exist (given ones included).

    Args:
        f: Objective. Takes an ``n x d`` tensor of points inside ``bounds`` (units of the
            box, dtype and device of ``bounds``) and returns ``n`` values (tensor, array or
            list); non-finite for a failed evaluation. Called once for the initial design,
            then once per batch.
        bounds: ``2 x d`` lower and upper bounds. Its dtype (float64 unless it is a
            floating-point tensor) and device are those of the points ``f`` gets and of
            the result; the GP and the acquisition work in float64 on its device, on the
            points and values as that dtype holds them (so a float32 run resumes exactly
            from its float32 result).
        settings: What the loop does (:class:`~wm_bo.bo.settings.BOSettings`); the keyword
            ``fields`` build one, or change the given one.
        seed: Non-negative run seed; the same seed and data give the same history.
        callback: Called with each new record as it is appended; returning False or raising
            ``StopIteration`` stops the run once the current batch has been recorded.
        X_init: ``k x d`` points to start from: with ``y_init``, evaluations already made
            (resume, warm start; phase ``"given"``); without, a user initial design that is
            evaluated instead of the first ``k`` LHS points. When ``k < n_init`` the
            remaining LHS points ``k .. n_init-1`` of the seeded design follow.
        y_init: ``k`` values of ``X_init`` (non-finite for failures).
        hyperparameters_init: With ``y_init``, per given point the GP hyperparameters
            recorded with it (:func:`recorded_hyperparameters` of its record; None for
            initial points). The first fit warm-starts from the last of them, as the
            uninterrupted run did, so that a resume is exact; without them the first fit
            after the given points starts cold.
        **fields: :class:`~wm_bo.bo.settings.BOSettings` fields: ``n_init``, ``n_iter``
            (required without ``settings``), ``acquisition`` (a registered name such as
            ``"ei"``, ``"logei"``, ``"lb"``, ``"qlogei"``, ``"module:attribute"`` or a
            factory), ``acquisition_options`` (``{"A": 2.0}`` for LB), ``q``,
            ``initial_design`` (``"centre"``: the box centre first), ``failure_policy``
            (``"worst"`` or ``"exclude"``; module docstring), ``optimizer`` (``"ga"``, ours,
            the paper's choice; ``"lbfgsb"``, ``optimize_acqf`` with 20 restarts from 1024
            raw samples; or a callable ``optimizer(acq_function, bounds, q, *, seed) ->
            (candidates, values)``, see ``docs/extending.md``), ``trust_region`` (a TuRBO-1
            trust region around the best point instead of the whole box: True, a
            :class:`~wm_bo.bo.trust_region.TrustRegion` or a dict of its fields),
            ``batch_strategy`` (``"mc"`` or ``"believer"``, module docstring "Batches"),
            ``composite`` (True: ``f`` returns ``n x m`` outputs, non-finite for a failed
            point, the objective is their max per point and ``y_init`` is ``k x m``; module
            docstring, "Composite objectives"), ``ga`` and ``gp`` (``GAOptions`` and
            ``GPOptions``, or dicts of their fields).

    Returns:
        The evaluations and their history, in the dtype and on the device of ``bounds``.

    Raises:
        ValueError: For inconsistent arguments (see :class:`MinimizeInputs`), before
            anything is evaluated.

    """
    renamed = [f"{old} is now {RENAMED[old]}" for old in fields if old in RENAMED]
    if renamed:
        raise TypeError(f"minimize() got an old keyword argument: {'; '.join(renamed)}")
    if settings is None:
        settings = BOSettings(**fields)
    elif fields:
        settings = settings.replace(**fields)
    inputs = MinimizeInputs(
        f,
        bounds,
        settings,
        seed=seed,
        callback=callback,
        X_init=X_init,
        y_init=y_init,
        hyperparameters_init=hyperparameters_init,
    )
    return _run(inputs)
