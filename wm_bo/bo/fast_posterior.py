"""The GA's fast posterior: a GP's mean and variance from a cached Cholesky factor.

A GA scores hundreds of points a generation; BoTorch's posterior re-reads the constrained
hyperparameters and re-applies the input transform on every call, which costs more than the
arithmetic. :class:`CachedMoments` stands in for a fitted ``SingleTaskGP`` (what
:func:`~wm_bo.bo.surrogate.build_gp` makes) and computes the posterior's moments from
quantities cached once per model; what it does not compute it takes from the model itself, so
an acquisition that reads more than the moments still gets the model's answer.

One entry point, :func:`fast_posterior`: within it an acquisition that reads the model only
through its posterior's moments (any analytic acquisition at q = 1, and the Monte-Carlo ones of
:data:`FAST_MC_ACQUISITIONS`) runs on the stand-in; any other acquisition, or any other model,
runs on BoTorch's own path. :func:`set_fast_posterior` switches it off for the process (the
values are the same to rounding: ``tests/bo/test_analytic_acquisitions.py`` compares both paths
for every acquisition it accepts).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import cached_property, partial
from typing import Any, TypeGuard

import torch
from botorch.acquisition import AcquisitionFunction
from botorch.acquisition.analytic import AnalyticAcquisitionFunction
from botorch.acquisition.logei import qLogExpectedImprovement
from botorch.acquisition.monte_carlo import (
    MCAcquisitionFunction,
    qExpectedImprovement,
    qProbabilityOfImprovement,
    qSimpleRegret,
    qUpperConfidenceBound,
)
from botorch.acquisition.objective import PosteriorTransform
from botorch.models import SingleTaskGP
from botorch.models.transforms.input import Normalize
from botorch.models.transforms.outcome import Standardize
from botorch.posteriors import GPyTorchPosterior, Posterior
from gpytorch.distributions import MultivariateNormal
from gpytorch.kernels import MaternKernel, ScaleKernel
from gpytorch.means import ConstantMean
from linear_operator.operators import DenseLinearOperator, DiagLinearOperator
from linear_operator.utils.cholesky import psd_safe_cholesky
from torch import Tensor

_ENABLED = [True]


def set_fast_posterior(enabled: bool) -> None:
    """Switch :func:`fast_posterior` on (the default) or off for this process."""
    _ENABLED[0] = bool(enabled)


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


FAST_MC_ACQUISITIONS: tuple[type[MCAcquisitionFunction], ...] = (
    qExpectedImprovement,
    qLogExpectedImprovement,
    qProbabilityOfImprovement,
    qUpperConfidenceBound,
    qSimpleRegret,
)
"""Monte-Carlo acquisitions that read the model only through ``posterior(X)``, and so run on
``CachedMoments`` (``tests/bo/test_analytic_acquisitions.py`` checks each, with pending
points). The noisy ones (``qNoisyExpectedImprovement`` and its log) cache the model's
internals and are left as they are."""


@contextmanager
def fast_posterior(acq_function: AcquisitionFunction, q: int) -> Iterator[None]:
    """Evaluate an acquisition on a ``SingleTaskGP`` through ``CachedMoments``.

    Same values to rounding, several times faster per generation; the model is restored on
    exit. ``CachedMoments`` stands in for the whole model (what it does not compute itself
    it takes from the model), so this holds for any analytic acquisition at ``q = 1``
    (``tests/bo/test_analytic_acquisitions.py`` runs every one in BoTorch) and for the
    Monte-Carlo ones of :data:`FAST_MC_ACQUISITIONS` at any ``q``. Anything else (other
    acquisitions, other models) is left as it is.
    """
    model = getattr(acq_function, "model", None)
    if not _ENABLED[0]:
        yield
        return
    analytic = q == 1 and isinstance(acq_function, AnalyticAcquisitionFunction)
    fast_mc = type(acq_function) in FAST_MC_ACQUISITIONS
    if not ((analytic or fast_mc) and supports_cached_moments(model)):
        yield
        return
    # A stand-in, not a ``Model`` subclass: Model's own properties would shadow what
    # CachedMoments takes from the model it wraps.
    acq_function.model = CachedMoments(model)  # type: ignore[assignment]
    try:
        yield
    finally:
        acq_function.model = model
