"""A genetic algorithm in torch, with MATLAB ``ga``'s defaults, as a BoTorch candidate generator.

One generation is a handful of tensor operations over the whole population (and over several
independent populations at once, one per restart): rank, select, cross over, mutate,
evaluate. There is no Python loop over individuals.

The algorithm follows MATLAB ``ga`` (R2024a documentation) for a bound-constrained problem:

====================  ===================================  ================================
GAOptions field       default here                         MATLAB option (default)
====================  ===================================  ================================
population_size       50 if D <= 5 else 200                PopulationSize (same)
elite_count           ceil(0.05 * population_size)         EliteCount (same)
crossover_fraction    0.8, scattered crossover             CrossoverFraction, crossoverscattered
mutation_scale        1.0                                  mutationgaussian Scale (1)
mutation_shrink       1.0                                  mutationgaussian Shrink (1)
max_generations       100 * D                              MaxGenerations (100*nvars)
max_stall_generations 50; 20 when polishing                MaxStallGenerations (50)
function_tolerance    1e-6                                 FunctionTolerance (1e-6)
polish                True, L-BFGS-B from the final elite  HybridFcn ([]): differs
====================  ===================================  ================================

The departure from MATLAB's defaults is ``polish``, and with it a shorter stall window. A
population of 50 (D <= 5) does not refine a peak, and L-BFGS-B from the final elite does.
Once it refines the result, the GA only has to find the right basin, and the last 30 of
MATLAB's 50 stall generations refine what the polish refines anyway, so a window of 20
reaches the same acquisition values in less time. The figures, and the command that
measures them (``experiments/bench_acqopt.py``), are in ``docs/bo.md``, sections 4 and 7.1.
``GAOptions(polish=False)`` is MATLAB's ``ga`` as the paper ran it, stall window 50
included.

Selection is stochastic uniform (``selectionstochunif``) on rank-scaled fitness
(``fitscalingrank``: expectation ∝ 1/sqrt(rank)); the selected parents are shuffled before
pairing, as in MATLAB's ``stepGA``. Mutation adds N(0, σ_k²) per gene with
σ_k = scale · (1 − shrink · k / max_generations) · (upper − lower) at generation k. Where
MATLAB would switch to ``mutationadaptfeasible`` for bounded problems, children are clamped
to the box instead: acquisition optima often lie on the boundary, and clamping reaches it.
The stall test is the plain average over the window, (f_k − f_{k−S}) / S ≤ tol · max(1, |f_k|),
where MATLAB weights the window geometrically. Because selection uses ranks only, the search
is invariant to monotone transforms of the fitness (EI and log EI give the same trajectory);
only the stall test sees the scale.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

import torch
from botorch.acquisition import AcquisitionFunction
from botorch.exceptions.warnings import OptimizationWarning
from botorch.generation.gen import gen_candidates_scipy
from torch import Tensor

from wm_bo.bo.fast_posterior import fast_posterior

POLISHED_STALL_GENERATIONS = 20
"""Default stall window when L-BFGS-B polishes the GA's result (``docs/bo.md`` section 7.1)."""


def _none_or(value: Any, ok: Callable[[Any], bool]) -> bool:
    return value is None or bool(ok(value))


MAX_POPULATION = 100_000
"""Largest GA population (``population_size``): each generation scores the whole population at
once, ``population x q x d`` numbers and a posterior over them."""


