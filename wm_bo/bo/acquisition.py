"""Acquisition functions for minimisation and the registry that names them.

Every factory returns a BoTorch ``AcquisitionFunction`` that is to be *maximised* (BoTorch's
convention) while the objective is minimised: analytic acquisitions get ``maximize=False``,
Monte-Carlo ones a negating objective and ``best_f = -y_min``.

Built-in names (``q`` is the batch size the loop asks for):

- ``"lb"``: statistical lower bound LB(x) = μ(x) − A·σ(x), paper Eq 16, A = 2 by default.
  BoTorch's ``UpperConfidenceBound(beta=A**2, maximize=False)`` returns −LB(x); for q > 1
  ``qUpperConfidenceBound`` on the negated objective (batch LB).
- ``"ei"``: expected improvement over y_min, the best observed value, paper Eq 17
  (``ExpectedImprovement(maximize=False)``); ``qExpectedImprovement`` for q > 1.
- ``"logei"``: log of EI, same maximiser, numerically stable where EI underflows
  (``LogExpectedImprovement``); ``qLogExpectedImprovement`` for q > 1.
- ``"qlb"``, ``"qei"``, ``"qlogei"``: the Monte-Carlo versions for any q.
- ``"ts"``: Thompson sampling, one draw of the GP posterior as a function (BoTorch's
  ``PathwiseThompsonSampling``, a Matheron-rule path), negated; maximising it gives the draw's
  minimiser. TuRBO's own acquisition (Eriksson et al. 2019). q = 1; a batch takes the Kriging
  believer (``batch_strategy = "believer"``), a fresh draw per point.

A researcher adds one with :func:`register_acquisition`; see ``docs/extending.md``.
"""

from __future__ import annotations

import importlib
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from typing import Any, overload

import torch
from botorch.acquisition import (
    AcquisitionFunction,
    ExpectedImprovement,
    LogExpectedImprovement,
    UpperConfidenceBound,
    qExpectedImprovement,
    qLogExpectedImprovement,
    qUpperConfidenceBound,
)
from botorch.acquisition.objective import GenericMCObjective
from botorch.acquisition.thompson_sampling import PathwiseThompsonSampling
from botorch.exceptions.warnings import NumericsWarning
from botorch.models.model import Model
from botorch.sampling import SobolQMCNormalSampler
from torch import Tensor


@dataclass(frozen=True)
class AcquisitionContext:
    """What a factory may use to build an acquisition function.

    Attributes:
        model: The fitted GP of the objective (minimisation, units of the objective).
        train_X: ``n x d`` points the GP was fitted to, in the units of the box.
        train_y: ``n`` values the GP was fitted to (after the failed-evaluation policy).
        best_f: y_min, the best (lowest) finite observed value. With
            ``GPOptions.log_outcome``, ``model``, ``train_y`` and ``best_f`` are all of
            ``log f`` (``best_f = log y_min``).
        bounds: ``2 x d`` box.
        q: Number of points the loop will ask for jointly.
        seed: Seed for this iteration's Monte-Carlo samplers (derived from the run seed
            and the iteration, so a resumed run draws the same samples).

    """

    model: Model
    train_X: Tensor
    train_y: Tensor
    best_f: float
    bounds: Tensor
    q: int
    seed: int

    @property
    def mc_objective(self) -> GenericMCObjective:
        """The MC objective to maximise: the objective negated (BoTorch maximises)."""
        return GenericMCObjective(_negate)

    @property
    def analytic(self) -> bool:
        """Whether a closed form applies: one point."""
        return self.q == 1


AcquisitionFactory = Callable[..., AcquisitionFunction]
"""``factory(context: AcquisitionContext, **options) -> AcquisitionFunction`` (maximised)."""


@dataclass(frozen=True)
class Capabilities:
    """What an acquisition can do, declared where it is registered.

    Attributes:
        joint_batch: It scores a batch of q > 1 points jointly (``context.q``); without it a
            batch of q > 1 needs the Kriging believer (``batch_strategy="believer"``).

    """

    joint_batch: bool = True


OWN_FACTORY = Capabilities(joint_batch=True)
"""What a factory passed by itself or as ``"module:attribute"`` is taken to do: it declares
nothing, so it is trusted to read ``context.q``."""

_REGISTRY: dict[str, tuple[AcquisitionFactory, Capabilities]] = {}
"""Name to its factory and what it declared it can do (one entry, replaced together)."""


@overload
def register_acquisition(
    name: str, *, replace: bool = False, joint_batch: bool = True
) -> Callable[[AcquisitionFactory], AcquisitionFactory]: ...


