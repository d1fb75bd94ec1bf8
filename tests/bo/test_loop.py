import dataclasses
import math

import pytest
import torch
from botorch.test_functions import Branin, Hartmann

from wm_bo.bo import (
    EvaluationRecord,
    GPFitWarning,
    minimize,
    recorded_hyperparameters,
    training_data,
)

TIMES = {"fit_time_s", "acq_time_s", "eval_time_s"}


def same_record(a: EvaluationRecord, b: EvaluationRecord) -> bool:
    for f in dataclasses.fields(EvaluationRecord):
        if f.name in TIMES:
            continue
        u, v = getattr(a, f.name), getattr(b, f.name)
        if isinstance(u, torch.Tensor):
            if not torch.equal(u, v):
                return False
        elif not (u == v or (isinstance(u, float) and math.isnan(u) and math.isnan(v))):
            return False
    return True


def branin():
    fn = Branin().to(torch.float64)
    return fn, fn.bounds


def random_search_regret(fn, bounds, n, seed=0, optimal_value=None):
    """Simple regret of n uniform points (failed, non-finite values ignored)."""
    g = torch.Generator().manual_seed(seed)
    unit = torch.rand(n, bounds.shape[1], generator=g, dtype=torch.float64)
    y = fn(bounds[0] + (bounds[1] - bounds[0]) * unit)
    best = float(y[torch.isfinite(y)].min())
    return best - (fn.optimal_value if optimal_value is None else optimal_value)


