"""Gaussian-process surrogate: ARD Matérn ``SingleTaskGP`` (5/2 by default, MATLAB ``fitrgp``).

The GP models the objective as given (minimisation); acquisitions take care of the sign.

Noise of a deterministic simulator: the noise variance is *learned*, bounded below by
``GPOptions.noise_floor`` (1e-4 in standardised units, i.e. a noise standard deviation of at
least 1 % of the standard deviation of the observations). This is the lower bound MATLAB's
``fitrgp`` uses (``SigmaLowerBound = 1e-2 * std(y)``) and BoTorch's
``MIN_INFERRED_NOISE_LEVEL``. A floor rather than a fixed tiny noise because a "deterministic"
simulator is not smooth at the scale of its integrator and failure detection, and because the
acquisition optimiser proposes near-duplicate points late in a run: an interpolating GP then
becomes ill-conditioned and chases numerical noise.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property, partial
from typing import Any, Literal, TypeGuard

import torch
from botorch.acquisition.objective import PosteriorTransform
from botorch.fit import fit_gpytorch_mll
from botorch.models import ModelListGP, SingleTaskGP
from botorch.models.transforms.input import InputTransform, Normalize, Warp
from botorch.models.transforms.outcome import Standardize
from botorch.models.utils.gpytorch_modules import (
    get_covar_module_with_dim_scaled_prior,
    get_gaussian_likelihood_with_gamma_prior,
    get_gaussian_likelihood_with_lognormal_prior,
    get_matern_kernel_with_gamma_prior,
)
from botorch.posteriors import GPyTorchPosterior, Posterior
from gpytorch.constraints import GreaterThan
from gpytorch.distributions import MultivariateNormal
from gpytorch.kernels import MaternKernel, ScaleKernel
from gpytorch.likelihoods import GaussianLikelihood
from gpytorch.means import ConstantMean
from gpytorch.mlls import ExactMarginalLogLikelihood
from gpytorch.priors import LogNormalPrior
from linear_operator.operators import DenseLinearOperator, DiagLinearOperator
from linear_operator.utils.cholesky import psd_safe_cholesky
from torch import Tensor

Prior = Literal["none", "gamma", "dim_scaled"]


class GPFitWarning(RuntimeWarning):
    """The hyperparameter fit failed and the GP fell back to default hyperparameters."""


@dataclass(frozen=True)
class GPOptions:
    """Options of the GP surrogate.

    Attributes:
        prior: Hyperparameter priors. ``"none"``: maximum likelihood, no priors (as MATLAB
            ``fitrgp``). ``"gamma"``: the classic BoTorch priors, Gamma(3, 6) on the
            lengthscales, Gamma(2, 0.15) on the outputscale, Gamma(1.1, 0.05) on the noise.
            ``"dim_scaled"``: BoTorch's default since 0.12, LogNormal(√2 + ln(d)/2, √3) on the
            lengthscales and LogNormal(-4, 1) on the noise (Hvarfner et al. 2024); the
            outputscale has no prior. Default ``"gamma"``, the prior that BO did best with
            in ``experiments/bench_gp_prior.py`` (figures: ``docs/bo.md``, section 7.3).
        noise_floor: Lower bound of the learned noise variance, in standardised output
            units (see the module docstring).
        max_iter: Iteration limit of the L-BFGS-B hyperparameter fit (scipy's default is
            15000). The log likelihood is flat along inert dimensions, where the fit can
            creep for hundreds of iterations without changing the model; 100 iterations
            reach the same marginal likelihood in a fraction of the time (figures:
            ``docs/bo.md``, sections 2 and 7.2). None: no limit.
        ftol: L-BFGS-B's tolerance on the relative reduction of the loss (the negative
            marginal log likelihood per observation) from one iteration to the next,
            scipy's ``ftol``. Its default, 2.2e-9, polishes hyperparameters far beyond what
            the acquisition can tell apart; 1e-6 ends warm-started fits in far fewer
            iterations at practically the same likelihood (figures: ``docs/bo.md``,
            section 2). None: scipy's default.
        warm_start: In :func:`~wm_bo.bo.minimize`, start each infill fit from the
            hyperparameters of the previous batch's fit instead of the initial ones (the
            prior modes, or GPyTorch's defaults without priors), as Ax's
            ``warm_start_refitting`` does. Adding a point moves the optimum little, so the
            fit takes a fraction of the iterations, and successive models tend to stay in
            one mode of the likelihood instead of each fit choosing afresh. That is also
            its risk: without a prior, the maximum likelihood at small n has degenerate
            modes (all variance as noise; one short lengthscale and the rest in the
            hundreds), and a warm start never leaves one (``docs/bo.md``, section 2).
            Default None: warm with a prior (``"gamma"``, ``"dim_scaled"``: no detectable
            change in the regret BO reaches, at a fraction of the fit time; figures and
            command: ``docs/bo.md``, section 7.4), cold without one (``"none"``). True or
            False forces it.
        input_warping: Learn a monotone warp of each input before the kernel: BoTorch's
            ``Warp``, a Kumaraswamy CDF per dimension (Snoek, Swersky, Zemel and Adams,
            "Input Warping for Bayesian Optimization of Non-Stationary Functions", ICML
            2014), with BoTorch's tutorial priors LogNormal(0, 0.75^0.5) on both
            concentrations. A stationary kernel on warped inputs can vary faster near one
            end of a variable than the other. The concentrations start at their initial
            values in every fit (a warm start sets the kernel's hyperparameters only), and
            the GA evaluates such a GP through BoTorch, not ``CachedMoments``. Default
            False: the plain normalised inputs.
        log_outcome: In :func:`~wm_bo.bo.minimize`, fit the GP (each output's, with a
            composite) to ``log f`` instead of ``f``, and take the acquisition's incumbent on
            that scale, so that EI and LB are of ``log f``. The log is monotone, so the best
            point and the trust region stay; what changes is the model: a positive objective
            whose values span a factor of several over the box (the washer's 2.9 to 14 mm)
            has its few large values weigh less on the fitted lengthscales, and the GP spends
            more of its variance on the small differences near the minimum, as the classic
            log transform of positive responses in response-surface work does (Box and Cox,
            "An Analysis of Transformations", J. R. Stat. Soc. B 26, 1964). Every finite value
            (every output's, with a composite) must be > 0: a ValueError, for ``y_init`` before
            anything is evaluated. The failure GP of ``failure_policy="exclude"`` stays a GP
            of its labels. Default False: the GP models ``f``.
        winsorize: In :func:`~wm_bo.bo.minimize`, clip the values the GP is fitted to
            (each output's, with a composite; after the log, with ``log_outcome``) at Tukey's
            upper fence of the values so far, ``q3 + 1.5 (q3 - q1)`` (quartiles as the
            nearest values below and above), as Ax's default ``Winsorize`` outcome transform
            does when minimising: a few huge values (a test function's walls, a design far
            off) then no longer set the fitted outputscale and lengthscales. Any sign of f;
            the best point and the incumbent are untouched (they lie below the fence; a
            composite's outputs are clipped no lower than the incumbent); nothing is
            clipped where the quartiles are equal (a plateau); a
            function of the values alone, so a resumed run clips the same. The failure GP of
            ``failure_policy="exclude"`` stays a GP of its labels. Default False.
        nu: Smoothness of the Matérn kernel: 2.5 (the paper's Matérn-5/2, twice
            differentiable sample paths), 1.5 (Matérn-3/2, once) or 0.5 (the exponential
            kernel, continuous only). An objective that is a max of competing parts (the
            washer's peak over time, whose largest peak changes with the design) has kinks
            where the part that sets it changes; a rougher kernel need not round them off.
            The priors stay those of ``prior``. Below 2.5 ``CachedMoments`` evaluates the
            kernel through its own forward, not its closed form for 5/2 (slower per
            acquisition call, the same posterior). Default 2.5.

    """

    prior: Prior = "gamma"
    noise_floor: float = 1e-4
    max_iter: int | None = 100
    ftol: float | None = 1e-6
    warm_start: bool | None = None
    input_warping: bool = False
    log_outcome: bool = False
    winsorize: bool = False
    nu: float = 2.5

    def __post_init__(self) -> None:
        if self.prior not in ("none", "gamma", "dim_scaled"):
            raise ValueError(f"prior must be 'none', 'gamma' or 'dim_scaled', got {self.prior!r}")
        if self.nu not in (0.5, 1.5, 2.5):
            raise ValueError(f"nu must be 0.5, 1.5 or 2.5, got {self.nu!r}")
        # In standardised units the outputs' variance is 1: a floor of 1 or more leaves the
        # GP nothing to explain (and GPyTorch's noise bounds an empty interval).
        if not (math.isfinite(self.noise_floor) and 0 <= self.noise_floor < 1):
            raise ValueError(f"noise_floor must be in [0, 1), got {self.noise_floor}")
        if self.max_iter is not None and self.max_iter < 1:
            raise ValueError(f"max_iter must be >= 1 or None, got {self.max_iter}")
        if self.ftol is not None and not (math.isfinite(self.ftol) and self.ftol > 0):
            raise ValueError(f"ftol must be finite and > 0, or None, got {self.ftol}")

    @property
    def warm_starts(self) -> bool:
        """Whether fits warm-start: ``warm_start`` if set, else whenever there is a prior."""
        return self.warm_start if self.warm_start is not None else self.prior != "none"


@dataclass(frozen=True)
class GPHyperparameters:
    """The hyperparameters a fit can start from, in model units.

    Attributes:
        lengthscales: ``d`` ARD lengthscales, in units of the unit cube.
        outputscale: Kernel variance, in standardised output units.
        noise: Noise variance, in standardised output units.

    """

    lengthscales: tuple[float, ...]
    outputscale: float
    noise: float


@dataclass(frozen=True)
class FittedGP:
    """A fitted GP and what the history records about it.

    Attributes:
        model: The fitted ``SingleTaskGP`` (in eval mode).
        ok: False when the fit failed and default hyperparameters are in use.
        fit_time_s: Wall time of the fit, seconds.

    """

    model: SingleTaskGP
    ok: bool
    fit_time_s: float

    @property
    def lengthscales(self) -> tuple[float, ...]:
        """ARD lengthscales, in units of the unit cube (inputs are normalised to the box)."""
        ls = self.model.covar_module.base_kernel.lengthscale
        return tuple(ls.detach().flatten().tolist())

    @property
    def outputscale(self) -> float:
        """Kernel variance, in standardised output units."""
        return float(self.model.covar_module.outputscale.detach())

    @property
    def noise(self) -> float:
        """Noise variance, in standardised output units."""
        return float(self.model.likelihood.noise.detach().flatten()[0])

    @property
    def hyperparameters(self) -> GPHyperparameters:
        """Lengthscales, outputscale and noise, to start another fit from."""
        return GPHyperparameters(self.lengthscales, self.outputscale, self.noise)


def _modules(d: int, options: GPOptions) -> tuple[ScaleKernel, GaussianLikelihood]:
    """Build the covariance module and likelihood for a prior choice."""
    if options.prior == "none":
        covar = ScaleKernel(MaternKernel(nu=options.nu, ard_num_dims=d))
        likelihood = GaussianLikelihood()
    elif options.prior == "gamma":
        covar = get_matern_kernel_with_gamma_prior(ard_num_dims=d)
        likelihood = get_gaussian_likelihood_with_gamma_prior()
    else:  # "dim_scaled" (GPOptions checks the name)
        # BoTorch returns a bare kernel here; the outputscale stays, as in the paper's model.
        covar = ScaleKernel(get_covar_module_with_dim_scaled_prior(d, use_rbf_kernel=False))
        likelihood = get_gaussian_likelihood_with_lognormal_prior()
    # BoTorch's builders fix ν = 5/2; GPyTorch's Matérn reads ν at every call, and the priors
    # (on the lengthscales and outputscale) do not depend on it. (A no-op for "none".)
    covar.base_kernel.nu = options.nu
    initial = max(options.noise_floor * 2, float(likelihood.noise.detach().flatten()[0]))
    likelihood.noise_covar.register_constraint(
        "raw_noise", GreaterThan(options.noise_floor, transform=None, initial_value=initial)
    )
    likelihood.noise = initial
    return covar, likelihood


def build_gp(
    X: Tensor, y: Tensor, bounds: Tensor, options: GPOptions | None = None
) -> SingleTaskGP:
    """Build an unfitted GP on the training data.

    Args:
        X: ``n x d`` training inputs, inside ``bounds``.
        y: ``n`` finite training outputs.
        bounds: ``2 x d`` box, used to normalise the inputs to the unit cube.
        options: GP options; defaults to ``GPOptions()``.

    Returns:
        A ``SingleTaskGP`` with ``ScaleKernel(MaternKernel(nu=options.nu, ard_num_dims=d))``,
        ``Normalize(d, bounds)`` inputs (``Warp`` with ``options.input_warping``) and
        ``Standardize(1)`` outputs.

    """
    options = options or GPOptions()
    d = X.shape[-1]
    covar, likelihood = _modules(d, options)
    transform: InputTransform = Normalize(d=d, bounds=bounds)
    if options.input_warping:
        # Warp normalises to the unit cube itself, then applies the learned CDFs.
        transform = Warp(
            d=d,
            indices=list(range(d)),
            bounds=bounds,
            concentration1_prior=LogNormalPrior(0.0, 0.75**0.5),
            concentration0_prior=LogNormalPrior(0.0, 0.75**0.5),
        )
    return SingleTaskGP(
        X,
        y.reshape(-1, 1),
        likelihood=likelihood,
        covar_module=covar,
        input_transform=transform,
        outcome_transform=Standardize(m=1),
    ).to(X)


def _finite_hyperparameters(model: SingleTaskGP) -> bool:
    return all(torch.isfinite(p).all() for p in model.parameters())


def _set_hyperparameters(model: SingleTaskGP, start: GPHyperparameters) -> None:
    """Set a model's lengthscales, outputscale and noise (the constant mean stays)."""
    kernel = model.covar_module
    if len(start.lengthscales) != kernel.base_kernel.lengthscale.shape[-1]:
        raise ValueError(
            f"start has {len(start.lengthscales)} lengthscales, the model "
            f"{kernel.base_kernel.lengthscale.shape[-1]}"
        )
    values = {"lengthscales": start.lengthscales, "outputscale": start.outputscale}
    if not all(math.isfinite(v) and v > 0 for v in (*start.lengthscales, start.outputscale)):
        raise ValueError(f"start hyperparameters must be finite and > 0, got {values}")
    if not (math.isfinite(start.noise) and start.noise >= 0):
        raise ValueError(f"start noise must be finite and >= 0, got {start.noise}")
    like = kernel.base_kernel.lengthscale
    # Built in the model's dtype: the start is the recorded float64 values, not a rounding.
    exact = {"dtype": like.dtype, "device": like.device}
    kernel.base_kernel.lengthscale = torch.tensor(start.lengthscales, **exact).reshape(like.shape)
    kernel.outputscale = torch.tensor(start.outputscale, **exact)
    # A noise below this model's floor (another GPOptions) is raised to the floor.
    floor = float(model.likelihood.noise_covar.raw_noise_constraint.lower_bound)
    model.likelihood.noise = torch.tensor(max(float(start.noise), floor), **exact)


def fit_gp(
    X: Tensor,
    y: Tensor,
    bounds: Tensor,
    options: GPOptions | None = None,
    *,
    seed: int = 0,
    start: GPHyperparameters | None = None,
) -> FittedGP:
    """Fit a GP by maximising the (log-prior-penalised) marginal likelihood.

    A fit that raises or ends with non-finite hyperparameters falls back to the initial
    hyperparameters (``start``, or else the prior modes, or GPyTorch's defaults without
    priors) with a ``GPFitWarning``, so a BO run goes on.

    Args:
        X: ``n x d`` training inputs, inside ``bounds``.
        y: ``n`` finite training outputs.
        bounds: ``2 x d`` box.
        options: GP options; defaults to ``GPOptions()``.
        seed: Seeds the random restarts ``fit_gpytorch_mll`` draws after a failed attempt,
            without touching the caller's global RNG state.
        start: Hyperparameters to start the optimisation from (a warm start); None: the
            initial ones. The same ``start`` floats give the same fit, bit for bit.

    Returns:
        The fitted GP with its fit status and fit time.

    """
    started = time.perf_counter()
    options = options or GPOptions()
    model = build_gp(X, y, bounds, options)
    if start is not None:
        _set_hyperparameters(model, start)
    initial_state = {k: v.clone() for k, v in model.state_dict().items()}
    ok = True
    try:
        with torch.random.fork_rng(), warnings.catch_warnings():
            torch.manual_seed(seed)
            # fit_gpytorch_mll retries and then raises; its per-attempt warnings are noise.
            warnings.simplefilter("ignore")
            mll = ExactMarginalLogLikelihood(model.likelihood, model)
            limit: dict[str, float] = {}
            if options.max_iter is not None:
                limit["maxiter"] = options.max_iter
            if options.ftol is not None:
                limit["ftol"] = options.ftol
            fit_gpytorch_mll(mll, optimizer_kwargs={"options": limit})
        ok = _finite_hyperparameters(model)
    except Exception as err:  # noqa: BLE001 - any failure of the fit must not stop the run
        ok = False
        reason = repr(err)
    else:
        reason = "non-finite hyperparameters"
    if not ok:
        warnings.warn(
            f"GP fit failed ({reason}); using the initial hyperparameters", GPFitWarning, 2
        )
        model.load_state_dict(initial_state)
    model.eval()
    return FittedGP(model=model, ok=ok, fit_time_s=time.perf_counter() - started)


class _Moments(GPyTorchPosterior):
    """A ``GPyTorchPosterior`` whose mean and variance are computed directly.

    ``mean`` and ``variance`` (what analytic acquisitions read, through ``_mean_and_sigma``
    or directly) are the marginal moments at each point. The distribution, and with it
    everything else a ``GPyTorchPosterior`` offers (``rsample``, ``quantile``, ...), is
    built on first use, exactly: for one point per batch (``q = 1``) the normal with these
    moments, otherwise the normal of the points' joint covariance (``CachedMoments.joint``).
    """

    def __init__(self, mean: Tensor, variance: Tensor, make: Callable[[], MultivariateNormal]):
        # Not GPyTorchPosterior.__init__: it needs the distribution this class defers.
        self._mean = mean
        self._variance = variance
        self._make = make
        self._device = mean.device
        self._dtype = mean.dtype
        self._is_mt = False

    @cached_property
    def distribution(self) -> MultivariateNormal:  # type: ignore[override]
        """The posterior distribution over the ``q`` points, built on first use."""
        return self._make()

    @property
    def mean(self) -> Tensor:
        """``... x q x 1`` posterior mean, units of the objective."""
        return self._mean

    @property
    def variance(self) -> Tensor:
        """``... x q x 1`` marginal posterior variance, units of the objective squared."""
        return self._variance


class _StandIn(torch.nn.Module):
    """A model's stand-in in a GA: computes plain posteriors itself, hands the rest on.

    ``posterior(X)`` with no other argument is :meth:`_own`'s to answer (None: it cannot);
    any other call, and every attribute the stand-in does not have, go to the wrapped model
    ``_model`` (set by the subclass with ``object.__setattr__``, outside the submodules).
    """

    _OWN_INDICES: tuple[list[int] | None, ...] = (None,)
    """The ``output_indices`` that ask for every output of the model."""

    def __getattr__(self, name: str) -> Any:
        # nn.Module's lookup first (parameters, buffers, submodules), then the model's.
        try:
            return super().__getattr__(name)
        except AttributeError:
            if name.startswith("__"):
                raise
            return getattr(object.__getattribute__(self, "_model"), name)

    def posterior(
        self,
        X: Tensor,
        output_indices: list[int] | None = None,
        observation_noise: bool | Tensor = False,
        posterior_transform: PosteriorTransform | None = None,
        **kwargs: Any,
    ) -> Posterior:
        """The posterior at ``... x q x d`` points, as the wrapped model gives it."""
        plain = (
            output_indices in self._OWN_INDICES
            and observation_noise is False
            and posterior_transform is None
            and not kwargs
        )
        own = self._own(X) if plain else None
        if own is not None:
            return own
        return self._model.posterior(
            X,
            output_indices=output_indices,
            observation_noise=observation_noise,
            posterior_transform=posterior_transform,
            **kwargs,
        )

    def _own(self, X: Tensor) -> Posterior | None:
        raise NotImplementedError


class CachedMoments(_StandIn):
    """Posterior moments of a fitted ``SingleTaskGP``, computed directly from a cached factor.

    BoTorch evaluates an analytic acquisition on ``b x 1 x d`` points as ``b`` separate
    one-point posteriors, each of which re-forms the covariance of the training points and
    the test point (a ``b x (n+1) x (n+1)`` kernel). Here the training Cholesky factor is
    computed once and ``b`` points cost one ``b x n`` cross-covariance: several times faster,
    the same values to rounding. Several points per batch (a Monte-Carlo acquisition's
    ``b x q x d``, pending points included) get their joint covariance the same way
    (:meth:`joint`), so their samples are the model's to rounding too. Differentiable, so it
    also serves gradient-based polishing.

    A stand-in for the model, complete as far as acquisitions can tell: ``posterior(X)``
    computes the mean and variance directly and builds anything else a posterior offers
    only when it is read (``_Moments``); a call it does not compute itself (observation
    noise, a posterior transform, output indices, other options) and every other attribute
    go to the wrapped model. :func:`supports_cached_moments` says whether a model qualifies.
    """

    def __init__(self, model: SingleTaskGP):
        super().__init__()
        train_X = model.train_inputs[0]  # transformed (unit-cube) inputs in eval mode
        y = model.train_targets
        # Everything that does not depend on the test points is read once: in a GA, the
        # per-call overhead of GPyTorch's modules (constraint transforms, lazy kernel
        # tensors, the input transform's device checks) costs more than the arithmetic.
        # The model and its kernel are kept out of the submodules on purpose: BoTorch's
        # analytic acquisitions call ``self.to(X)`` on every evaluation, which walks every
        # registered submodule: for a whole ``SingleTaskGP`` that cost more than the
        # arithmetic of a GA generation (``docs/bo.md``, section 2).
        object.__setattr__(self, "_model", model)
        object.__setattr__(self, "_kernel", model.covar_module)
        # Typed as Any: GPyTorch has no types, and torch types a submodule as Tensor | Module.
        mean_module: Any = model.mean_module
        tf: Any = model.input_transform
        outcome: Any = model.outcome_transform
        base: Any = getattr(self._kernel, "base_kernel", None)
        with torch.no_grad():
            K = self._kernel(train_X).to_dense()
            K = K + model.likelihood.noise.reshape(-1) * torch.eye(
                K.shape[-1], dtype=K.dtype, device=K.device
            )
            self._L = psd_safe_cholesky(K)
            self._prior_mean = mean_module.constant.detach().reshape(())
            self._alpha = torch.cholesky_solve(
                (y - self._prior_mean).unsqueeze(-1), self._L
            ).squeeze(-1)
            self._offset = tf.offset.detach().clone()
            self._coefficient = tf.coefficient.detach().clone()
            self._y_mean = outcome.means.detach().reshape(()).clone()
            self._y_std = outcome.stdvs.detach().reshape(()).clone()
            self._matern: tuple[Tensor, Tensor, Tensor, Tensor] | None = None
            if (
                type(self._kernel) is ScaleKernel
                and type(base) is MaternKernel
                and base.nu == 2.5
                and base.active_dims is None
                and base.lengthscale.shape == (1, train_X.shape[-1])
            ):
                # Box units -> unit cube (Normalize) -> centred -> √5 / lengthscale.
                center = train_X.mean(dim=0)
                factor = math.sqrt(5.0) / base.lengthscale.detach().reshape(-1)
                scale = factor / self._coefficient.reshape(-1)
                unit_offset = self._offset.reshape(-1) / self._coefficient.reshape(-1)
                shift = -(unit_offset + center) * factor
                outputscale = self._kernel.outputscale.detach().reshape(()).clone()
                self._matern = (scale, shift, outputscale, (train_X - center) * factor)
        self._train_X = train_X

    _OWN_INDICES = (None, [0])

    def _own(self, X: Tensor) -> Posterior:
        """The posterior at ``... x q x d`` points, as ``SingleTaskGP.posterior`` gives it.

        Mean and variance are computed here, in the units of the objective (any other
        argument than ``X`` hands the call to the model: :class:`_StandIn`).
        """
        if X.shape[-2] > 1:
            # Several points per batch (a Monte-Carlo acquisition, pending points included):
            # their joint covariance, from the same cached factor.
            mean, cov = self.joint(X)
            var = torch.diagonal(cov, dim1=-2, dim2=-1).unsqueeze(-1)
            # A linear operator, as the model's own covariance is: its root decomposition adds
            # jitter where candidates nearly coincide, where a dense Cholesky would fail.
            make = partial(MultivariateNormal, mean, DenseLinearOperator(cov))
            return _Moments(mean.unsqueeze(-1), var, make)
        mean, var = self.moments(X)
        return _Moments(mean, var, partial(self._distribution, X, mean, var))

    def moments(self, X: Tensor) -> tuple[Tensor, Tensor]:
        """Posterior mean and marginal variance at ``... x q x d`` points.

        Returns:
            ``... x q x 1`` means and variances, in the units of the objective.

        """
        shape = X.shape[:-1]
        flat = X.reshape(-1, X.shape[-1])
        if self._matern is not None:
            k, prior_var = _matern52(flat, *self._matern)
        else:
            # Normalize's transform, without its per-call module checks; Kernel.forward is
            # the dense computation that Kernel.__call__ wraps lazily.
            Z = (flat - self._offset) / self._coefficient
            k = self._kernel.forward(Z, self._train_X)
            prior_var = self._kernel.forward(Z, Z, diag=True)
        mean = self._prior_mean + k @ self._alpha
        v = torch.linalg.solve_triangular(self._L, k.transpose(-1, -2), upper=False)
        var = (prior_var - (v * v).sum(-2)).clamp_min(1e-10)
        mean = (mean * self._y_std + self._y_mean).reshape(*shape, 1)
        var = (var * self._y_std**2).reshape(*shape, 1)
        return mean, var

    def joint(self, X: Tensor) -> tuple[Tensor, Tensor]:
        """Posterior mean and covariance of the ``q`` points of each batch of ``... x q x d``.

        The same factor as :meth:`moments`: ``k(Xq, X) K^-1 k(X, Xq)`` subtracted from the
        prior covariance of the ``q`` points, all ``... x q`` at once.

        Returns:
            ``... x q`` means and ``... x q x q`` covariances, in the units of the objective.

        """
        shape, q, d = X.shape[:-2], X.shape[-2], X.shape[-1]
        flat = X.reshape(-1, d)
        if self._matern is not None:
            scale, shift, outputscale, train = self._matern
            Z = torch.addcmul(shift, flat, scale)
            k = _matern52_of(torch.cdist(Z, train), outputscale)
            Zb = Z.reshape(-1, q, d)
            # Squared distances clamped before the root, as GPyTorch does: the derivative of
            # the root at 0 (a point with itself) would be infinite.
            r = (Zb.unsqueeze(-2) - Zb.unsqueeze(-3)).pow(2).sum(-1).clamp_min(1e-30).sqrt()
            prior = _matern52_of(r, outputscale)
        else:
            Z = (flat - self._offset) / self._coefficient
            k = self._kernel.forward(Z, self._train_X)
            Zb = Z.reshape(-1, q, d)
            prior = self._kernel.forward(Zb, Zb)
        mean = self._prior_mean + k @ self._alpha  # (B q)
        v = torch.linalg.solve_triangular(self._L, k.transpose(-1, -2), upper=False)  # n x Bq
        v = v.reshape(v.shape[0], -1, q).transpose(0, 1)  # B x n x q
        cov = prior - v.transpose(-1, -2) @ v
        mean = (mean * self._y_std + self._y_mean).reshape(*shape, q)
        cov = (cov * self._y_std**2).reshape(*shape, q, q)
        return mean, cov

    def _distribution(self, X: Tensor, mean: Tensor, variance: Tensor) -> MultivariateNormal:
        """The exact posterior distribution of one point per batch: a normal of its moments."""
        return MultivariateNormal(mean.squeeze(-1), DiagLinearOperator(variance.squeeze(-1)))


class _IndependentMoments(Posterior):
    """Independent normal outputs at one point per batch: ``... x 1 x m`` means, variances.

    What a list of independent GPs gives at a single point: the outputs' joint is the product
    of their marginals, so a sample is ``mean + sqrt(variance) * z`` for standard normal
    ``z`` of the same shape (base samples of the ``... x 1 x m`` event, t-batches collapsed as
    for a ``GPyTorchPosterior``).
    """

    def __init__(self, mean: Tensor, variance: Tensor):
        self._mean = mean
        self._variance = variance

    @property
    def mean(self) -> Tensor:
        """``... x 1 x m`` posterior means."""
        return self._mean

    @property
    def variance(self) -> Tensor:
        """``... x 1 x m`` posterior variances."""
        return self._variance

    @property
    def device(self) -> torch.device:  # noqa: D102
        return self._mean.device

    @property
    def dtype(self) -> torch.dtype:  # noqa: D102
        return self._mean.dtype

    @property
    def base_sample_shape(self) -> torch.Size:  # noqa: D102
        return self._mean.shape

    @property
    def batch_range(self) -> tuple[int, int]:  # noqa: D102
        return (0, -2)

    def _extended_shape(self, sample_shape: torch.Size = torch.Size()) -> torch.Size:  # noqa: B008
        return torch.Size(sample_shape) + self._mean.shape

    def rsample_from_base_samples(self, sample_shape: torch.Size, base_samples: Tensor) -> Tensor:
        """``sample_shape x ... x 1 x m`` samples from standard normal ``base_samples``."""
        return self._mean + self._variance.sqrt() * base_samples

    def rsample(self, sample_shape: torch.Size | None = None) -> Tensor:
        """Samples drawn from torch's global generator."""
        shape = self._extended_shape(sample_shape or torch.Size([1]))
        z = torch.randn(shape, dtype=self.dtype, device=self.device)
        return self.rsample_from_base_samples(shape[: -self._mean.ndim], z)


class CachedMomentsList(_StandIn):
    """:class:`CachedMoments` of each GP of a ``ModelListGP``: the outputs at one point.

    A composite objective's acquisition (``minimize(..., composite="max")``) samples every
    output at each candidate; BoTorch's ``ModelListGP`` forms each output's posterior through
    GPyTorch, which in a GA costs about 40 times the objective's own acquisition. At one point
    per batch the outputs are independent normals of their marginal moments
    (:class:`_IndependentMoments`), which each output's cached factor gives directly. Several
    points per batch, and any other argument, go to the model list.
    """

    def __init__(self, model: Any):
        super().__init__()
        object.__setattr__(self, "_model", model)
        object.__setattr__(self, "_parts", [CachedMoments(m) for m in model.models])

    def _own(self, X: Tensor) -> Posterior | None:
        """The outputs' posterior at one point per batch; None (the model list's) for more."""
        if X.shape[-2] != 1:
            return None
        moments = [part.moments(X) for part in self._parts]
        mean = torch.cat([m for m, _ in moments], dim=-1)
        variance = torch.cat([v for _, v in moments], dim=-1)
        return _IndependentMoments(mean, variance)


def supports_cached_moments_list(model: object) -> bool:
    """True for a ``ModelListGP`` of GPs that :func:`supports_cached_moments` accepts."""
    return type(model) is ModelListGP and all(supports_cached_moments(m) for m in model.models)


def _matern52(
    X: Tensor, scale: Tensor, shift: Tensor, outputscale: Tensor, train: Tensor
) -> tuple[Tensor, Tensor]:
    """``N x n`` cross-covariance and ``N`` prior variance of ScaleKernel(Matérn-5/2).

    GPyTorch's formula, k(r) = s (1 + √5 r + 5/3 r²) exp(−√5 r) with r the
    lengthscale-scaled distance, on inputs centred at the training mean as GPyTorch centres
    them. GPyTorch re-reads the constrained hyperparameters and re-applies the input
    transform on every call, which in a GA costs more than the arithmetic; here the whole
    input map is one cached affine map, ``X * scale + shift`` (``CachedMoments``;
    ``tests/bo/test_surrogate.py`` checks that both agree). ``train`` is the training
    inputs under the same map, ``outputscale`` the kernel's.
    """
    r = torch.cdist(torch.addcmul(shift, X, scale), train)  # √5-scaled distance
    return _matern52_of(r, outputscale), outputscale.expand(X.shape[0])


def _matern52_of(r: Tensor, outputscale: Tensor) -> Tensor:
    """Matérn-5/2 covariance at √5-scaled distances ``r``: s (1 + r + r²/3) exp(−r)."""
    return (1.0 + r + r * r / 3.0) * torch.exp(-r) * outputscale


def supports_cached_moments(model: object) -> TypeGuard[SingleTaskGP]:
    """True for a single-output ``SingleTaskGP`` as :func:`build_gp` makes it, in eval mode."""
    return (
        type(model) is SingleTaskGP
        and not model.training
        and model.num_outputs == 1
        and isinstance(model.mean_module, ConstantMean)
        # getattr: a GP built without a transform has no such attribute at all.
        and type(getattr(model, "input_transform", None)) is Normalize
        and isinstance(getattr(model, "outcome_transform", None), Standardize)
        and model.train_inputs[0].ndim == 2
    )