@overload
def register_acquisition(
    name: str,
    factory: AcquisitionFactory,
    *,
    replace: bool = False,
    joint_batch: bool = True,
) -> AcquisitionFactory: ...


def register_acquisition(
    name: str,
    factory: AcquisitionFactory | None = None,
    *,
    replace: bool = False,
    joint_batch: bool = True,
) -> AcquisitionFactory | Callable[[AcquisitionFactory], AcquisitionFactory]:
    """Register an acquisition factory under a name, as a decorator or a plain call.

    Args:
        name: The name configs and ``minimize(acquisition=...)`` use.
        factory: ``factory(context, **options) -> AcquisitionFunction``; omitted when used
            as ``@register_acquisition("name")``.
        replace: Allow replacing a factory already registered under ``name`` (a built-in
            one included). Without it, a name that is taken is an error, so that two
            modules choosing the same name cannot silently change each other's runs.
        joint_batch: It scores q > 1 points jointly (:class:`Capabilities`).

    Returns:
        The factory (so the decorator leaves the function usable), or the decorator.

    Raises:
        ValueError: If ``name`` is taken by another factory and ``replace`` is False.

    """

    def add(fn: AcquisitionFactory) -> AcquisitionFactory:
        # Registering the very same factory twice changes nothing, so it is no conflict.
        if name in _REGISTRY and _REGISTRY[name][0] is not fn and not replace:
            raise ValueError(
                f"acquisition {name!r} is already registered; pass replace=True to replace it"
            )
        _REGISTRY[name] = (fn, Capabilities(joint_batch=joint_batch))
        return fn

    return add if factory is None else add(factory)


def capabilities(acquisition: str | AcquisitionFactory) -> Capabilities:
    """What a registered name declared; :data:`OWN_FACTORY` for anything else."""
    if isinstance(acquisition, str) and acquisition in _REGISTRY:
        return _REGISTRY[acquisition][1]
    return OWN_FACTORY


def acquisition_misfit(acquisition: str | AcquisitionFactory, *, q: int, believer: bool) -> str:
    """The capability an acquisition lacks to run so, or ``""``: the one check of them.

    Args:
        acquisition: A registered name, ``"module:attribute"`` or a factory.
        q: Points per batch.
        believer: The batch is built by the Kriging believer (one point per model).

    Returns:
        ``"joint_batch"`` (q > 1 jointly, which it cannot score) or ``""``.

    """
    can = capabilities(acquisition)
    if q > 1 and not believer and not can.joint_batch:
        return "joint_batch"
    return ""


def available_acquisitions() -> list[str]:
    """Names currently registered, sorted."""
    return sorted(_REGISTRY)


def get_acquisition(name: str) -> AcquisitionFactory:
    """Look an acquisition factory up by name.

    Args:
        name: A registered name, or ``"package.module:attribute"``, which is imported (so a
            config can name a factory in the researcher's own module without the module
            having been imported first; importing it also runs its registrations).

    Returns:
        The factory.

    Raises:
        KeyError: If the name is neither registered nor importable as ``module:attribute``.

    """
    if name in _REGISTRY:
        return _REGISTRY[name][0]
    if ":" in name:
        module, _, attribute = name.partition(":")
        return getattr(importlib.import_module(module), attribute)
    raise KeyError(f"unknown acquisition {name!r}; registered: {available_acquisitions()}")


def build_acquisition(
    acquisition: str | AcquisitionFactory,
    context: AcquisitionContext,
    options: dict[str, Any] | None = None,
) -> AcquisitionFunction:
    """Build the acquisition function for one BO iteration.

    Args:
        acquisition: A registered name, ``"module:attribute"``, or a factory.
        context: The fitted model and data of this iteration.
        options: Keyword options passed to the factory (e.g. ``{"A": 3.0}`` for ``"lb"``).

    Returns:
        An acquisition function to be maximised.

    """
    factory = get_acquisition(acquisition) if isinstance(acquisition, str) else acquisition
    return factory(context, **(options or {}))


def _negate(samples: Tensor, X: Tensor | None = None) -> Tensor:
    """MC objective for minimisation: BoTorch's MC acquisitions maximise."""
    return -samples[..., 0]


def _mc_kwargs(context: AcquisitionContext, mc_samples: int) -> dict[str, Any]:
    return {
        "sampler": SobolQMCNormalSampler(sample_shape=torch.Size([mc_samples]), seed=context.seed),
        "objective": context.mc_objective,
    }


