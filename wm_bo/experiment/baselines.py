"""The kinds of method a study compares: wm-bo's loop and the optimisers a user would pick instead.

The built-in methods are presets of these kinds, written as data in ``methods.toml`` beside
this module (read by :mod:`wm_bo.experiment.methods`); the table below says what each is.

Every method minimises a problem over the unit cube ``[0, 1]^d`` through one function,
``evaluate(U, phase)``: an ``n x d`` array of points in, ``n`` values out (NaN where an
evaluation failed). The study's recorder behind it writes each evaluation to the run's
``history.csv`` as it completes and raises :class:`BudgetExhausted` once the budget is spent,
which is how every method here ends. Because a method is a pure function of its seed and of
the values it has seen, a resumed run re-runs it from the start and the recorder answers the
evaluations already on disk from the file (checking that each point is the one stored): the
resumed history equals an uninterrupted one.

========================  ==========================================================================
id                        method
========================  ==========================================================================
wmbo_lb                   wm-bo, LB = mu - 2 sigma (paper Eq 16), our GA
wmbo_ei                   wm-bo, EI (paper Eq 17), our GA
wmbo_logei                wm-bo, LogEI, our GA
wmbo_qlogei_q2 / _q4      wm-bo, batch qLogEI, 2 or 4 points per batch
wmbo_logei_small          wm-bo, LogEI after a small LHS: max(5, d + 1) points, the rest of the
                          budget as infills (Ax's default starts from 5 points whatever d)
wmbo_logei_tr             as wmbo_logei_small, the acquisition maximised in a TuRBO-1 trust
                          region around the best point (``wm_bo.bo.TrustRegion``)
wmbo_logei_tr_2lhs        as wmbo_logei_tr after an LHS twice as large, 2 max(5, d + 1) points
wmbo_lb_centre_wins       wm-bo, LB, the box centre as the first LHS point and the GP fitted to f
                          clipped at Tukey's fence (``GPOptions.winsorize``): Ax's default's first
                          point and outcome clipping
wmbo_lb_centre_logy       as wmbo_lb_centre_wins with the GP fitted to log f instead
                          (``GPOptions.log_outcome``); problems whose optimum is >= 0 only
wmbo_logei_tr_centre_      as wmbo_logei_tr, the box centre as the first LHS point and the GP
wins                      fitted to f clipped at Tukey's fence
wmbo_config               wm-bo with the problem's own ``[bo]`` settings (a run config's: its
                          acquisition, budget, GA and GP options; a test function's: the defaults)
random                    uniform random search (no initial design)
lhs                       one Latin hypercube of the whole budget
ga_direct                 our GA (``wm_bo.bo.ga_maximize``) on the objective itself, no surrogate
cma_es                    ``cma``'s CMA-ES with restarts, from a seeded random point, sigma0 = 0.25
optuna_tpe                Optuna's ``TPESampler``
optuna_gp                 Optuna's ``GPSampler``
botorch_qlognei           BoTorch as its tutorials write it: ``SingleTaskGP`` defaults,
                          ``qLogNoisyExpectedImprovement``, ``optimize_acqf`` (10 restarts, 512 raw)
ax_default                ``ax.Client`` with its default generation strategy
========================  ==========================================================================

Starting designs: wm-bo, ``botorch_qlognei`` and both Optuna samplers start from the same
seeded Latin hypercube of ``n_init`` points (``latin_hypercube(n_init, seed=derive_seed(seed,
0))``, the design ``wm-bo optimize`` draws), so that a comparison at one seed differs only in
what comes after it; ``ga_direct`` uses it as its initial population. ``random``, ``lhs``,
``cma_es`` and ``ax_default`` have designs of their own (Ax's default is part of what is
compared: its centre point and Sobol points).

Failed evaluations: every method is told a failed simulation as the worst value seen so far
(wm-bo's ``failure_policy="worst"``; CMA-ES, plain BoTorch, Optuna and Ax likewise, the last
two as a completed trial), so that none learns less from a failure than another; before any
success Optuna and Ax are told a failed trial.

The peers (``cma``, ``optuna``, ``ax-platform``) are the optional extra ``pip install -e
.[peers]``; a method whose package is missing reports it through :meth:`Method.missing`.
"""

from __future__ import annotations

import importlib.util
import itertools
import logging
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from importlib import metadata
from typing import Any, Protocol

import numpy as np
import torch

from wm_bo.bo import (
    GAOptions,
    derive_seed,
    ga_maximize,
    latin_hypercube,
    training_data,
    unit_bounds,
)
from wm_bo.bo.settings import BOSettings


class BudgetExhausted(Exception):
    """Raised by ``evaluate`` once the run's budget is spent: the method's normal end."""


