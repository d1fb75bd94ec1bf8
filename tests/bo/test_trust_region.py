"""TuRBO-1's trust region: its length rule, its box, and a run that uses it."""

import math

import pytest
import torch

from wm_bo.bo import TrustRegion, minimize, recorded_hyperparameters


def values(*batches, start=(5.0,)):
    return torch.tensor([*start, *[v for b in batches for v in b]], dtype=torch.float64)


def test_length_doubles_after_successes_and_halves_after_failures():
    tr = TrustRegion(success_tolerance=2, failure_tolerance=3)
    assert tr.length(values(), 1, 1, 2) == 0.8
    # Two improving batches in a row: doubled (capped at length_max).
    assert tr.length(values([4.0], [3.0]), 1, 1, 2) == pytest.approx(1.6)
    assert tr.length(values([4.0], [3.0], [2.0], [1.0]), 1, 1, 2) == pytest.approx(1.6)
    # Three batches without improvement: halved; an improvement smaller than 1e-3 |best|
    # is none.
    assert tr.length(values([6.0], [5.0 - 1e-4], [math.nan]), 1, 1, 2) == pytest.approx(0.4)
    # A batch improves if its best point does (q = 2).
    assert tr.length(values([9.0, 1.0], [0.5, 9.0]), 1, 2, 2) == pytest.approx(1.6)


def test_length_resets_below_its_minimum_and_defaults_follow_the_tutorial():
    tr = TrustRegion(length_min=0.3, failure_tolerance=1)
    assert tr.length(values([6.0]), 1, 1, 2) == pytest.approx(0.4)
    assert tr.length(values([6.0], [6.0]), 1, 1, 2) == pytest.approx(0.8)  # 0.2 < 0.3: reset
    # failure_tolerance None: ceil(max(4 / q, d / q)); 9 dimensions, q = 1: 9 failures.
    tr = TrustRegion()
    assert tr.length(values(*[[6.0]] * 8), 1, 1, 9) == pytest.approx(0.8)
    assert tr.length(values(*[[6.0]] * 9), 1, 1, 9) == pytest.approx(0.4)
    with pytest.raises(ValueError):
        TrustRegion(length_init=2.0)
    with pytest.raises(ValueError):
        TrustRegion(success_tolerance=0)


def test_box_is_centred_on_the_best_point_shaped_by_the_lengthscales_and_clipped():
    bounds = torch.tensor([[0.0, 10.0, -1.0], [2.0, 20.0, 1.0]], dtype=torch.float64)
    X = torch.tensor([[1.0, 15.0, 0.0], [0.2, 19.5, 0.5]], dtype=torch.float64)
    y = torch.tensor([1.0, math.nan], dtype=torch.float64)
    lengthscales = torch.tensor([0.1, 0.4, 0.2], dtype=torch.float64)
    box = TrustRegion().box(X, y, bounds, lengthscales, 0.4)
    unit = (box - bounds[0]) / (bounds[1] - bounds[0])
    side = unit[1] - unit[0]
    # Sides in proportion to the lengthscales, their geometric mean the length.
    assert torch.allclose(side / side[0], lengthscales / lengthscales[0])
    assert side.prod().pow(1 / 3) == pytest.approx(0.4)
    assert torch.allclose((unit[0] + unit[1]) / 2, torch.tensor([0.5, 0.5, 0.5]).double())
    # Near a bound the box is clipped to the search box.
    y = torch.tensor([2.0, 1.0], dtype=torch.float64)
    box = TrustRegion().box(X, y, bounds, lengthscales, 0.4)
    assert (box[0] >= bounds[0]).all() and (box[1] <= bounds[1]).all()
    assert box[1, 1] == 20.0 and box[0, 0] < 0.2 < box[1, 0]


# Thompson sampling is TuRBO's own acquisition: its draw comes from torch's generator, which
# the loop seeds per batch, so a resumed run draws the same path.
@pytest.mark.parametrize("acquisition", ["logei", "ts"])
def test_a_trust_region_run_proposes_inside_its_box_and_resumes_exactly(acquisition):
    bounds = torch.tensor([[0.0] * 4, [1.0] * 4], dtype=torch.float64)

    def f(X):
        return ((X - 0.3) ** 2).sum(-1) + 0.1 * torch.sin(20 * X).sum(-1)

    tr = TrustRegion(length_init=0.2, length_min=0.1)
    run = minimize(f, bounds, n_init=6, n_iter=6, acquisition=acquisition, seed=1, trust_region=tr)
    X, y = run.X, run.y
    for k in range(6, 12):
        # Each infill point lies in the box the data before it define.
        length = tr.length(y[:k], 6, 1, 4)
        ls = torch.tensor(run.history[k].lengthscales, dtype=torch.float64)
        box = tr.box(X[:k], y[:k], bounds, ls, length)
        assert ((X[k] >= box[0] - 1e-12) & (X[k] <= box[1] + 1e-12)).all(), k
    # The same run resumed from its first 9 evaluations gives the same points (the region
    # given as a dict of its fields, as a config's table gives it).
    again = minimize(
        f,
        bounds,
        n_init=6,
        n_iter=6,
        acquisition=acquisition,
        seed=1,
        trust_region={"length_init": 0.2, "length_min": 0.1},
        X_init=X[:9],
        y_init=y[:9],
        hyperparameters_init=[None] * 6 + [recorded_hyperparameters(r) for r in run.history[6:9]],
    )
    assert torch.equal(again.X, X)
    # Without the trust region the run differs (the option is used).
    plain = minimize(f, bounds, n_init=6, n_iter=6, acquisition=acquisition, seed=1)
    assert not torch.equal(plain.X[6:], X[6:])


def test_every_global_every_th_batch_searches_the_whole_box():
    bounds = torch.tensor([[0.0] * 4, [1.0] * 4], dtype=torch.float64)

    def f(X):
        return ((X - 0.3) ** 2).sum(-1) + 0.1 * torch.sin(20 * X).sum(-1)

    tr = TrustRegion(length_init=0.1, length_min=0.05, global_every=3)
    assert [tr.is_global(b) for b in range(6)] == [False, False, True, False, False, True]
    run = minimize(f, bounds, n_init=6, n_iter=9, acquisition="logei", seed=1, trust_region=tr)
    X, y = run.X, run.y
    outside = []
    for k in range(6, 15):
        length = tr.length(y[:k], 6, 1, 4)
        ls = torch.tensor(run.history[k].lengthscales, dtype=torch.float64)
        box = tr.box(X[:k], y[:k], bounds, ls, length)
        inside = bool(((X[k] >= box[0] - 1e-12) & (X[k] <= box[1] + 1e-12)).all())
        if not tr.is_global(k - 6):
            assert inside, k
        else:
            outside.append(not inside)
    # A box of side 0.1 holds little of the unit cube: the global batches leave it.
    assert any(outside), outside
    with pytest.raises(ValueError, match="global_every"):
        TrustRegion(global_every=1)


def test_the_first_finite_batch_after_only_failures_is_a_success():
    tr = TrustRegion(success_tolerance=1, failure_tolerance=1)
    nan = math.nan
    # The same as after a finite start that it improves on: doubled, not halved.
    assert tr.length(values([5.0], start=(nan, nan, nan)), 3, 1, 2) == pytest.approx(1.6)
    assert tr.length(values([5.0], start=(9.0, 9.0, 9.0)), 3, 1, 2) == pytest.approx(1.6)
    assert tr.length(values([5.0], start=()), 0, 1, 2) == pytest.approx(1.6)