def median_random_regret(fn, bounds, n, optimal_value=None, seeds=21):
    """Median simple regret of random search with n points over 21 seeds (a stable yardstick)."""
    regrets = sorted(random_search_regret(fn, bounds, n, s, optimal_value) for s in range(seeds))
    return regrets[seeds // 2]


# Budgets and margins: BO's regret must be below a third of random search's median regret
# at the same budget (30 evaluations). Observed at seed 0: Branin EI ~3e-3, LB ~2e-2 (seeds
# 0-2: at most 1e-2 and 2.5e-2); Hartmann-6 EI ~0.01, LB ~0.12. Random search (median of 21
# seeds): Branin 0.50, Hartmann-6 2.0, so the margins are 6x or more.
@pytest.mark.parametrize("acquisition", ["ei", "lb"])
@pytest.mark.parametrize(("name", "n_init", "n_iter"), [("branin", 8, 22), ("hartmann6", 10, 20)])
def test_bo_beats_random_search(name, n_init, n_iter, acquisition):
    fn = (Branin() if name == "branin" else Hartmann(dim=6)).to(torch.float64)
    result = minimize(fn, fn.bounds, n_init=n_init, n_iter=n_iter, acquisition=acquisition, seed=0)
    assert result.X.shape == (n_init + n_iter, fn.dim)
    regret = result.best_y - fn.optimal_value
    random_regret = median_random_regret(fn, fn.bounds, n_init + n_iter)
    assert regret < random_regret / 3, (regret, random_regret)


def test_history_records():
    fn, bounds = branin()
    result = minimize(fn, bounds, n_init=5, n_iter=3, acquisition="lb", seed=1)
    h = result.history
    assert [r.phase for r in h] == ["initial"] * 5 + ["infill"] * 3
    assert [r.iteration for r in h] == [0] * 5 + [1, 2, 3]
    assert [r.index for r in h] == list(range(8))
    best = [r.best_so_far for r in h]
    assert best == [float(result.y[: i + 1].min()) for i in range(8)]
    assert result.best_y == best[-1] and torch.equal(result.best_x, result.X[result.best_index])
    for r in h[5:]:
        assert r.acquisition == "lb" and math.isfinite(r.acq_value)
        assert len(r.lengthscales) == 2 and r.outputscale > 0 and r.noise >= 1e-4 * 0.999
        assert r.fit_ok and r.fit_time_s > 0 and r.acq_time_s > 0 and r.eval_time_s >= 0
        assert ((r.x >= bounds[0]) & (r.x <= bounds[1])).all()


def test_same_seed_same_history_and_resume_reproduces_it():
    fn, bounds = branin()
    kwargs = dict(n_init=5, n_iter=6, q=2, acquisition="qlogei", seed=7)
    full = minimize(fn, bounds, **kwargs)
    again = minimize(fn, bounds, **kwargs)
    assert all(same_record(a, b) for a, b in zip(full.history, again.history, strict=True))
    # Resume inside the second infill batch (5 initial + 2 + 1 evaluations).
    k = 8
    hyper = [recorded_hyperparameters(r) for r in full.history[:k]]
    assert hyper[:5] == [None] * 5 and all(h is not None for h in hyper[5:])
    resumed = minimize(
        fn, bounds, X_init=full.X[:k], y_init=full.y[:k], hyperparameters_init=hyper, **kwargs
    )
    assert torch.equal(resumed.X, full.X) and torch.equal(resumed.y, full.y)
    assert [r.phase for r in resumed.history[:k]] == ["given"] * k
    assert all(
        same_record(a, b) for a, b in zip(full.history[k:], resumed.history[k:], strict=True)
    )
    with pytest.raises(ValueError, match="one entry per row"):
        minimize(
            fn, bounds, X_init=full.X[:k], y_init=full.y[:k], hyperparameters_init=[], **kwargs
        )
    # Cold fits need no hyperparameters to resume exactly.
    cold = dict(kwargs, gp={"warm_start": False})
    full_cold = minimize(fn, bounds, **cold)
    resumed_cold = minimize(fn, bounds, X_init=full_cold.X[:k], y_init=full_cold.y[:k], **cold)
    assert torch.equal(resumed_cold.X, full_cold.X)
    # Resume inside the initial design: the rest of the seeded LHS follows.
    early = minimize(fn, bounds, X_init=full.X[:3], y_init=full.y[:3], **kwargs)
    assert torch.equal(early.X, full.X)


def test_callback_can_stop_the_run():
    fn, bounds = branin()
    seen = []

    def callback(record):
        seen.append(record.index)
        if record.phase == "infill" and record.iteration == 2:
            raise StopIteration

    result = minimize(fn, bounds, n_init=4, n_iter=10, callback=callback, seed=0)
    assert seen == list(range(6)) and result.X.shape[0] == 6
    stopped = minimize(fn, bounds, n_init=4, n_iter=10, callback=lambda r: r.index < 4, seed=0)
    assert stopped.X.shape[0] == 5


def test_user_initial_design_without_values_is_evaluated():
    fn, bounds = branin()
    X0 = torch.tensor([[0.0, 5.0], [5.0, 10.0]], dtype=torch.float64)
    result = minimize(fn, bounds, n_init=4, n_iter=1, X_init=X0, seed=0)
    assert torch.equal(result.X[:2], X0)
    assert [r.phase for r in result.history] == ["initial"] * 4 + ["infill"]


def test_training_data_policies():
    X = torch.arange(8, dtype=torch.float64).reshape(4, 2)
    y = torch.tensor([1.0, float("nan"), 3.0, float("inf")], dtype=torch.float64)
    Xw, yw = training_data(X, y, "worst")
    assert torch.equal(Xw, X) and yw.tolist() == [1.0, 3.0, 3.0, 3.0]
    Xe, ye = training_data(X, y, "exclude")
    assert torch.equal(Xe, X[[0, 2]]) and ye.tolist() == [1.0, 3.0]


def failing_branin(X):
    """Branin that fails (NaN) right of x0 = 5; two of its three minima stay feasible."""
    fn = Branin().to(torch.float64)
    y = fn(X)
    return torch.where(X[:, 0] > 5.0, torch.full_like(y, float("nan")), y)


@pytest.mark.parametrize("policy", ["worst", "exclude"])
def test_failed_evaluations_do_not_poison_the_gp(policy):
    fn, bounds = branin()
    n_init, n_iter = 6, 14
    result = minimize(
        failing_branin, bounds, n_init=n_init, n_iter=n_iter, seed=0, failure_policy=policy
    )
    failed = ~torch.isfinite(result.y)
    assert failed[:n_init].any()  # the LHS hits the failing region
    assert math.isfinite(result.best_y) and result.best_x[0] <= 5.0
    infill = [r for r in result.history if r.phase == "infill"]
    assert all(r.fit_ok and math.isfinite(r.acq_value) for r in infill)
    # Against random search at the same budget on the same failing function: the median of
    # 21 seeds is ~2.3; observed BO regret at seed 0: 'worst' ~0.11, 'exclude' ~0.05.
    random = median_random_regret(failing_branin, bounds, n_init + n_iter, fn.optimal_value)
    assert result.best_y - fn.optimal_value < random / 4, (result.best_y, random)
    # Both policies keep the infill out of the failing region: 'worst' through the imputed
    # values, 'exclude' through its failure GP (observed at seed 0: 0 and 1 infill failures).
    assert failed[n_init:].sum() <= 2


def test_failed_gp_fit_warns_and_the_run_goes_on():
    # A real failing fit (as in tests/bo/test_surrogate.py): ten evaluations already made at
    # one point, with ten different values, and no noise floor. The fit drives the noise to 0,
    # where the likelihood is singular and the LogNormal noise prior undefined; the infill
    # points, each a single new point, leave that conflict in the data, so every fit fails.
    fn, bounds = branin()
    X_init = bounds.mean(dim=0).expand(10, 2).clone()
    y_init = torch.linspace(0.0, 1.0, 10, dtype=torch.float64)
    gp = {"prior": "dim_scaled", "noise_floor": 0.0}
    with pytest.warns(GPFitWarning, match="GP fit failed"):
        result = minimize(
            fn, bounds, n_init=10, n_iter=2, seed=0, X_init=X_init, y_init=y_init, gp=gp
        )
    infill = result.history[10:]
    assert len(infill) == 2 and all(r.fit_ok is False for r in infill)
    # The run went on: the fallback GP's acquisition chose real, evaluated points.
    assert all(math.isfinite(r.y) and math.isfinite(r.acq_value) for r in infill)
    assert torch.equal(result.y[10:], fn(result.X[10:]))
    assert not (result.X[10:] == X_init[0]).all(dim=-1).any()


def test_exclude_policy_with_lbfgsb_and_batches():
    # The failure mask must be finite for optimize_acqf's start selection, and pass
    # X_pending through to a batch acquisition.
    _, bounds = branin()
    for kwargs in ({"optimizer": "lbfgsb"}, {"q": 2, "acquisition": "qlogei"}):
        result = minimize(
            failing_branin, bounds, n_init=6, n_iter=2, seed=0, failure_policy="exclude", **kwargs
        )
        assert result.X.shape == (8, 2)
        assert all(math.isfinite(r.acq_value) for r in result.history[6:])


DEVICES = ["cpu"] + (["cuda"] if torch.cuda.is_available() else [])


@pytest.mark.parametrize("device", DEVICES)
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_result_has_the_dtype_and_device_of_bounds(dtype, device):
    fn = Branin().to(torch.float64)
    bounds = fn.bounds.to(dtype=dtype, device=device)
    seen = []

    def f(X):
        seen.append((X.dtype, X.device.type))
        return fn(X.to(torch.float64))  # float64 values: the result holds them as `dtype`

    kwargs = dict(n_init=5, n_iter=3, q=2, acquisition="qlogei", seed=2)
    result = minimize(f, bounds, **kwargs)
    assert set(seen) == {(dtype, device)}
    for t in (result.X, result.y, *(r.x for r in result.history)):
        assert t.dtype == dtype and t.device.type == device
    assert ((result.X >= bounds[0]) & (result.X <= bounds[1])).all()
    assert [r.y for r in result.history] == result.y.tolist()
    assert [r.best_so_far for r in result.history][-1] == result.best_y
    assert all(r.fit_ok and math.isfinite(r.acq_value) for r in result.history[5:])
    # What the result holds is all the loop knew: a resume from it is exact.
    k = 6
    hyper = [recorded_hyperparameters(r) for r in result.history[:k]]
    resumed = minimize(
        f, bounds, X_init=result.X[:k], y_init=result.y[:k], hyperparameters_init=hyper, **kwargs
    )
    assert torch.equal(resumed.X, result.X) and torch.equal(resumed.y, result.y)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"failure_policy": "skip"}, "failure_policy must be 'worst' or 'exclude'"),
        ({"optimizer": "adam"}, "optimizer must be 'ga', 'lbfgsb' or a callable"),
        ({"q": 0}, "q >= 1"),
        ({"batch_strategy": "lie"}, "batch_strategy must be 'mc' or 'believer'"),
        ({"X_init": torch.tensor([[20.0, 0.0]])}, "outside bounds"),
        ({"X_init": torch.zeros(2, 2), "y_init": torch.zeros(3)}, "one value per row"),
        ({"X_init": torch.zeros(1, 2), "hyperparameters_init": [None]}, "needs y_init"),
    ],
)
def test_bad_arguments_fail_before_anything_is_evaluated(kwargs, match):
    fn, bounds = branin()
    calls = []

    def f(X):
        calls.append(X)
        return fn(X)

    with pytest.raises(ValueError, match=match):
        minimize(f, bounds, n_init=3, n_iter=2, **{"seed": 0, **kwargs})
    assert calls == []


