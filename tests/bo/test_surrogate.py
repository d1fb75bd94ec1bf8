import math

import pytest
import torch
from botorch.models import SingleTaskGP
from botorch.models.transforms.input import Normalize
from botorch.models.transforms.outcome import Standardize
from gpytorch.kernels import MaternKernel, RBFKernel, ScaleKernel

from wm_bo.bo import (
    GPFitWarning,
    GPHyperparameters,
    GPOptions,
    build_gp,
    fit_gp,
    latin_hypercube,
    surrogate,
)
from wm_bo.bo.fast_posterior import CachedMoments, supports_cached_moments


def data(n=20, d=4, seed=0):
    bounds = torch.tensor([[-1.0] * d, [2.0] * d], dtype=torch.float64)
    X = latin_hypercube(n, bounds, seed=seed)
    y = (X**2).sum(-1) + torch.sin(3 * X[:, 0])
    return X, y, bounds


@pytest.mark.parametrize("prior", ["none", "gamma", "dim_scaled"])
def test_kernel_is_ard_matern52_with_d_lengthscales(prior):
    X, y, bounds = data(d=4)
    fit = fit_gp(X, y, bounds, GPOptions(prior=prior))
    model = fit.model
    assert fit.ok
    assert isinstance(model.covar_module, ScaleKernel)
    kernel = model.covar_module.base_kernel
    assert type(kernel) is MaternKernel and kernel.nu == 2.5
    assert kernel.ard_num_dims == 4 and kernel.lengthscale.shape == (1, 4)
    assert len(fit.lengthscales) == 4 and len(set(fit.lengthscales)) == 4  # learned per dimension
    assert isinstance(model.input_transform, Normalize)
    assert torch.equal(model.input_transform.bounds, bounds)
    assert isinstance(model.outcome_transform, Standardize)
    assert fit.noise >= 1e-4 * (1 - 1e-6)


@pytest.mark.parametrize("prior", ["none", "gamma", "dim_scaled"])
@pytest.mark.parametrize("nu", [0.5, 1.5])
def test_a_rougher_matern_is_the_documented_kernel_with_the_same_priors(nu, prior):
    X, y, bounds = data(n=15, d=3)
    fit = fit_gp(X, y, bounds, GPOptions(prior=prior, nu=nu))
    kernel = fit.model.covar_module
    assert type(kernel.base_kernel) is MaternKernel and kernel.base_kernel.nu == nu
    plain = build_gp(X, y, bounds, GPOptions(prior=prior))
    priors = {name: type(p).__name__ for name, _, p, _, _ in fit.model.named_priors()}
    assert priors == {name: type(p).__name__ for name, _, p, _, _ in plain.named_priors()}
    # The covariance by hand: s (1 + sqrt(3) r) exp(-sqrt(3) r) for 3/2, s exp(-r) for 1/2,
    # r the distance in lengthscales of the unit cube (the inputs are normalised to the box).
    U = (X - bounds[0]) / (bounds[1] - bounds[0])
    ls = kernel.base_kernel.lengthscale.detach().reshape(-1)
    r = torch.cdist(U / ls, U / ls)
    shape = (1 + math.sqrt(3) * r) * torch.exp(-math.sqrt(3) * r) if nu == 1.5 else torch.exp(-r)
    with torch.no_grad():
        K = kernel(fit.model.input_transform(X)).to_dense()
    torch.testing.assert_close(K, kernel.outputscale.detach() * shape, rtol=1e-10, atol=1e-12)
    # And the GA's cached posterior is the model's, through the kernel's own forward.
    fast = CachedMoments(fit.model)
    assert fast._matern is None
    Z = latin_hypercube(30, bounds, seed=4).unsqueeze(1)
    with torch.no_grad():
        exact, got = fit.model.posterior(Z), fast.posterior(Z)
    assert torch.allclose(got.mean, exact.mean, rtol=1e-10, atol=1e-10)
    assert torch.allclose(got.variance, exact.variance, rtol=1e-8, atol=1e-12)


# The priors GPOptions.prior documents (its docstring and docs/bo.md, "Priors"), by
# hyperparameter: (prior class, its two parameters) as functions of the dimension d. Gamma is
# (concentration, rate); LogNormal is (loc, scale) of the log.
DOCUMENTED_PRIORS = {
    "none": {},
    "gamma": {
        "lengthscale": ("GammaPrior", lambda d: (3.0, 6.0)),
        "outputscale": ("GammaPrior", lambda d: (2.0, 0.15)),
        "noise": ("GammaPrior", lambda d: (1.1, 0.05)),
    },
    "dim_scaled": {
        "lengthscale": ("LogNormalPrior", lambda d: (math.sqrt(2) + math.log(d) / 2, math.sqrt(3))),
        "noise": ("LogNormalPrior", lambda d: (-4.0, 1.0)),
    },
}


