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
from dataclasses import dataclass
from typing import Literal

import torch
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms.input import Normalize
from botorch.models.transforms.outcome import Standardize
from botorch.models.utils.gpytorch_modules import (
    get_covar_module_with_dim_scaled_prior,
    get_gaussian_likelihood_with_gamma_prior,
    get_gaussian_likelihood_with_lognormal_prior,
    get_matern_kernel_with_gamma_prior,
)
from gpytorch.constraints import GreaterThan
from gpytorch.kernels import MaternKernel, ScaleKernel
from gpytorch.likelihoods import GaussianLikelihood
from gpytorch.mlls import ExactMarginalLogLikelihood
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
        log_outcome: In :func:`~wm_bo.bo.minimize`, fit the GP to ``log f`` instead of ``f``,
            and take the acquisition's incumbent on that scale, so that EI and LB are of ``log
            f``. The log is monotone, so the best point and the trust region stay; what
            changes is the model: a positive objective whose values span a factor of several
            over the box (the washer's 2.9 to 14 mm) has its few large values weigh less on
            the fitted lengthscales, and the GP spends more of its variance on the small
            differences near the minimum, as the classic log transform of positive responses
            in response-surface work does (Box and Cox, "An Analysis of Transformations", J.
            R. Stat. Soc. B 26, 1964). Every finite value must be > 0: a ValueError, for
            ``y_init`` before anything is evaluated. The failure GP of
            ``failure_policy="exclude"`` stays a GP of its labels. Default False: the GP
            models ``f``.
        winsorize: In :func:`~wm_bo.bo.minimize`, clip the values the GP is fitted to (after
            the log, with ``log_outcome``) at Tukey's upper fence of the values so far,
            ``q3 + 1.5 (q3 - q1)`` (quartiles as the nearest values below and above), as Ax's
            default ``Winsorize`` outcome transform does when minimising: a few huge values (a
            test function's walls, a design far off) then no longer set the fitted outputscale
            and lengthscales. Any sign of f; the best point and the incumbent are untouched
            (they lie below the fence); nothing is clipped where the quartiles are equal (a
            plateau); a function of the values alone, so a resumed run clips the same. The
            failure GP of ``failure_policy="exclude"`` stays a GP of its labels. Default
            False.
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
    log_outcome: bool = False
    winsorize: bool = False
    nu: float = 2.5

    @property
    def scipy_limits(self) -> dict[str, float]:
        """The fit's limits as scipy's L-BFGS-B options (``maxiter``, ``ftol``), where set."""
        limits = {"maxiter": self.max_iter, "ftol": self.ftol}
        return {k: v for k, v in limits.items() if v is not None}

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
        ``Normalize(d, bounds)`` inputs and ``Standardize(1)`` outputs.

    """
    options = options or GPOptions()
    d = X.shape[-1]
    covar, likelihood = _modules(d, options)
    return SingleTaskGP(
        X,
        y.reshape(-1, 1),
        likelihood=likelihood,
        covar_module=covar,
        input_transform=Normalize(d=d, bounds=bounds),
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
            fit_gpytorch_mll(mll, optimizer_kwargs={"options": options.scipy_limits})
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
