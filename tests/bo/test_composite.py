"""Composite objectives: ``minimize(..., composite=True)``, a GP per output and the max."""

import math

import pytest
import torch

from wm_bo.bo import AcquisitionContext, build_acquisition, composite_value, minimize
from wm_bo.bo.composite import fit_outputs
from wm_bo.bo.fast_posterior import fast_posterior as _fast_moments
from wm_bo.bo.surrogate import GPOptions

BOX = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64)


def two_bowls(X: torch.Tensor) -> torch.Tensor:
    """``n x 2`` outputs: squared distances to (0.2, 0.2) and (0.8, 0.8).

    Their max is lowest where they are equal, on the kink at (0.5, 0.5): 0.18.
    """
    return torch.stack([((X - 0.2) ** 2).sum(-1), ((X - 0.8) ** 2).sum(-1)], dim=-1)


def test_the_objective_is_the_max_of_the_outputs_and_the_records_carry_them():
    result = minimize(two_bowls, BOX, n_init=5, n_iter=3, acquisition="logei", composite=True)
    assert result.Y is not None and result.Y.shape == (8, 2)
    torch.testing.assert_close(result.y, two_bowls(result.X).amax(-1), rtol=0, atol=0)
    for record, row in zip(result.history, result.Y, strict=True):
        assert record.outputs == tuple(row.tolist())
        assert record.y == max(record.outputs)
    infill = [r for r in result.history if r.phase == "infill"]
    assert all(r.lengthscales is not None and math.isfinite(r.acq_value) for r in infill)


def test_a_composite_finds_the_kink_that_one_gp_of_the_max_misses():
    # The max of two bowls has its minimum on a kink, where one smooth GP of the max is
    # wrong; a GP per bowl is exact there. Same seed, LHS and budget for both.
    runs = {
        name: minimize(f, BOX, n_init=6, n_iter=10, acquisition="logei", seed=1, composite=comp)
        for name, f, comp in (
            ("composite", two_bowls, True),
            ("one_gp", lambda X: two_bowls(X).amax(-1), False),
        )
    }
    best = {name: r.best_y for name, r in runs.items()}
    assert best["composite"] < 0.18 * 1.005  # within 0.5 % of the minimum
    assert best["one_gp"] > 0.18 * 1.02  # more than 2 % above it
    torch.testing.assert_close(runs["composite"].X[:6], runs["one_gp"].X[:6])  # same LHS


def test_a_composite_run_resumes_exactly_from_its_outputs():
    kwargs = dict(n_init=5, n_iter=5, acquisition="logei", seed=3, composite=True, q=2)
    full = minimize(two_bowls, BOX, trust_region=True, **kwargs)
    part = minimize(
        two_bowls, BOX, trust_region=True, X_init=full.X[:8], y_init=full.Y[:8], **kwargs
    )
    assert torch.equal(part.X, full.X) and torch.equal(part.y, full.y)
    assert [r.phase for r in part.history[:8]] == ["given"] * 8


def test_a_failed_point_is_nan_and_the_run_goes_on():
    def sometimes_fails(X: torch.Tensor) -> torch.Tensor:
        Y = two_bowls(X)
        Y[X[:, 0] > 0.75] = math.nan  # a region that cannot be evaluated
        return Y

    for policy in ("worst", "exclude"):
        result = minimize(
            sometimes_fails,
            BOX,
            n_init=8,
            n_iter=3,
            acquisition="logei",
            composite=True,
            failure_policy=policy,
        )
        failed = result.X[:, 0] > 0.75
        assert failed.any()  # the LHS reaches the region
        assert torch.isnan(result.y[failed]).all() and torch.isfinite(result.y[~failed]).all()
    Y = torch.tensor([[1.0, 2.0], [3.0, math.nan], [math.inf, 0.0]], dtype=torch.float64)
    assert composite_value(Y)[0] == 2.0 and composite_value(Y)[1:].isnan().all()