class Evaluate(Protocol):
    """What a method calls to evaluate points (the study's recorder)."""

    budget: int

    def __call__(self, U: np.ndarray, phase: str) -> np.ndarray:
        """Values of ``n x d`` unit-cube points (NaN: failed); ``phase`` labels the rows."""
        ...


def initial_design(n_init: int, d: int, seed: int) -> np.ndarray:
    """The seeded ``n_init x d`` Latin hypercube every method with a starting design shares."""
    return latin_hypercube(n_init, unit_bounds(d), seed=derive_seed(seed, 0)).numpy()


def _seed32(seed: int, *keys: int) -> int:
    """A positive 31-bit seed (``cma`` reads 0 as "from the clock")."""
    return derive_seed(seed, *keys) % (2**31 - 2) + 1


def _keys(d: int) -> list[str]:
    return [f"x{i + 1}" for i in range(d)]


# --- methods without a surrogate -------------------------------------------------------------


def run_random(evaluate: Evaluate, d: int, n_init: int, seed: int) -> None:
    """Uniform random points, one at a time (the batch is written row by row)."""
    rng = np.random.default_rng(derive_seed(seed, 2))
    evaluate(rng.random((evaluate.budget, d)), "infill")


def run_lhs(evaluate: Evaluate, d: int, n_init: int, seed: int) -> None:
    """One Latin hypercube of the whole budget (the LHS alone, given every evaluation)."""
    evaluate(
        latin_hypercube(evaluate.budget, unit_bounds(d), seed=derive_seed(seed, 3)).numpy(),
        "initial",
    )


def run_ga_direct(evaluate: Evaluate, d: int, n_init: int, seed: int) -> None:
    """Our GA on the objective itself, its initial population the shared LHS.

    The population is the LHS's size and the generation limit is what the budget allows, so
    that the mutation shrinks to zero at the end of the budget as MATLAB's ``ga`` does at its
    limit. A GA that stalls before the budget is spent restarts from a random population.
    """
    P = max(n_init, 4)
    E = math.ceil(0.05 * P)
    generations = max(1, math.ceil((evaluate.budget - P) / (P - E)))
    options = GAOptions(population_size=P, max_generations=generations)
    calls = itertools.count()

    def fitness(X: torch.Tensor) -> torch.Tensor:
        phase = "initial" if next(calls) == 0 else "infill"
        return -torch.as_tensor(evaluate(X.numpy(), phase))

    initial: torch.Tensor | None = torch.as_tensor(initial_design(n_init, d, seed))[None]
    for restart in itertools.count():
        generator = torch.Generator().manual_seed(derive_seed(seed, 4, restart))
        ga_maximize(fitness, unit_bounds(d), initial=initial, options=options, generator=generator)
        initial = None


def run_cma_es(evaluate: Evaluate, d: int, n_init: int, seed: int) -> None:
    """CMA-ES (``cma``) in the unit cube, restarted from a new random point when it stops.

    A failed evaluation is told to CMA-ES as the worst value seen so far (CMA-ES ranks only).
    """
    import cma

    rng = np.random.default_rng(derive_seed(seed, 5))
    seen: list[float] = []
    for restart in itertools.count():
        options = {
            "bounds": [0.0, 1.0],
            "seed": _seed32(seed, 5, restart),
            "verbose": -9,
            "verb_log": 0,
            "verb_disp": 0,
        }
        es = cma.CMAEvolutionStrategy(rng.random(d).tolist(), 0.25, options)
        while not es.stop():
            X = np.asarray(es.ask())
            y = evaluate(X, "infill")
            seen += [v for v in y.tolist() if math.isfinite(v)]
            worst = max(seen, default=0.0)
            es.tell(list(X), [v if math.isfinite(v) else worst for v in y.tolist()])


# --- peers with a surrogate ------------------------------------------------------------------


class _Worst:
    """A failed evaluation as the worst value seen so far (NaN until a value is seen).

    What every method of a study is told of a failed simulation: wm-bo's
    ``failure_policy="worst"``, plain BoTorch and CMA-ES see it so, and Optuna and Ax are told
    it too, as a completed trial. Told as a failed trial instead (their native way), they
    learn nothing from it and keep sampling the failing region: on a test whose 40 % of the
    box fails, TPE's runs failed 22-33 of 40 times against 4-19 told the worst value (8 seeds,
    one-off check). Only before any success is a failure a failed trial.
    """

    def __init__(self) -> None:
        self.value = -math.inf

    def __call__(self, value: float) -> float:
        if math.isfinite(value):
            self.value = max(self.value, value)
            return value
        return self.value if math.isfinite(self.value) else math.nan


