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

Structure: :func:`minimize` checks its arguments once (:class:`~wm_bo.bo.inputs.MinimizeInputs`),
then runs the loop (``_run``): the given points and the initial design (``_start``), then one
infill batch at a time (``_infill``: :func:`~wm_bo.bo.propose.propose`, evaluate, record),
each evaluation appended by a ``_Recorder`` that also calls the callback.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import torch
from torch import Tensor

from wm_bo.bo.failures import INFEASIBLE_VALUE
from wm_bo.bo.initial import latin_hypercube
from wm_bo.bo.inputs import MinimizeInputs, held
from wm_bo.bo.propose import propose
from wm_bo.bo.seeds import derive_seed
from wm_bo.bo.settings import RENAMED, BOSettings
from wm_bo.bo.surrogate import GPHyperparameters

Phase = Literal["given", "initial", "infill"]
Callback = Callable[["EvaluationRecord"], bool | None]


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
        fit_ok: False if the GP fit fell back to default
            hyperparameters; None if not infill or if no GP could be fitted (too few finite
            values: a random point).
        fit_time_s: GP fit wall time, seconds.
        acq_time_s: Acquisition optimisation wall time, seconds.
        eval_time_s: Wall time of the ``f`` call that evaluated the point's batch, seconds.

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


@dataclass
class BOResult:
    """Outcome of :func:`minimize`.

    Attributes:
        X: ``n x d`` evaluated points, in order.
        y: ``n`` objective values (non-finite where an evaluation failed).
        history: One record per evaluation.

    """

    X: Tensor
    y: Tensor
    history: list[EvaluationRecord] = field(default_factory=list)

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