def test_a_kriging_believer_batch_starts_with_the_q1_point_and_spreads_out():
    fn, bounds = branin()
    common = dict(n_init=6, acquisition="ei", seed=3)
    one = minimize(fn, bounds, n_iter=1, **common)
    batch = minimize(fn, bounds, n_iter=4, q=4, batch_strategy="believer", **common)
    # Point 0 of the batch is what a q = 1 batch picks: same data, same seed, same GP.
    assert torch.equal(batch.X[6], one.X[6])
    assert [r.iteration for r in batch.history[6:]] == [1] * 4
    # Each later point maximises EI where the GP already believes the earlier ones, whose
    # variance fell to the noise: the points differ, and none is where EI was spent.
    new = batch.X[6:]
    span = bounds[1] - bounds[0]
    gaps = torch.cdist(new / span, new / span)[~torch.eye(4, dtype=torch.bool)]
    assert gaps.min() > 1e-3, new
    # Recorded acquisition values are each point's EI when it was chosen (analytic, > 0).
    assert all(r.acquisition == "ei" and r.acq_value > 0 for r in batch.history[6:])


def test_a_kriging_believer_run_resumes_inside_a_batch_exactly():
    fn, bounds = branin()
    kwargs = dict(n_init=5, n_iter=6, q=3, acquisition="logei", seed=4, batch_strategy="believer")
    full = minimize(fn, bounds, **kwargs)
    k = 7  # 5 initial + 2 of the first batch of 3
    hyper = [recorded_hyperparameters(r) for r in full.history[:k]]
    resumed = minimize(
        fn, bounds, X_init=full.X[:k], y_init=full.y[:k], hyperparameters_init=hyper, **kwargs
    )
    assert torch.equal(resumed.X, full.X) and torch.equal(resumed.y, full.y)
    assert all(
        same_record(a, b) for a, b in zip(full.history[k:], resumed.history[k:], strict=True)
    )