def run_optuna(sampler: str, evaluate: Evaluate, d: int, n_init: int, seed: int) -> None:
    """Optuna's ask-and-tell loop; the shared LHS is enqueued as its startup trials."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    cls = {"tpe": optuna.samplers.TPESampler, "gp": optuna.samplers.GPSampler}[sampler]
    study = optuna.create_study(sampler=cls(seed=_seed32(seed, 6), n_startup_trials=n_init))
    keys = _keys(d)
    for u in initial_design(n_init, d, seed):
        study.enqueue_trial(dict(zip(keys, u.tolist(), strict=True)))
    distributions: dict[str, optuna.distributions.BaseDistribution] = {
        k: optuna.distributions.FloatDistribution(0.0, 1.0) for k in keys
    }
    worst = _Worst()
    while True:
        trial = study.ask(distributions)
        u = np.array([trial.params[k] for k in keys])
        value = worst(float(evaluate(u[None], "initial" if trial.number < n_init else "infill")[0]))
        if math.isfinite(value):
            study.tell(trial, value)
        else:
            study.tell(trial, state=optuna.trial.TrialState.FAIL)


def run_botorch_qlognei(evaluate: Evaluate, d: int, n_init: int, seed: int) -> None:
    """Plain BoTorch, as in its closed-loop tutorial, from the shared LHS.

    ``SingleTaskGP`` with its defaults (RBF kernel with the dimension-scaled prior,
    ``Standardize`` outputs), ``fit_gpytorch_mll``, ``qLogNoisyExpectedImprovement`` on the
    observed points, ``optimize_acqf`` with 10 restarts from 512 raw samples. BoTorch
    maximises, so the model sees ``-y``; failed points get the worst value seen.
    """
    from botorch.acquisition.logei import qLogNoisyExpectedImprovement
    from botorch.fit import fit_gpytorch_mll
    from botorch.models import SingleTaskGP
    from botorch.optim import optimize_acqf
    from gpytorch.mlls import ExactMarginalLogLikelihood

    bounds = unit_bounds(d)
    X = torch.as_tensor(initial_design(n_init, d, seed))
    y = torch.as_tensor(evaluate(X.numpy(), "initial"))
    for iteration in itertools.count():
        torch.manual_seed(derive_seed(seed, 7, iteration))
        train_X, train_y = training_data(X, y, "worst")
        if train_y.numel() == 0:  # every evaluation so far failed: nothing to fit a GP to
            generator = torch.Generator().manual_seed(derive_seed(seed, 7, iteration))
            candidate = torch.rand(1, d, generator=generator, dtype=X.dtype)
            X = torch.cat([X, candidate])
            y = torch.cat([y, torch.as_tensor(evaluate(candidate.numpy(), "infill"))])
            continue
        model = SingleTaskGP(train_X, -train_y.unsqueeze(-1))
        fit_gpytorch_mll(ExactMarginalLogLikelihood(model.likelihood, model))
        acq = qLogNoisyExpectedImprovement(model, X_baseline=train_X)
        candidate, _ = optimize_acqf(acq, bounds, q=1, num_restarts=10, raw_samples=512)
        candidate = candidate.detach()
        X = torch.cat([X, candidate])
        y = torch.cat([y, torch.as_tensor(evaluate(candidate.numpy(), "infill"))])


def run_ax_default(evaluate: Evaluate, d: int, n_init: int, seed: int) -> None:
    """Ax's ``Client`` with its default generation strategy, one trial at a time."""
    from ax import Client, RangeParameterConfig

    client = Client(random_seed=seed)
    # Ax logs every trial at INFO through the handlers of its "ax" logger.
    for handler in logging.getLogger("ax").handlers:
        handler.setLevel(logging.WARNING)
    keys = _keys(d)
    client.configure_experiment(
        parameters=[
            RangeParameterConfig(name=k, parameter_type="float", bounds=(0.0, 1.0)) for k in keys
        ]
    )
    client.configure_optimization(objective="-f")
    worst = _Worst()
    while True:
        for index, parameters in client.get_next_trials(max_trials=1).items():
            u = np.array([float(parameters[k]) for k in keys])
            value = worst(float(evaluate(u[None], "infill")[0]))
            if math.isfinite(value):
                client.complete_trial(trial_index=index, raw_data={"f": value})
            else:
                client.mark_trial_failed(trial_index=index)


# --- the registry ----------------------------------------------------------------------------

MethodFn = Callable[[Evaluate, int, int, int], None]
"""``run(evaluate, d, n_init, seed)``; returns only through :class:`BudgetExhausted`."""