@dataclass(frozen=True)
class GAOptions:
    """Options of the genetic algorithm; ``None`` means MATLAB's size-dependent default.

    ``D`` below is the number of variables the GA sees: ``q * d`` when ``q`` points are
    optimised jointly, ``d`` otherwise.

    Attributes:
        population_size: Individuals per generation; default 50 if D <= 5 else 200.
        elite_count: Best individuals copied unchanged; default ceil(0.05 * population).
        crossover_fraction: Share of the non-elite children made by scattered crossover;
            the rest are Gaussian mutants.
        mutation_scale: Initial mutation standard deviation as a fraction of the box width.
        mutation_shrink: How much of it is gone at the last generation (1: all of it).
        max_generations: Generation limit; default 100 * D.
        max_stall_generations: Window of the stall test, generations; default 50
            (MATLAB's), or 20 when the acquisition optimiser polishes (see the module
            docstring). :func:`ga_maximize` never polishes, so its default is 50.
        function_tolerance: Relative tolerance of the stall test.
        polish: Refine the final elite of each population with L-BFGS-B
            (``gen_candidates_scipy``), like MATLAB's ``HybridFcn`` (default True, where
            MATLAB's is off; see the module docstring); acquisition optimisation only, and
            only for differentiable acquisitions (for one without gradients the polish is
            skipped with a warning).

    """

    population_size: int | None = None
    elite_count: int | None = None
    crossover_fraction: float = 0.8
    mutation_scale: float = 1.0
    mutation_shrink: float = 1.0
    max_generations: int | None = None
    max_stall_generations: int | None = None
    function_tolerance: float = 1e-6
    polish: bool = True

    def __post_init__(self) -> None:
        # Checked here, not when the GA runs, so that a config is refused as it is loaded.
        checks = (
            (
                "population_size",
                _none_or(self.population_size, lambda v: 2 <= v <= MAX_POPULATION),
                f"in [2, {MAX_POPULATION}] or None",
            ),
            ("elite_count", _none_or(self.elite_count, lambda v: v >= 0), ">= 0 or None"),
            ("crossover_fraction", 0.0 <= self.crossover_fraction <= 1.0, "in [0, 1]"),
            ("mutation_scale", 0.0 <= self.mutation_scale < math.inf, "finite and >= 0"),
            ("mutation_shrink", 0.0 <= self.mutation_shrink <= 1.0, "in [0, 1]"),
            ("max_generations", _none_or(self.max_generations, lambda v: v >= 1), ">= 1 or None"),
            (
                "max_stall_generations",
                _none_or(self.max_stall_generations, lambda v: v >= 1),
                ">= 1 or None",
            ),
            ("function_tolerance", 0.0 <= self.function_tolerance < math.inf, "finite and >= 0"),
        )
        for name, ok, allowed in checks:
            if not ok:
                raise ValueError(f"{name} must be {allowed}, got {getattr(self, name)!r}")
        if self.population_size is not None:
            self.sizes(1)  # an explicit elite_count must leave room for children

    def sizes(self, D: int) -> tuple[int, int, int]:
        """Population size, elite count and generation limit for ``D`` variables."""
        population = self.population_size or (50 if D <= 5 else 200)
        elite = self.elite_count if self.elite_count is not None else math.ceil(0.05 * population)
        if not 0 <= elite < population:
            raise ValueError(f"elite_count must be in [0, {population}), got {elite}")
        return population, elite, self.max_generations or 100 * D

    def stall_window(self, polished: bool) -> int:
        """The stall window: the option if set, else 20 for a polished run, else 50."""
        if self.max_stall_generations is not None:
            return self.max_stall_generations
        return POLISHED_STALL_GENERATIONS if polished else 50

    @classmethod
    def from_mapping(cls, options: Mapping[str, Any] | None) -> GAOptions:
        """Build options from a dict (e.g. a config table), rejecting unknown keys."""
        options = dict(options or {})
        known = {f.name for f in fields(cls)}
        unknown = set(options) - known
        if unknown:
            raise ValueError(f"unknown GA option(s) {sorted(unknown)}; allowed: {sorted(known)}")
        return cls(**options)


@dataclass(frozen=True)
class GAResult:
    """Final state of ``R`` independent GA runs.

    Attributes:
        population: ``R x P x D`` final populations, best individual first.
        fitness: ``R x P`` their fitness, descending.
        generations: Number of generations run.

    """

    population: Tensor
    fitness: Tensor
    generations: int

    @property
    def best_x(self) -> Tensor:
        """``R x D`` best individual of each run."""
        return self.population[:, 0]

    @property
    def best_fitness(self) -> Tensor:
        """``R`` best fitness of each run."""
        return self.fitness[:, 0]