def test_thompson_batches_need_the_believer_and_then_draw_a_path_per_point():
    fn, bounds = branin()
    calls = []

    def counted(X):
        calls.append(X.shape[0])
        return fn(X)

    with pytest.raises(ValueError, match="'ts' takes one point at a time; for q > 1 use"):
        minimize(counted, bounds, n_init=4, n_iter=4, q=2, acquisition="ts")
    assert calls == [], "the check comes before any evaluation"
    run = minimize(
        fn, bounds, n_init=4, n_iter=4, q=2, acquisition="ts", batch_strategy="believer", seed=2
    )
    infill = run.X[4:]
    assert infill.shape == (4, 2) and torch.unique(infill, dim=0).shape[0] == 4
    assert all(r.acquisition == "ts" and math.isfinite(r.acq_value) for r in run.history[4:])


def test_log_outcome_fits_the_gp_to_log_f_and_records_f():
    fn, bounds = branin()

    def f(X):
        return fn(X) + 1.0  # > 1 everywhere; Branin spans 0.4 to 300 over its box

    logged = minimize(f, bounds, n_init=6, n_iter=5, seed=0, gp={"log_outcome": True})
    of_log = minimize(lambda X: torch.log(f(X)), bounds, n_init=6, n_iter=5, seed=0)
    # The GP of the first run saw exactly the data of the second: the same points follow.
    assert torch.equal(logged.X, of_log.X)
    # What is recorded is f itself, not its log.
    torch.testing.assert_close(logged.y, f(logged.X))
    infill = [r for r in logged.history if r.phase == "infill"]
    assert len(infill) == 5 and all(math.isfinite(r.acq_value) for r in infill)
    with pytest.raises(ValueError, match="log_outcome.*> 0"):
        minimize(lambda X: -f(X), bounds, n_init=6, n_iter=1, seed=0, gp={"log_outcome": True})


def test_log_outcome_refuses_a_given_value_at_or_below_zero_before_evaluating():
    fn, bounds = branin()
    calls = []

    def f(X):
        calls.append(X.shape[0])
        return fn(X) + 1.0

    X0 = torch.tensor([[0.0, 5.0], [5.0, 5.0]], dtype=torch.float64)
    with pytest.raises(ValueError, match="log_outcome.*> 0, got -1"):
        minimize(
            f,
            bounds,
            n_init=4,
            n_iter=2,
            X_init=X0,
            y_init=torch.tensor([3.0, -1.0], dtype=torch.float64),
            gp={"log_outcome": True},
        )
    assert calls == []