@pytest.mark.parametrize("name", ["logei", "ei", "lb"])
def test_the_fast_moments_of_a_model_list_give_botorchs_values(name):
    # The GA evaluates a composite's acquisition on CachedMomentsList; BoTorch's ModelListGP
    # posterior, with the same quasi-MC base samples, is the reference.
    g = torch.Generator().manual_seed(0)
    X = torch.rand(30, 3, generator=g, dtype=torch.float64)
    Y = torch.stack([((X - 0.2) ** 2).sum(-1), ((X - 0.7) ** 2).sum(-1), 0.3 * X[:, 0]], -1)
    y = Y.amax(-1)
    box = torch.stack([torch.zeros(3), torch.ones(3)]).double()
    _, model = fit_outputs(X, y, Y, box, GPOptions(), "worst", 1)
    context = AcquisitionContext(model, X, y, float(y.min()), box, 1, 7, composite=True)
    acq = build_acquisition(name, context)
    candidates = torch.rand(50, 1, 3, generator=g, dtype=torch.float64)
    with torch.no_grad():
        reference = acq(candidates)
        with _fast_moments(acq, 1):
            assert type(acq.model).__name__ == "CachedMomentsList"
            fast = acq(candidates)
    assert type(acq.model).__name__ == "ModelListGP"  # restored
    torch.testing.assert_close(fast, reference, rtol=1e-10, atol=1e-10)


def test_what_a_composite_cannot_take_is_refused_before_any_evaluation():
    calls = []

    def f(X: torch.Tensor) -> torch.Tensor:
        calls.append(X)
        return two_bowls(X)

    bad = [
        dict(composite="min"),
        dict(composite=True, acquisition="ts"),
        dict(composite=True, q=2, batch_strategy="believer"),
        dict(composite=True, X_init=BOX, y_init=torch.ones(2, dtype=torch.float64)),
    ]
    for kwargs in bad:
        with pytest.raises(ValueError):
            minimize(f, BOX, n_init=3, n_iter=1, **{"acquisition": "logei", **kwargs})
    assert calls == []
    with pytest.raises(ValueError, match="2 x m outputs"):
        minimize(lambda X: X[:, 0], BOX, n_init=2, n_iter=0, composite=True)


def test_a_record_is_fit_ok_only_if_every_outputs_fit_is(monkeypatch):
    from wm_bo.bo import surrogate

    real_fit = surrogate.fit_gpytorch_mll

    def fit_failing_for_output_0(mll, **kwargs):
        # Output 0 lies in [0, 1.3], output 1 (always the max, the recorded GP) in [10, 11.3].
        if float(mll.model.outcome_transform.means.flatten()[0]) < 5.0:
            raise RuntimeError("simulated ill-conditioned fit")
        return real_fit(mll, **kwargs)

    def shifted(X):
        out = two_bowls(X)[:, :1]
        return torch.cat([out, out + 10.0], dim=-1)

    monkeypatch.setattr(surrogate, "fit_gpytorch_mll", fit_failing_for_output_0)
    with pytest.warns(surrogate.GPFitWarning):
        result = minimize(shifted, BOX, n_init=5, n_iter=2, acquisition="logei", composite=True)
    infill = [r for r in result.history if r.phase == "infill"]
    assert len(infill) == 2 and all(r.fit_ok is False for r in infill)
    assert all(math.isfinite(r.acq_value) for r in infill)


def test_a_resume_whose_outputs_do_not_match_is_a_clear_error():
    full = minimize(two_bowls, BOX, n_init=4, n_iter=1, acquisition="logei", composite=True)
    three = torch.cat([full.Y[:3], full.Y[:3, :1]], dim=-1)  # 3 outputs; two_bowls gives 2
    with pytest.raises(ValueError, match="same number of outputs: 3 so far"):
        minimize(
            two_bowls,
            BOX,
            n_init=4,
            n_iter=1,
            acquisition="logei",
            composite=True,
            X_init=full.X[:3],
            y_init=three,
        )


def test_log_outcome_fits_each_output_to_its_log():
    def positive(X):
        return two_bowls(X) + 0.1

    kwargs = dict(n_init=5, n_iter=3, acquisition="logei", composite=True, seed=4)
    logged = minimize(positive, BOX, gp={"log_outcome": True}, **kwargs)
    of_log = minimize(lambda X: torch.log(positive(X)), BOX, **kwargs)
    assert torch.equal(logged.X, of_log.X)  # each output's GP saw the same data
    torch.testing.assert_close(logged.Y, positive(logged.X))