@pytest.mark.parametrize("d", [2, 5])
@pytest.mark.parametrize("prior", list(DOCUMENTED_PRIORS))
def test_each_prior_option_puts_its_documented_priors_on_the_hyperparameters(prior, d):
    X, y, bounds = data(n=8, d=d)
    model = build_gp(X, y, bounds, GPOptions(prior=prior))
    found = {name: p for name, _, p, _, _ in model.named_priors()}
    where = {
        "lengthscale": "covar_module.base_kernel.lengthscale_prior",
        "outputscale": "covar_module.outputscale_prior",
        "noise": "likelihood.noise_covar.noise_prior",
    }
    # Exactly the documented ones: no prior on a hyperparameter the table leaves bare.
    assert set(found) == {where[h] for h in DOCUMENTED_PRIORS[prior]}
    for hyper, (kind, parameters) in DOCUMENTED_PRIORS[prior].items():
        p = found[where[hyper]]
        assert type(p).__name__ == kind
        got = (p.concentration, p.rate) if kind == "GammaPrior" else (p.loc, p.scale)
        # The parameters are held in float32 (the model's .to(X) leaves them be): 1e-6
        # relative covers their rounding (2^-24), far below any difference between priors.
        for g, want in zip(got, parameters(d), strict=True):
            assert float(g) == pytest.approx(want, rel=1e-6), (hyper, kind)


def test_the_default_gp_has_the_gamma_priors():
    # The documented default ("gamma"), reached without any options, as minimize builds it.
    X, y, bounds = data(n=8, d=3)
    priors = {n: p for n, _, p, _, _ in build_gp(X, y, bounds).named_priors()}
    expected = {
        n: p for n, _, p, _, _ in build_gp(X, y, bounds, GPOptions(prior="gamma")).named_priors()
    }
    assert GPOptions().prior == "gamma" and set(priors) == set(expected) and len(priors) == 3
    for name, p in priors.items():
        assert type(p) is type(expected[name])
        assert torch.equal(p.concentration, expected[name].concentration)
        assert torch.equal(p.rate, expected[name].rate)


def test_noise_floor_is_respected():
    X, y, bounds = data()
    fit = fit_gp(X, y, bounds, GPOptions(prior="none", noise_floor=1e-2))
    assert fit.noise >= 1e-2 * (1 - 1e-6)


def test_failed_fit_falls_back_with_a_warning():
    # Conflicting values at one repeated point and no noise floor: the optimiser drives the
    # noise to 0, where the likelihood is singular and the LogNormal noise prior undefined.
    bounds = torch.tensor([[0.0] * 3, [1.0] * 3], dtype=torch.float64)
    X = torch.full((10, 3), 0.5, dtype=torch.float64)
    y = torch.linspace(0, 1, 10, dtype=torch.float64)
    with pytest.warns(GPFitWarning, match="GP fit failed"):
        fit = fit_gp(X, y, bounds, GPOptions(prior="dim_scaled", noise_floor=0.0))
    assert not fit.ok
    assert all(torch.isfinite(p).all() for p in fit.model.parameters())
    with torch.no_grad():
        assert torch.isfinite(fit.model.posterior(X[:2]).mean).all()


@pytest.mark.parametrize("prior", ["none", "gamma", "dim_scaled"])
def test_cached_moments_equal_the_posterior(prior):
    X, y, bounds = data(n=30, d=3)
    model = fit_gp(X, 10 * y + 4, bounds, GPOptions(prior=prior)).model
    assert supports_cached_moments(model)
    Z = latin_hypercube(50, bounds, seed=4).unsqueeze(1).requires_grad_(True)
    exact = model.posterior(Z)
    fast = CachedMoments(model).posterior(Z)
    assert torch.allclose(fast.mean, exact.mean, rtol=1e-10, atol=1e-10)
    assert torch.allclose(fast.variance, exact.variance, rtol=1e-8, atol=1e-12)
    # Differentiable (the GA's L-BFGS-B polish runs through it).
    (g_fast,) = torch.autograd.grad(fast.variance.sum(), Z)
    (g_exact,) = torch.autograd.grad(exact.variance.sum(), Z)
    assert torch.allclose(g_fast, g_exact, rtol=1e-6, atol=1e-10)