def lower_bound(
    context: AcquisitionContext, *, A: float = 2.0, mc: bool = False, mc_samples: int = 256
) -> AcquisitionFunction:
    """Negated statistical lower bound, −LB(x) = A·σ(x) − μ(x) (paper Eq 16), to maximise.

    Args:
        context: Model and data of the iteration.
        A: Exploration weight; the paper's value is 2.
        mc: Use the Monte-Carlo batch version even for q = 1.
        mc_samples: Number of quasi-MC samples of the batch version.

    Returns:
        ``UpperConfidenceBound(beta=A**2, maximize=False)`` for q = 1, else
        ``qUpperConfidenceBound(beta=A**2)`` on the negated objective.

    """
    if not (math.isfinite(A) and A >= 0):  # beta = A**2 would turn a negative A into |A|
        raise ValueError(f"lb's A must be finite and >= 0, got {A}")
    if context.analytic and not mc:
        return UpperConfidenceBound(context.model, beta=A**2, maximize=False)
    return qUpperConfidenceBound(context.model, beta=A**2, **_mc_kwargs(context, mc_samples))


def expected_improvement(
    context: AcquisitionContext, *, log: bool = False, mc: bool = False, mc_samples: int = 256
) -> AcquisitionFunction:
    """Expected improvement over y_min (paper Eq 17), or its logarithm.

    Args:
        context: Model and data of the iteration; ``best_f`` is y_min.
        log: Return log EI (same maximiser, stable where EI underflows to 0).
        mc: Use the Monte-Carlo batch version even for q = 1.
        mc_samples: Number of quasi-MC samples of the batch version.

    Returns:
        ``(Log)ExpectedImprovement(best_f=y_min, maximize=False)`` for q = 1, else
        ``q(Log)ExpectedImprovement(best_f=-y_min)`` on the negated objective.

    """
    if context.analytic and not mc:
        if log:
            return LogExpectedImprovement(context.model, best_f=context.best_f, maximize=False)
        with warnings.catch_warnings():
            # The paper's EI is asked for by name; LogEI is one option away.
            warnings.simplefilter("ignore", NumericsWarning)
            return ExpectedImprovement(context.model, best_f=context.best_f, maximize=False)
    if log:
        return qLogExpectedImprovement(
            context.model, best_f=-context.best_f, **_mc_kwargs(context, mc_samples)
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumericsWarning)  # as above: EI asked for by name
        return qExpectedImprovement(
            context.model, best_f=-context.best_f, **_mc_kwargs(context, mc_samples)
        )


def thompson_sampling(context: AcquisitionContext) -> AcquisitionFunction:
    """Thompson sampling: one posterior draw of the objective, negated, to maximise.

    The draw is a function of ``x`` (a Matheron-rule path: random Fourier features of the
    prior plus the data's update), so the GA can maximise it like any acquisition; its
    maximiser is a sample of the posterior's minimiser. The draw is taken on the first call
    from torch's global generator, which the loop seeds per batch, so a resumed run draws the
    same one.

    Args:
        context: Model and data of the iteration (``q`` must be 1).

    Returns:
        ``PathwiseThompsonSampling`` on the negated objective: ``b x 1 x d`` -> ``b``.

    Raises:
        ValueError: If ``context.q > 1`` (the joint form sums q draws and cannot score the
            points one by one; a believer batch asks for q = 1 per point).

    """
    if context.q != 1:
        raise ValueError(
            "acquisition 'ts' takes one point at a time; for q > 1 set batch_strategy = 'believer'"
        )
    return PathwiseThompsonSampling(context.model, objective=GenericMCObjective(_negate))


register_acquisition("lb", lower_bound)
register_acquisition("qlb", partial(lower_bound, mc=True))
register_acquisition("ei", expected_improvement)
register_acquisition("qei", partial(expected_improvement, mc=True))
register_acquisition("logei", partial(expected_improvement, log=True))
register_acquisition("qlogei", partial(expected_improvement, log=True, mc=True))
# One posterior draw scores one point: a batch of draws needs the believer.
register_acquisition("ts", thompson_sampling, joint_batch=False)

__all__ = [
    "OWN_FACTORY",
    "AcquisitionContext",
    "Capabilities",
    "acquisition_misfit",
    "capabilities",
    "AcquisitionFactory",
    "available_acquisitions",
    "build_acquisition",
    "expected_improvement",
    "get_acquisition",
    "lower_bound",
    "register_acquisition",
    "thompson_sampling",
]
