import warnings

import pytest
import torch
from botorch.acquisition import (
    ExpectedImprovement,
    LogExpectedImprovement,
    UpperConfidenceBound,
    qExpectedImprovement,
    qLogExpectedImprovement,
    qUpperConfidenceBound,
)
from botorch.exceptions.warnings import NumericsWarning
from scipy.stats import norm

from wm_bo.bo import (
    AcquisitionContext,
    acquisition,
    available_acquisitions,
    build_acquisition,
    fit_gp,
    get_acquisition,
    latin_hypercube,
    register_acquisition,
)


@pytest.fixture(scope="module")
def context():
    bounds = torch.tensor([[0.0] * 3, [1.0] * 3], dtype=torch.float64)
    X = latin_hypercube(15, bounds, seed=0)
    y = ((X - 0.3) ** 2).sum(-1) + 0.2 * torch.cos(7 * X[:, 1])
    model = fit_gp(X, y, bounds).model
    return AcquisitionContext(model, X, y, float(y.min()), bounds, q=1, seed=0)


@pytest.fixture(scope="module")
def points(context):
    return latin_hypercube(64, context.bounds, seed=9)


def moments(context, X):
    with torch.no_grad():
        post = context.model.posterior(X)
    return post.mean.squeeze(-1).numpy(), post.variance.squeeze(-1).sqrt().numpy()


def test_lb_is_mean_minus_two_sigma(context, points):
    acq = build_acquisition("lb", context)
    assert isinstance(acq, UpperConfidenceBound) and not acq.maximize
    mu, sigma = moments(context, points)
    with torch.no_grad():
        value = acq(points.unsqueeze(1)).numpy()
    # The acquisition is maximised, so it is -LB.
    assert value == pytest.approx(-(mu - 2 * sigma), rel=1e-9, abs=1e-12)


def test_lb_weight_option(context, points):
    mu, sigma = moments(context, points)
    with torch.no_grad():
        value = build_acquisition("lb", context, {"A": 0.5})(points.unsqueeze(1)).numpy()
    assert value == pytest.approx(-(mu - 0.5 * sigma), rel=1e-9, abs=1e-12)


def test_ei_is_eq17(context, points):
    acq = build_acquisition("ei", context)
    assert isinstance(acq, ExpectedImprovement)
    mu, s = moments(context, points)
    z = (context.best_f - mu) / s
    eq17 = (context.best_f - mu) * norm.cdf(z) + s * norm.pdf(z)
    with torch.no_grad():
        value = acq(points.unsqueeze(1)).numpy()
    assert value == pytest.approx(eq17, rel=1e-6, abs=1e-10)
    with torch.no_grad():
        log_value = build_acquisition("logei", context)(points.unsqueeze(1)).exp().numpy()
    assert log_value == pytest.approx(eq17, rel=1e-6, abs=1e-12)


@pytest.mark.parametrize(
    ("name", "mc_name", "cls"),
    [("lb", "qlb", qUpperConfidenceBound), ("ei", "qei", qExpectedImprovement)],
)
def test_batch_versions_agree_with_analytic_at_q1(context, points, name, mc_name, cls):
    mc = build_acquisition(mc_name, context, {"mc_samples": 4096})
    assert isinstance(mc, cls)
    with torch.no_grad():
        exact = build_acquisition(name, context)(points.unsqueeze(1))
        approx = mc(points.unsqueeze(1))
    scale = exact.abs().max()
    assert (approx - exact).abs().max() < 0.03 * scale


def test_q_above_one_dispatches_to_batch_acquisitions(context):
    batch = AcquisitionContext(**{**context.__dict__, "q": 3})
    assert isinstance(build_acquisition("ei", batch), qExpectedImprovement)
    assert isinstance(build_acquisition("logei", batch), qLogExpectedImprovement)
    assert isinstance(build_acquisition("lb", batch), qUpperConfidenceBound)
    assert isinstance(build_acquisition("logei", context), LogExpectedImprovement)
    X = latin_hypercube(3, context.bounds, seed=1).unsqueeze(0)
    with torch.no_grad():
        assert build_acquisition("qlogei", batch)(X).shape == (1,)


@pytest.fixture
def registry():
    """The registry as it is; what a test registers is gone after it."""
    before = dict(acquisition._REGISTRY)
    yield
    acquisition._REGISTRY.clear()
    acquisition._REGISTRY.update(before)


def test_registry(registry):
    assert {"lb", "ei", "logei", "qlb", "qei", "qlogei"} <= set(available_acquisitions())

    @register_acquisition("test_mean")
    def mean_only(context):
        return UpperConfidenceBound(context.model, beta=0.0, maximize=False)

    assert get_acquisition("test_mean") is mean_only
    assert register_acquisition("test_mean", mean_only) is mean_only  # the same: no conflict
    assert get_acquisition("wm_bo.bo.acquisition:lower_bound") is get_acquisition("lb")
    with pytest.raises(KeyError, match="unknown acquisition"):
        get_acquisition("no_such_acquisition")


