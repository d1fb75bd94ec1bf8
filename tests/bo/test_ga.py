import math
import warnings

import pytest
import torch
from botorch.acquisition import AcquisitionFunction, LogExpectedImprovement
from botorch.optim import optimize_acqf
from botorch.test_functions import Ackley, Rastrigin, Rosenbrock

from wm_bo.bo import (
    AcquisitionContext,
    GAOptions,
    build_acquisition,
    fit_gp,
    ga_maximize,
    gen_candidates_ga,
    latin_hypercube,
    optimize_acqf_ga,
)

# MATLAB's default mutation (σ = box width, shrinking linearly) makes mutants near-random
# samples, so the GA stalls early on these multimodal tests; a narrower mutation and a longer
# stall window let it converge. Stated tolerances on f - f*, all minima are 0.
TUNED = GAOptions(
    population_size=200, mutation_scale=0.05, max_stall_generations=200, max_generations=2000
)
CASES = [
    (Rastrigin, 2, (-5.12, 5.12), 1e-2),
    (Rastrigin, 5, (-5.12, 5.12), 1e-2),
    (Rastrigin, 9, (-5.12, 5.12), 2e-2),
    (Ackley, 2, (-32.768, 32.768), 5e-2),
    (Ackley, 5, (-32.768, 32.768), 5e-2),
    (Ackley, 9, (-32.768, 32.768), 5e-2),
    (Rosenbrock, 2, (-5.0, 10.0), 1e-2),
    (Rosenbrock, 5, (-5.0, 10.0), 1.0),
    # Rosenbrock's curved valley is the GA's hard case: from ~1e5 at random to below 5.
    (Rosenbrock, 9, (-5.0, 10.0), 5.0),
]


@pytest.mark.parametrize(("cls", "d", "box", "tol"), CASES)
def test_finds_known_optima(cls, d, box, tol):
    f = cls(dim=d).to(torch.float64)
    bounds = torch.tensor([[box[0]] * d, [box[1]] * d], dtype=torch.float64)
    generator = torch.Generator().manual_seed(0)
    result = ga_maximize(lambda X: -f(X), bounds, options=TUNED, generator=generator)
    assert -result.best_fitness.item() - f.optimal_value < tol


def test_matlab_default_sizes():
    assert GAOptions().sizes(5) == (50, 3, 500)
    assert GAOptions().sizes(9) == (200, 10, 900)
    with pytest.raises(ValueError, match="unknown GA option"):
        GAOptions.from_mapping({"popsize": 3})


def test_bounds_respected_and_reached():
    bounds = torch.tensor([[-1.0, 2.0, 0.0], [1.0, 3.0, 5.0]], dtype=torch.float64)
    seen = []

    def fitness(X):
        seen.append(X)
        return X.sum(-1)

    result = ga_maximize(fitness, bounds, n_runs=3, generator=torch.Generator().manual_seed(1))
    allX = torch.cat(seen)
    assert ((allX >= bounds[0]) & (allX <= bounds[1])).all()
    assert torch.allclose(result.best_x, bounds[1].expand(3, 3))  # clamped mutants hit the corner


def test_seeded_and_vectorised_runs():
    f = Rastrigin(dim=3).to(torch.float64)
    bounds = torch.tensor([[-5.12] * 3, [5.12] * 3], dtype=torch.float64)
    calls = []

    def fitness(X):
        calls.append(X.shape[0])
        return -f(X)

    one = ga_maximize(fitness, bounds, n_runs=4, generator=torch.Generator().manual_seed(5))
    two = ga_maximize(fitness, bounds, n_runs=4, generator=torch.Generator().manual_seed(5))
    assert torch.equal(one.population, two.population)
    # One fitness call per generation for all 4 runs: 4 x 50 initial, then 4 x 47 children.
    first = calls[: one.generations + 1]
    assert first[0] == 200 and set(first[1:]) == {4 * 47}
    assert len(calls) == 2 * len(first)


@pytest.fixture(scope="module")
def acqf():
    bounds = torch.tensor([[0.0] * 4, [1.0] * 4], dtype=torch.float64)
    X = latin_hypercube(20, bounds, seed=0)
    y = ((X - 0.6) ** 2).sum(-1) + 0.3 * torch.sin(9 * X[:, 0])
    model = fit_gp(X, y, bounds).model
    return model, bounds, float(y.min())


def test_gen_candidates_plugs_into_optimize_acqf(acqf):
    model, bounds, best = acqf
    acq = LogExpectedImprovement(model, best_f=best, maximize=False)
    X, value = optimize_acqf(
        acq,
        bounds,
        q=1,
        num_restarts=2,
        raw_samples=64,
        gen_candidates=gen_candidates_ga,
        options={"seed": 0},
    )
    assert X.shape == (1, 4) and value.shape == ()
    ref, ref_value = optimize_acqf(acq, bounds, q=1, num_restarts=10, raw_samples=512)
    assert value >= ref_value - 0.05 * abs(ref_value)