def test_cached_moments_of_another_kernel_equal_the_posterior():
    # Not ScaleKernel(Matérn-5/2): the generic path through the kernel's own forward.
    X, y, bounds = data(n=25, d=2)
    model = SingleTaskGP(
        X,
        y.reshape(-1, 1),
        covar_module=ScaleKernel(RBFKernel(ard_num_dims=2)),
        input_transform=Normalize(d=2, bounds=bounds),
        outcome_transform=Standardize(m=1),
    )
    model.covar_module.base_kernel.lengthscale = torch.tensor([0.3, 0.7])
    model.eval()
    assert supports_cached_moments(model)
    fast = CachedMoments(model)
    assert fast._matern is None
    Z = latin_hypercube(40, bounds, seed=5).unsqueeze(1)
    with torch.no_grad():
        exact, got = model.posterior(Z), fast.posterior(Z)
    assert torch.allclose(got.mean, exact.mean, rtol=1e-10, atol=1e-10)
    assert torch.allclose(got.variance, exact.variance, rtol=1e-8, atol=1e-12)


def test_cached_moments_stand_in_for_the_whole_posterior():
    # What an acquisition may read besides mean and variance is the model's posterior too.
    X, y, bounds = data(n=25, d=2)
    model = fit_gp(X, y, bounds).model
    fast = CachedMoments(model)
    assert fast.num_outputs == 1 and fast.batch_shape == model.batch_shape  # the model's
    one = latin_hypercube(30, bounds, seed=6).unsqueeze(1)  # 30 x 1 x 2
    three = latin_hypercube(12, bounds, seed=7).reshape(4, 3, 2)  # q = 3
    u = torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64)
    with torch.no_grad():
        for Z in (one, three):
            exact, got = model.posterior(Z), fast.posterior(Z)
            assert got.mean.shape == exact.mean.shape == (*Z.shape[:-1], 1)
            assert torch.allclose(got.variance, exact.variance, rtol=1e-8, atol=1e-12)
            covariance = got.distribution.covariance_matrix
            assert torch.allclose(covariance, exact.distribution.covariance_matrix, atol=1e-10)
            assert torch.allclose(got.quantile(u), exact.quantile(u), rtol=1e-7)
            assert got.rsample(torch.Size([5])).shape == exact.rsample(torch.Size([5])).shape
        # Arguments it does not compute itself go to the model.
        noisy = fast.posterior(one, observation_noise=True)
        assert torch.allclose(noisy.variance, model.posterior(one, observation_noise=True).variance)
        assert (noisy.variance > fast.posterior(one).variance).all()


def test_warm_start_starts_from_the_given_hyperparameters():
    X, y, bounds = data(n=30, d=3)
    cold = fit_gp(X, y, bounds, GPOptions(prior="none"))
    start = cold.hyperparameters
    # One L-BFGS-B iteration from a converged fit stays next to it; from the defaults it
    # cannot get there (the defaults are lengthscale 0.69, outputscale 0.69).
    one = GPOptions(prior="none", max_iter=1)
    near = fit_gp(X, y, bounds, one, start=start)
    far = fit_gp(X, y, bounds, one)
    gap = torch.tensor(near.lengthscales).log() - torch.tensor(start.lengthscales).log()
    assert gap.abs().max() < 0.05
    far_gap = torch.tensor(far.lengthscales).log() - torch.tensor(start.lengthscales).log()
    assert far_gap.abs().max() > 0.2
    # The same start gives the same fit, bit for bit (what an exact resume relies on).
    again = fit_gp(X, y, bounds, one, start=start)
    assert again.hyperparameters == near.hyperparameters
    with pytest.raises(ValueError, match="lengthscales"):
        fit_gp(X, y, bounds, start=GPHyperparameters((1.0, 1.0), 1.0, 1e-3))
    with pytest.raises(ValueError, match="noise"):
        fit_gp(X, y, bounds, start=GPHyperparameters(start.lengthscales, 1.0, float("nan")))
    # The start is set at full precision, not through float32.
    exact = GPHyperparameters((0.123456789012345, 1.5, 2.25), 0.987654321098765, 0.01)
    model = build_gp(X, y, bounds, GPOptions(prior="none"))
    surrogate._set_hyperparameters(model, exact)
    ls = model.covar_module.base_kernel.lengthscale.detach().flatten().tolist()
    assert abs(ls[0] - 0.123456789012345) < 1e-15
    assert abs(float(model.covar_module.outputscale) - 0.987654321098765) < 1e-15


@pytest.mark.parametrize(
    "field, value",
    [
        ("prior", "rbf"),
        ("noise_floor", -1.0),
        ("max_iter", 0),
        ("ftol", 0.0),
        ("ftol", math.inf),
        ("nu", 2.0),
    ],
)
def test_gp_options_are_checked(field, value):
    with pytest.raises(ValueError, match=field):
        GPOptions(**{field: value})


def test_warm_start_default_needs_a_prior():
    # Without a prior a warm start stays in a degenerate likelihood mode (docs/bo.md 7.4).
    assert GPOptions().warm_starts and GPOptions(prior="dim_scaled").warm_starts
    assert not GPOptions(prior="none").warm_starts
    assert GPOptions(prior="none", warm_start=True).warm_starts
    assert not GPOptions(warm_start=False).warm_starts