def test_a_taken_name_needs_replace(registry):
    lb = get_acquisition("lb")

    def other(context):
        return UpperConfidenceBound(context.model, beta=1.0, maximize=False)

    with pytest.raises(ValueError, match="'lb' is already registered; pass replace=True"):
        register_acquisition("lb", other)
    with pytest.raises(ValueError, match="already registered"):
        register_acquisition("ei")(other)
    assert get_acquisition("lb") is lb
    assert register_acquisition("lb", other, replace=True) is other
    assert get_acquisition("lb") is other


def test_thompson_sampling_draws_are_posterior_samples(context, points):
    """Over many draws, the values at fixed points have the posterior's mean and covariance."""
    X = points[:12]
    with torch.no_grad():
        post = context.model.posterior(X)
        mean, cov = post.mean.squeeze(-1), post.covariance_matrix
        torch.manual_seed(0)
        n = 100  # each draw builds its path (50 ms)
        draws = torch.stack([-build_acquisition("ts", context)(X.unsqueeze(1)) for _ in range(n)])
    sd = cov.diagonal().sqrt()
    # The sample mean's standard error is sd / sqrt(n); 5 of them bound 12 points' errors.
    assert ((draws.mean(0) - mean).abs() / sd).max() < 5 / n**0.5
    # A sample correlation's standard error is at most 1 / sqrt(n) = 0.1; the paths' prior is
    # a random Fourier approximation of the Matérn kernel, drawn afresh per path, which adds
    # less than that.
    sample = torch.cov(draws.T)
    assert ((sample - cov).abs() / (sd[:, None] * sd[None, :])).max() < 4 / n**0.5
    corr = cov / (sd[:, None] * sd[None, :])
    assert (corr.abs() > 0.3).sum() > 12, "the points must be correlated for this to test it"


def test_a_thompson_draw_is_one_fixed_function_and_the_seed_fixes_it(context, points):
    X = points.unsqueeze(1)
    with torch.no_grad():
        torch.manual_seed(3)
        acq = build_acquisition("ts", context)
        first, second = acq(X), acq(X)
        torch.manual_seed(3)
        again = build_acquisition("ts", context)(X)
        torch.manual_seed(4)
        other = build_acquisition("ts", context)(X)
    assert torch.equal(first, second) and torch.equal(first, again)
    assert not torch.allclose(first, other)


def test_thompson_sampling_takes_one_point_at_a_time(context):
    batch = AcquisitionContext(**{**context.__dict__, "q": 2})
    with pytest.raises(ValueError, match="one point at a time; for q > 1 set batch_strategy"):
        build_acquisition("ts", batch)


def test_a_negative_lower_bound_weight_is_refused():
    from botorch.models import SingleTaskGP

    from wm_bo.bo import AcquisitionContext, build_acquisition

    X = torch.rand(6, 2, dtype=torch.float64)
    model = SingleTaskGP(X, X.sum(-1, keepdim=True))
    context = AcquisitionContext(
        model, X, X.sum(-1), 0.0, torch.tensor([[0.0, 0.0], [1.0, 1.0]]), 1, 0
    )
    with pytest.raises(ValueError, match="A must be finite and >= 0"):
        build_acquisition("lb", context, {"A": -2.0})


@pytest.mark.parametrize("q", [1, 2])
def test_ei_asked_for_by_name_does_not_warn_that_logei_exists(context, q):
    """BoTorch warns on every EI it builds that LogEI is better behaved; the paper's EI is
    asked for by name, with LogEI one option away, so once per infill would be noise."""
    batch = AcquisitionContext(**{**context.__dict__, "q": q})
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        build_acquisition("ei", batch)
    assert not [w for w in caught if issubclass(w.category, NumericsWarning)]


def test_an_acquisition_declares_what_it_can_do_and_minimize_and_a_config_check_it():
    import math

    import pytest
    import torch

    from wm_bo.bo import acquisition, capabilities, minimize, register_acquisition
    from wm_bo.bo.acquisition import expected_improvement
    from wm_bo.experiment.config import ConfigError, check_bo_fields

    before = dict(acquisition._REGISTRY)
    try:
        register_acquisition("one_at_a_time", expected_improvement, joint_batch=False)
        assert not capabilities("one_at_a_time").joint_batch
        assert capabilities("ei").joint_batch and capabilities("ts").joint_batch is False
        bounds = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64)

        def f(X):
            return (X - 0.3).pow(2).sum(-1)

        with pytest.raises(ValueError, match="takes one point at a time"):
            minimize(f, bounds, n_init=3, n_iter=2, acquisition="one_at_a_time", q=2)
        with pytest.raises(ConfigError, match="one_at_a_time' takes one point at a time"):
            check_bo_fields("bo", {"acquisition": "one_at_a_time", "q": 2})
        # With the believer each point is scored alone: allowed, and it runs.
        result = minimize(
            f, bounds, n_init=3, n_iter=2, acquisition="one_at_a_time", q=2,
            batch_strategy="believer", ga={"population_size": 20, "polish": False},
        )  # fmt: skip
        assert result.X.shape == (5, 2) and math.isfinite(float(result.best_y))
    finally:
        acquisition._REGISTRY.clear()
        acquisition._REGISTRY.update(before)