def ga_maximize(
    fitness: Callable[[Tensor], Tensor],
    bounds: Tensor,
    *,
    n_runs: int = 1,
    initial: Tensor | None = None,
    options: GAOptions | None = None,
    generator: torch.Generator | None = None,
    timeout_sec: float | None = None,
) -> GAResult:
    r"""Maximise a function on a box with ``n_runs`` independent, simultaneous GA runs.

    Args:
        fitness: Maps an ``N x D`` tensor of points to ``N`` values to maximise; called
            once per generation with all runs' children stacked. Non-finite values rank last.
        bounds: ``2 x D`` lower and upper bounds.
        n_runs: Number ``R`` of independent populations.
        initial: Optional ``R x m x D`` individuals (m <= population size) that replace the
            first ``m`` of each uniformly random initial population.
        options: GA options; defaults to ``GAOptions()`` (MATLAB's defaults).
        generator: Source of all random numbers; seeded by the caller for reproducibility.
        timeout_sec: Stop after the first generation that ends past this wall time.

    Returns:
        The final populations sorted by fitness, best first.

    """
    start = time.perf_counter()
    options = options or GAOptions()
    D = bounds.shape[-1]
    P, E, G = options.sizes(D)
    kw: dict[str, Any] = {"dtype": bounds.dtype, "device": bounds.device, "generator": generator}

    def evaluate(X: Tensor) -> Tensor:
        values = fitness(X.reshape(-1, D)).reshape(X.shape[:-1])
        return torch.nan_to_num(values, nan=-math.inf)

    pop = bounds[0] + (bounds[1] - bounds[0]) * torch.rand(n_runs, P, D, **kw)
    if initial is not None:
        pop[:, : initial.shape[1]] = initial
    pop, fit = _ranked(pop, evaluate(pop))
    breed = _Breeding.of(options, P, E, bounds)
    best = [fit[:, 0]]
    generation = 0
    for generation in range(1, G + 1):
        children = breed.children(pop, generation, G, kw)
        pop, fit = _ranked(
            torch.cat([pop[:, :E], children], dim=1),
            torch.cat([fit[:, :E], evaluate(children)], dim=1),
        )
        best.append(fit[:, 0])
        if _stalled(best, options):
            break
        if timeout_sec is not None and time.perf_counter() - start > timeout_sec:
            break
    return GAResult(population=pop, fitness=fit, generations=generation)


def _ranked(pop: Tensor, fit: Tensor) -> tuple[Tensor, Tensor]:
    """``R x P x D`` individuals and their ``R x P`` fitness, each run's best first."""
    fit, order = fit.sort(dim=-1, descending=True)
    return pop.gather(1, order.unsqueeze(-1).expand_as(pop)), fit


def _stalled(best: list[Tensor], options: GAOptions) -> bool:
    """Whether every run's best gained at most the tolerance over the stall window."""
    S = options.stall_window(polished=False)
    if len(best) - 1 < S:
        return False
    gain = best[-1] - best[-1 - S]
    scale = best[-1].abs().clamp_min(1.0)
    return bool((gain <= options.function_tolerance * S * scale).all())