@dataclass(frozen=True)
class Method:
    """One method of a study.

    Attributes:
        id: Stable id.
        description: One line for reports.
        run: The driver (None for wm-bo's methods, which run through ``minimize``).
        settings: wm-bo's methods: the :class:`~wm_bo.bo.settings.BOSettings` fields the
            method sets (``acquisition``, its ``acquisition_options`` and ``q`` always; any
            other field replaces the problem's own, GA and GP options merged into its);
            None for any other method.
        package: The distribution a peer needs (``cma``, ``optuna``, ``ax-platform``).
        module: The module it is imported as.
        small_init: wm-bo only: start from :func:`small_init_size` LHS points instead of the
            problem's ``n_init``, at the same total budget.
        small_init_factor: With ``small_init``: this many times :func:`small_init_size`.
        own_settings: wm-bo with the problem's own settings (a run config's ``[bo]``, as
            ``wm-bo optimize`` runs it; a test function's defaults) instead of ``settings``.

    """

    id: str
    description: str
    run: MethodFn | None = None
    settings: Mapping[str, Any] | None = None
    package: str | None = None
    module: str | None = None
    small_init: bool = False
    small_init_factor: int = 1
    own_settings: bool = False

    def initial_size(self, n_init: int, d: int, budget: int) -> int:
        """The LHS size of this method on a problem whose own is ``n_init`` in ``d`` dims.

        At most ``budget`` points (the problem's total): a quick study's tiny budgets.
        """
        if not self.small_init:
            return n_init
        return min(self.small_init_factor * small_init_size(d), budget)

    @property
    def is_wmbo(self) -> bool:
        """Whether this runs wm-bo's loop."""
        return self.settings is not None or self.own_settings

    @property
    def acquisition(self) -> str | None:
        """The acquisition a wm-bo method sets (None: a peer's, or the problem's own)."""
        return None if self.settings is None else self.settings.get("acquisition", "ei")

    @property
    def q(self) -> int:
        """Points per batch of a wm-bo method that sets its settings (1 otherwise)."""
        return 1 if self.settings is None else int(self.settings.get("q", 1))

    def bo_settings(self, own: BOSettings) -> BOSettings:
        """The settings a wm-bo method runs on a problem whose own settings are ``own``."""
        if self.settings is None:
            return own
        fields = {"acquisition": "ei", "acquisition_options": {}, "q": 1, **self.settings}
        return own.replace(**fields)

    def missing(self) -> str | None:
        """A one-line note if the method's package is not installed, else None."""
        if self.module is None or importlib.util.find_spec(self.module) is not None:
            return None
        return f"{self.id} skipped: {self.package} is not installed (pip install -e '.[peers]')"

    def fingerprint(self) -> dict[str, Any]:
        """What a run depends on besides the problem and the seed (checked on resume)."""
        out: dict[str, Any] = {"id": self.id}
        if self.settings is not None:
            fingerprint = BOSettings(1, 0, **self.settings).fingerprint()
            out["settings"] = {k: v for k, v in fingerprint.items() if k not in _BUDGET}
        if self.small_init:
            out["small_init"] = True
            if self.small_init_factor != 1:
                out["small_init_factor"] = self.small_init_factor
        if self.own_settings:
            out["own_settings"] = True
        if self.package is not None:
            out["version"] = metadata.version(self.package)
        return out


_BUDGET = ("n_init", "n_iter")


def small_init_size(d: int) -> int:
    """A small initial design for ``d`` dimensions: ``max(5, d + 1)`` points.

    ``d + 1`` points are the fewest that pin an affine trend, and five the floor Ax's default
    uses whatever ``d``; the paper's 20 % to 40 % of the budget leaves fewer infills.
    """
    return max(5, d + 1)


def _peer(package: str, module: str) -> dict[str, Any]:
    return {"package": package, "module": module}


WMBO_KIND = "wmbo"
"""``kind`` of a method that runs wm-bo's loop with settings of its own (from the defaults)."""

KINDS: dict[str, Method] = {
    m.id: m
    for m in (
        Method(WMBO_KIND, "", settings={}),
        Method("wmbo_config", "wm-bo with the problem's own [bo] settings", own_settings=True),
        Method("random", "random search", run_random),
        Method("lhs", "one LHS of the whole budget", run_lhs),
        Method("ga_direct", "our GA on the objective, no surrogate", run_ga_direct),
        Method("cma_es", "CMA-ES (cma)", run_cma_es, **_peer("cma", "cma")),
        Method("optuna_tpe", "Optuna TPE", partial(run_optuna, "tpe"), **_peer("optuna", "optuna")),
        Method("optuna_gp", "Optuna GP", partial(run_optuna, "gp"), **_peer("optuna", "optuna")),
        Method("botorch_qlognei", "plain BoTorch", run_botorch_qlognei),
        Method(
            "ax_default",
            "Ax Client, default strategy",
            run_ax_default,
            **_peer("ax-platform", "ax"),
        ),
    )
}
"""The kinds of method, by ``kind``: wm-bo's loop (with its own settings or the problem's) and
each driver above. The built-in methods are presets of these, written in ``methods.toml``
(:data:`wm_bo.experiment.methods.METHODS`)."""