def _evaluate(f: Callable[[Tensor], Any], X: Tensor, dtype: torch.dtype) -> tuple[Tensor, float]:
    """``f`` at ``X`` (float64), called in ``dtype``.

    Returns:
        The ``n`` values as ``dtype`` holds them (float64), and the call's wall time (s).

    """
    start = time.perf_counter()
    values = f(X.to(dtype=dtype, copy=True))
    seconds = time.perf_counter() - start
    y = torch.as_tensor(values, dtype=X.dtype, device=X.device).detach().reshape(-1)
    if y.numel() != X.shape[0]:
        raise ValueError(f"f returned {y.numel()} values for {X.shape[0]} points")
    return held(y, dtype), seconds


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

    def record(self, X: Tensor, y: Tensor, phase: Phase, iteration: int, **fields: Any) -> None:
        """Append ``X`` (``m x d``) and ``y`` (``m``) as ``m`` records.

        Args:
            X: The evaluated points.
            y: Their values.
            phase: The records' phase.
            iteration: The records' iteration.
            **fields: Other ``EvaluationRecord`` fields; a list gives one value per point,
                anything else is the same on every record.

        """
        run = self.run
        for i in range(X.shape[0]):
            run.X = torch.cat([run.X, X[i : i + 1]])
            run.y = torch.cat([run.y, y[i : i + 1]])
            rec = EvaluationRecord(
                index=run.X.shape[0] - 1,
                iteration=iteration,
                phase=phase,
                x=X[i].to(self.dtype),
                y=float(y[i]),
                best_so_far=run.best_y,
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
        return BOResult(X=run.X.to(self.dtype), y=run.y.to(self.dtype), history=run.history)


def _start(inputs: MinimizeInputs, recorder: _Recorder) -> None:
    """Record the given points (or evaluate the user's design), then the rest of the LHS."""
    X, y = inputs.X_given, inputs.y_given
    if X is not None and y is None:
        y, seconds = _evaluate(inputs.f, X, inputs.dtype)
        recorder.record(X, y, "initial", 0, eval_time_s=seconds)
    elif X is not None and y is not None:
        hyper = inputs.hyper_given
        recorder.record(
            X,
            y,
            "given",
            0,
            lengthscales=[None if h is None else tuple(h.lengthscales) for h in hyper],
            outputscale=[math.nan if h is None else h.outputscale for h in hyper],
            noise=[math.nan if h is None else h.noise for h in hyper],
        )
    n_done, n_init = recorder.count, inputs.settings.n_init
    if n_done < n_init and not recorder.stop:
        design = latin_hypercube(n_init, inputs.box, seed=derive_seed(inputs.seed, 0))
        design = held(design[n_done:], inputs.dtype)
        y, seconds = _evaluate(inputs.f, design, inputs.dtype)
        recorder.record(design, y, "initial", 0, eval_time_s=seconds)


def _infill(inputs: MinimizeInputs, recorder: _Recorder) -> None:
    """Propose, evaluate and record the next infill batch (or the rest of a resumed one)."""
    n_init, q = inputs.settings.n_init, inputs.settings.q
    n_done = recorder.count
    batch, offset = divmod(max(n_done - n_init, 0), q)
    # A batch starts where the previous one ended; a resume inside a batch recomputes it
    # from the same data and seed and evaluates only its missing points.
    start = n_done - offset
    run = recorder.run
    gp_start = _warm_start(run.history, start) if inputs.gp.warm_starts else None
    proposal = propose(
        inputs, run.X[:start], run.y[:start], batch, min(q, inputs.total - start), gp_start
    )
    X_new = held(proposal.X[offset:], inputs.dtype)
    y_new, seconds = _evaluate(inputs.f, X_new, inputs.dtype)
    fit = proposal.fit
    recorder.record(
        X_new,
        y_new,
        "infill",
        batch + 1,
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
    while not recorder.stop and recorder.count < inputs.total:
        _infill(inputs, recorder)
    return recorder.result()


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
        f: Objective: an ``n x d`` tensor of points in ``bounds`` to ``n`` values (tensor,
            array or list; non-finite: failed). Called for the initial design, then per batch.
        bounds: ``2 x d`` lower and upper bounds; their dtype (float64 unless floating)
            and device are those of the points ``f`` gets and of the result (the GP works
            in float64 on the values as that dtype holds them).
        settings: What the loop does: :class:`~wm_bo.bo.settings.BOSettings`, whose
            attributes document every field (acquisition, batch, initial design, failure
            policy, optimiser, trust region, GA and GP options).
        seed: Non-negative run seed; the same seed and data give the same history.
        callback: Called with each new record as it is appended; returning False or raising
            ``StopIteration`` stops the run once the current batch has been recorded.
        X_init: ``k x d`` points to start from: with ``y_init``, evaluations already made
            (resume, warm start; phase ``"given"``); without, a user initial design that is
            evaluated instead of the first ``k`` LHS points; the LHS's points ``k ..
            n_init-1`` follow.
        y_init: ``k`` values of ``X_init`` (non-finite for failures).
        hyperparameters_init: With ``y_init``, per given point the GP hyperparameters
            recorded with it (:func:`recorded_hyperparameters`; None for initial points),
            so that the first fit warm-starts as the uninterrupted run's did.
        **fields: :class:`~wm_bo.bo.settings.BOSettings` fields (``n_init`` and ``n_iter``
            required without ``settings``); with ``settings``, the fields to change.

    Returns:
        The evaluations and their history, in the dtype and on the device of ``bounds``.

    Raises:
        ValueError: For inconsistent arguments, before anything is evaluated.
        TypeError: For an old keyword argument (it names the new one).

    """
    renamed = [f"{old} is now {RENAMED[old]}" for old in fields if old in RENAMED]
    if renamed:
        raise TypeError(f"minimize() got an old keyword argument: {'; '.join(renamed)}")
    if settings is None:
        settings = BOSettings(**fields)
    elif fields:
        settings = settings.replace(**fields)
    inputs = MinimizeInputs(
        f, bounds, settings, seed, callback, X_init, y_init, hyperparameters_init
    )
    return _run(inputs)


__all__ = [
    "INFEASIBLE_VALUE",
    "BOResult",
    "EvaluationRecord",
    "MinimizeInputs",
    "minimize",
    "recorded_hyperparameters",
]