@dataclass(frozen=True)
class _Breeding:
    """How a generation's children are made: selection, crossover, mutation (MATLAB's ``ga``).

    Attributes:
        options: The GA's options.
        n_xover: Children by crossover per run.
        n_mut: Children by mutation per run.
        cumulative: ``P`` cumulative rank-scaled expectations (1 / sqrt(rank)): after
            sorting, every run has the same profile.
        bounds: ``2 x D`` box.

    """

    options: GAOptions
    n_xover: int
    n_mut: int
    cumulative: Tensor
    bounds: Tensor

    @classmethod
    def of(cls, options: GAOptions, P: int, E: int, bounds: Tensor) -> _Breeding:
        """The breeding of a population of ``P`` with an elite of ``E``."""
        n_xover = round(options.crossover_fraction * (P - E))
        ranks = torch.arange(1, P + 1, dtype=bounds.dtype, device=bounds.device)
        return cls(options, n_xover, P - E - n_xover, ranks.rsqrt().cumsum(0), bounds)

    def children(self, pop: Tensor, generation: int, G: int, kw: dict[str, Any]) -> Tensor:
        """``R x (P - E) x D`` children of sorted ``pop`` in generation ``generation`` of ``G``."""
        n_runs, P, D = pop.shape
        n_xover, n_mut = self.n_xover, self.n_mut
        n_parents = 2 * n_xover + n_mut
        steps = torch.arange(n_parents, dtype=pop.dtype, device=pop.device)
        # Stochastic uniform selection: n_parents equally spaced pointers, one random offset.
        pointers = (torch.rand(n_runs, 1, **kw) + steps) / n_parents * self.cumulative[-1]
        idx = torch.searchsorted(self.cumulative, pointers).clamp_max(P - 1)
        idx = idx.gather(1, torch.rand(n_runs, n_parents, **kw).argsort(dim=-1))
        parents = pop.gather(1, idx.unsqueeze(-1).expand(-1, -1, D))
        mother, father = parents[:, :n_xover], parents[:, n_xover : 2 * n_xover]
        xover = torch.where(torch.rand(n_runs, n_xover, D, **kw) < 0.5, mother, father)
        span = self.bounds[1] - self.bounds[0]
        options = self.options
        sigma = options.mutation_scale * (1 - options.mutation_shrink * generation / G) * span
        mutants = parents[:, 2 * n_xover :] + sigma * torch.randn(n_runs, n_mut, D, **kw)
        return torch.cat([xover, mutants.clamp(self.bounds[0], self.bounds[1])], dim=1)


def _acquisition_ga(
    acq_function: AcquisitionFunction,
    bounds: Tensor,
    q: int,
    *,
    n_runs: int,
    initial: Tensor | None,
    options: GAOptions,
    generator: torch.Generator,
    timeout_sec: float | None,
) -> tuple[Tensor, Tensor]:
    """Run ``n_runs`` GAs on ``q x d`` candidate sets; return ``R x q x d`` and ``R`` values."""
    with fast_posterior(acq_function, q):
        d = bounds.shape[-1]

        def fitness(Z: Tensor) -> Tensor:
            with torch.no_grad():
                return acq_function(Z.view(-1, q, d))

        stall = options.stall_window(polished=options.polish)
        result = ga_maximize(
            fitness,
            bounds.repeat(1, q),
            n_runs=n_runs,
            initial=None if initial is None else initial.reshape(n_runs, -1, q * d),
            options=replace(options, max_stall_generations=stall),
            generator=generator,
            timeout_sec=timeout_sec,
        )
        if not options.polish:
            return result.best_x.view(n_runs, q, d), result.best_fitness
        _, elite, _ = options.sizes(q * d)
        k = max(elite, 1)
        starts = result.population[:, :k].reshape(n_runs * k, q, d)
        caught: list[warnings.WarningMessage] = []
        try:
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                polished, values = gen_candidates_scipy(
                    starts, acq_function, lower_bounds=bounds[0], upper_bounds=bounds[1]
                )
        except RuntimeError as err:  # e.g. an acquisition without gradients
            _pass_on_warnings(caught)
            warnings.warn(f"GA polish skipped ({err})", RuntimeWarning, stacklevel=3)
            return result.best_x.view(n_runs, q, d), result.best_fitness
        # Outside the recording context: re-issued there, they would be recorded again.
        _pass_on_warnings(caught)
        values = values.view(n_runs, k)
        # L-BFGS-B may end below its start on a non-smooth acquisition; keep the better.
        start_values = result.fitness[:, :k]
        use_start = ~(values >= start_values)
        values = torch.where(use_start, start_values, values)
        polished = torch.where(use_start.view(-1, 1, 1), starts, polished.view(n_runs * k, q, d))
        pick = values.argmax(dim=-1)
        candidates = polished.view(n_runs, k, q, d)[torch.arange(n_runs), pick]
        return candidates, values.max(dim=-1).values