def test_log_outcome_with_a_trust_region_and_failures_resumes_exactly():
    fn, bounds = branin()
    kwargs = dict(
        n_init=6,
        n_iter=6,
        seed=2,
        q=2,
        acquisition="logei",
        trust_region=True,
        failure_policy="exclude",
        gp={"log_outcome": True},
    )

    def f(X):
        return failing_branin(X) + 1.0

    full = minimize(f, bounds, **kwargs)
    assert (~torch.isfinite(full.y)).any() and math.isfinite(full.best_y)
    hyper = [recorded_hyperparameters(r) for r in full.history[:9]]  # the warm starts
    part = minimize(
        f, bounds, X_init=full.X[:9], y_init=full.y[:9], hyperparameters_init=hyper, **kwargs
    )
    assert torch.equal(part.X, full.X)
    assert torch.equal(part.y.isnan(), full.y.isnan())
    finite = torch.isfinite(full.y)
    assert torch.equal(part.y[finite], full.y[finite])


def test_winsorize_clips_at_tukeys_fence_and_keeps_failures():
    from wm_bo.bo.outcomes import winsorized as _winsorized

    nan = float("nan")
    y = torch.tensor([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 100.0, nan], dtype=torch.float64)
    # Finite values 1..7, 100: q1 = 2 (the value at or below the 25th percentile), q3 = 7
    # (at or above the 75th), fence 7 + 1.5 * 5 = 14.5; NaN stays NaN.
    out = _winsorized(y)
    assert out[:7].tolist() == y[:7].tolist() and out[7] == 14.5 and out[8].isnan()
    assert _winsorized(torch.tensor([3.0, nan])).tolist()[0] == 3.0  # one value: no fence
    # A plateau at the minimum (q1 = q3 = 0): no spread, no fence; Tukey's would be 0 and
    # leave the GP one value.
    plateau = torch.tensor([0.0] * 10 + [1.0, 2.0], dtype=torch.float64)
    assert torch.equal(_winsorized(plateau), plateau)


def test_winsorize_fits_the_gp_to_the_clipped_values_and_records_f():
    fn, bounds = branin()  # 0.4 to 300 over the box: its corners are far above the fence
    start = minimize(fn, bounds, n_init=10, n_iter=0, seed=3)
    fence = float(_tukey_fence(start.y))
    assert (start.y > fence).any()  # the design has values to clip

    def clipped(X):
        return fn(X).clamp(max=fence)

    wins = minimize(fn, bounds, n_init=10, n_iter=1, seed=3, gp={"winsorize": True})
    of_clipped = minimize(clipped, bounds, n_init=10, n_iter=1, seed=3)
    # The first infill's GP saw the initial design clipped at its fence: the same point.
    assert torch.equal(wins.X, of_clipped.X)
    assert not torch.equal(wins.X, minimize(fn, bounds, n_init=10, n_iter=1, seed=3).X)
    torch.testing.assert_close(wins.y, fn(wins.X))  # the history records f itself


def _tukey_fence(y):
    q1 = torch.quantile(y, 0.25, interpolation="lower")
    q3 = torch.quantile(y, 0.75, interpolation="higher")
    return q3 + 1.5 * (q3 - q1)


def test_winsorize_with_failures_resumes_exactly():
    def walled(X):
        # Branin with a wall 100 times as high in its top band: values above the fence.
        return failing_branin(X) * torch.where(X[:, 1] > 11.0, 100.0, 1.0)

    kwargs = dict(n_init=6, n_iter=4, seed=1, acquisition="lb", gp={"winsorize": True})
    _, bounds = branin()
    full = minimize(walled, bounds, **kwargs)
    assert (~torch.isfinite(full.y)).any()
    # The clipping acts: without it the same seed proposes other points.
    plain = minimize(walled, bounds, **{**kwargs, "gp": {}})
    assert not torch.equal(plain.X, full.X)
    hyper = [recorded_hyperparameters(r) for r in full.history[:8]]
    part = minimize(
        walled, bounds, X_init=full.X[:8], y_init=full.y[:8], hyperparameters_init=hyper, **kwargs
    )
    assert torch.equal(part.X, full.X)