def test_optimize_acqf_ga_polish_reaches_lbfgs(acqf):
    model, bounds, best = acqf
    acq = LogExpectedImprovement(model, best_f=best, maximize=False)
    X, value = optimize_acqf_ga(acq, bounds, 1, options=GAOptions(polish=True), seed=0)
    ref, ref_value = optimize_acqf(acq, bounds, q=1, num_restarts=10, raw_samples=512)
    assert X.shape == (1, 4)
    assert math.exp(value) >= 0.99 * math.exp(ref_value)
    with torch.no_grad():
        assert acq(X.unsqueeze(0)).item() == pytest.approx(value.item())


@pytest.mark.parametrize("sequential", [True, False])
def test_batches(acqf, sequential):
    model, bounds, best = acqf
    context = AcquisitionContext(model, model.train_inputs[0], None, best, bounds, q=3, seed=0)
    acq = build_acquisition("qei", context)
    options = GAOptions(max_generations=60)
    X, values = optimize_acqf_ga(acq, bounds, 3, options=options, seed=0, sequential=sequential)
    assert X.shape == (3, 4)
    assert values.shape == ((3,) if sequential else ())
    assert acq.X_pending is None  # restored after the greedy steps
    assert torch.cdist(X, X)[~torch.eye(3, dtype=bool)].min() > 1e-3  # distinct points


def test_polish_skips_an_acquisition_without_gradients(acqf):
    model, bounds, best = acqf
    acq = LogExpectedImprovement(model, best_f=best, maximize=False)

    class Detached(torch.nn.Module):
        def forward(self, X):
            return acq(X).detach()

    with pytest.warns(RuntimeWarning, match="GA polish skipped"):
        X, value = optimize_acqf_ga(
            Detached(), bounds, 1, options=GAOptions(polish=True, max_generations=20), seed=0
        )
    assert X.shape == (1, 4) and torch.isfinite(value)


def test_stall_window_defaults():
    # MATLAB's 50 for the bare GA and an unpolished acquisition GA; 20 once L-BFGS-B polishes.
    assert GAOptions().stall_window(polished=False) == 50
    assert GAOptions().stall_window(polished=True) == 20
    assert GAOptions(max_stall_generations=7).stall_window(polished=True) == 7


def test_polish_passes_on_other_warnings_once():
    # The polish drops L-BFGS-B's "ABNORMAL" exits only; an acquisition's own warning is
    # passed on, once per place as under Python's default filter, not once per GA call.
    bounds = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64)

    class Noisy(AcquisitionFunction):
        def forward(self, X):
            if X.requires_grad:  # only during the polish
                warnings.warn("from the acquisition", UserWarning, stacklevel=1)
            return -((X - 0.3) ** 2).sum(dim=(-1, -2))

    acq = Noisy(model=None)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("default")
        for seed in range(3):
            optimize_acqf_ga(acq, bounds, 1, options=GAOptions(max_generations=5), seed=seed)
    mine = [w for w in caught if "from the acquisition" in str(w.message)]
    assert len(mine) == 1 and mine[0].category is UserWarning


def test_stall_window_must_be_positive():
    with pytest.raises(ValueError, match="max_stall_generations"):
        GAOptions(max_stall_generations=0)


def test_the_ga_seed_reaches_the_ga_through_optimize_acqf_and_start_points_are_clamped():
    from botorch.acquisition import ExpectedImprovement
    from botorch.models import SingleTaskGP
    from botorch.optim import optimize_acqf

    from wm_bo.bo.ga import gen_candidates_ga

    g = torch.Generator().manual_seed(0)
    X = torch.rand(8, 3, generator=g, dtype=torch.float64)
    model = SingleTaskGP(X, (X**2).sum(-1, keepdim=True))
    acq = ExpectedImprovement(model, best_f=0.0, maximize=False)
    box = torch.tensor([[0.0] * 3, [1.0] * 3], dtype=torch.float64)
    start = torch.full((1, 1, 3), 0.9, dtype=torch.float64)
    options = {"max_generations": 3, "population_size": 12, "polish": False}

    def candidate(**extra):
        X, _ = optimize_acqf(
            acq,
            box,
            q=1,
            num_restarts=1,
            batch_initial_conditions=start,
            gen_candidates=gen_candidates_ga,
            options={**options, **extra},
        )
        return X

    assert not torch.equal(candidate(ga_seed=1), candidate(ga_seed=2))
    assert torch.equal(candidate(ga_seed=1), candidate(ga_seed=1))

    class Outward(AcquisitionFunction):
        # Grows without bound along x1, so a start point beyond the box's x1 = 1 face beats
        # every point inside it: kept by elitism (polish off, 3 generations), an unclamped
        # start would be the GA's answer, at x1 = 1.7.
        def forward(self, X):
            return X[..., 0].sum(dim=-1)

    outside = torch.tensor([[[1.7, -0.5, 0.5]]], dtype=torch.float64)
    X, value = gen_candidates_ga(
        outside, Outward(model=None), box[0], box[1], options={**options, "seed": 0}
    )
    assert ((X >= 0) & (X <= 1)).all(), X
    # Clamped, the start is (1, 0, 0.5): on the x1 = 1 face, the box's best, and still the
    # answer (elitism keeps it); x1 = 1 exactly shows the start got in, clamped, not dropped.
    assert X[0, 0, 0] == 1.0 and value.item() == 1.0