_PASSED_ON: set[tuple[str, type, str, int]] = set()
"""The polish's warnings already passed on: each shows once per process and place, as under
Python's default filter, instead of once per GA call. (A ``warn_explicit`` registry would not
do: the recording context changes the filters, which clears any registry.)"""


def _pass_on_warnings(caught: list[warnings.WarningMessage]) -> None:
    """Re-issue the warnings recorded during a polish, except L-BFGS-B's "ABNORMAL" exits.

    A line search that ends "ABNORMAL" leaves the point where it was, and the polished point
    is compared with its start anyway, so that warning says nothing; BoTorch forces it to
    show (its own ``simplefilter("always")``), hence recording instead of a filter. The
    others keep their category, file and line, and the caller's filters decide whether the
    first of each is shown; repeats are dropped here whatever the filter (see ``_PASSED_ON``).
    """
    for w in caught:
        if issubclass(w.category, OptimizationWarning) and "ABNORMAL" in str(w.message):
            continue
        key = (str(w.message), w.category, w.filename, w.lineno)
        if key not in _PASSED_ON:
            _PASSED_ON.add(key)
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)


def gen_candidates_ga(
    initial_conditions: Tensor,
    acquisition_function: AcquisitionFunction,
    lower_bounds: float | Tensor | None = None,
    upper_bounds: float | Tensor | None = None,
    options: dict[str, Any] | None = None,
    fixed_features: Mapping[int, float | Tensor] | None = None,
    timeout_sec: float | None = None,
    **constraints: Any,
) -> tuple[Tensor, Tensor]:
    r"""Generate candidates with the GA; a ``gen_candidates`` for ``optimize_acqf``.

    Each of the ``b`` initial conditions seeds one independent GA population (as its first
    individual; the rest is uniform in the box), and the ``q`` points of a candidate set are
    optimised jointly (``q * d`` genes). With ``optimize_acqf(..., num_restarts=1,
    raw_samples=R)`` this is one GA started from the best of ``R`` raw samples.

    Example:
        >>> candidates, value = optimize_acqf(
        ...     acqf, bounds, q=1, num_restarts=1, raw_samples=512,
        ...     gen_candidates=gen_candidates_ga, options={"ga_seed": 0, "polish": True},
        ... )

    Args:
        initial_conditions: ``b x q x d`` starting candidate sets.
        acquisition_function: Acquisition function to maximise.
        lower_bounds: Lower bounds, a float or ``d`` tensor (required: the GA needs a box).
            Initial conditions outside the bounds are clamped into them.
        upper_bounds: Upper bounds, a float or ``d`` tensor (required).
        options: ``GAOptions`` fields by name, plus ``"ga_seed"`` (int, default 0; through
            ``optimize_acqf`` it must be this key: BoTorch keeps ``"seed"`` for its start
            points and passes it on to no generator; called directly, ``"seed"`` works too).
            ``"sequential"`` is not accepted here (joint optimisation only).
        fixed_features: Not supported; must be empty.
        timeout_sec: Wall-time limit for the GA, seconds.
        **constraints: Not supported; must be empty (``optimize_acqf`` passes none unless
            constraints were given).

    Returns:
        ``b x q x d`` candidates and their ``b`` acquisition values.

    """
    if fixed_features or any(c is not None for c in constraints.values()):
        raise NotImplementedError("gen_candidates_ga supports box bounds only")
    X = initial_conditions
    bounds = _box_of(lower_bounds, upper_bounds, X)
    options = dict(options or {})
    # optimize_acqf keeps "seed" for its own start points and passes it on to no generator.
    seed = int(options.pop("ga_seed", options.pop("seed", 0)))
    return _acquisition_ga(
        acquisition_function,
        bounds,
        X.shape[1],
        n_runs=X.shape[0],
        # Start points outside the box are clamped into it, as BoTorch's own generators do.
        initial=X.detach().clamp(bounds[0], bounds[1]).unsqueeze(1),
        options=GAOptions.from_mapping(options),
        generator=torch.Generator(device=X.device).manual_seed(seed),
        timeout_sec=timeout_sec,
    )


def _box_of(lower: float | Tensor | None, upper: float | Tensor | None, X: Tensor) -> Tensor:
    """``2 x d`` box of ``gen_candidates``' bounds (floats or ``d`` tensors), as ``X``."""
    if lower is None or upper is None:
        raise ValueError("gen_candidates_ga needs finite lower_bounds and upper_bounds")
    d = X.shape[-1]
    return torch.stack(
        [torch.as_tensor(v, dtype=X.dtype, device=X.device).expand(d) for v in (lower, upper)]
    )


def optimize_acqf_ga(
    acq_function: AcquisitionFunction,
    bounds: Tensor,
    q: int,
    *,
    options: GAOptions | None = None,
    seed: int = 0,
    sequential: bool = True,
    timeout_sec: float | None = None,
) -> tuple[Tensor, Tensor]:
    r"""Optimise an acquisition function over a box with the GA, like ``optimize_acqf``.

    For ``q > 1`` the default is sequential greedy optimisation: each point is found by a
    ``d``-dimensional GA with the points chosen before it set as ``X_pending``, so a
    Monte-Carlo acquisition conditions on them jointly (BoTorch's ``sequential=True``). This
    keeps the GA in ``d`` dimensions, where its defaults are tuned, rather than ``q * d``.
    ``sequential=False`` runs one joint GA over ``q * d`` genes.

    Args:
        acq_function: Acquisition function to maximise (``q > 1`` needs one that accepts
            ``X_pending``, i.e. a Monte-Carlo one, when sequential).
        bounds: ``2 x d`` box.
        q: Number of candidates.
        options: GA options; defaults to ``GAOptions()``.
        seed: Seed of the GA's ``torch.Generator``.
        sequential: Greedy one point at a time (True) or jointly (False), for ``q > 1``.
        timeout_sec: Wall-time limit per GA run, seconds.

    Returns:
        A ``q x d`` tensor of candidates and their acquisition value(s): a scalar for a
        joint optimisation (``q = 1`` included), a ``q`` tensor of the successive
        conditional values when sequential, as ``optimize_acqf`` returns them.

    """
    options = options or GAOptions()
    generator = torch.Generator(device=bounds.device).manual_seed(seed)

    def run(q: int) -> tuple[Tensor, Tensor]:
        """One GA over ``q`` points jointly: ``q x d`` candidates and their value."""
        X, value = _acquisition_ga(
            acq_function, bounds, q, n_runs=1, initial=None, options=options,
            generator=generator, timeout_sec=timeout_sec,
        )  # fmt: skip
        return X[0], value[0]

    if q == 1 or not sequential:
        return run(q)
    return _sequential(acq_function, q, lambda: run(1))


def _sequential(
    acq_function: AcquisitionFunction, q: int, run: Callable[[], tuple[Tensor, Tensor]]
) -> tuple[Tensor, Tensor]:
    """``q`` points found one at a time by ``run``, each added to the acquisition's pending.

    Returns the ``q x d`` points and their ``q`` conditional values; the acquisition's own
    ``X_pending`` is restored.
    """
    base_pending = acq_function.X_pending
    chosen: list[Tensor] = []
    values: list[Tensor] = []
    try:
        for _ in range(q):
            X, value = run()
            chosen.append(X)
            values.append(value)
            pending = torch.cat(chosen, dim=0)
            if base_pending is not None:
                pending = torch.cat([base_pending, pending], dim=-2)
            acq_function.set_X_pending(pending)
    finally:
        acq_function.set_X_pending(base_pending)
    return torch.cat(chosen, dim=0), torch.stack(values)


__all__ = ["GAOptions", "GAResult", "ga_maximize", "gen_candidates_ga", "optimize_acqf_ga"]
