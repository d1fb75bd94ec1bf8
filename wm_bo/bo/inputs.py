"""The arguments of :func:`~wm_bo.bo.minimize`, checked once, in the forms the loop uses.

Modelled on BoTorch's ``OptimizeAcqfInputs``: :class:`MinimizeInputs` holds ``minimize``'s
arguments as given and checks them on construction, so that the loop checks nothing; its
properties are their converted forms.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, get_args

import torch
from torch import Tensor

from wm_bo.bo.acquisition import AcquisitionFactory, acquisition_misfit
from wm_bo.bo.ga import GAOptions
from wm_bo.bo.outcomes import log_of
from wm_bo.bo.settings import BatchStrategy, BOSettings, FailurePolicy, OptimizerName
from wm_bo.bo.surrogate import GPHyperparameters, GPOptions
from wm_bo.bo.trust_region import TrustRegion


def options_of(cls: type, options: Any) -> Any:
    """``options`` as a ``cls`` (GA or GP options): given as one, a mapping of its fields or None.

    Raises:
        TypeError: For anything else.

    """
    if options is None or isinstance(options, cls):
        return options or cls()
    if isinstance(options, Mapping):
        return cls.from_mapping(options) if hasattr(cls, "from_mapping") else cls(**options)
    raise TypeError(f"expected {cls.__name__}, a mapping or None, got {type(options).__name__}")


def held(t: Tensor, dtype: torch.dtype) -> Tensor:
    """Float64 values as ``dtype`` holds them (no change for float64)."""
    return t.to(dtype).to(torch.float64)


@dataclass(frozen=True)
class MinimizeInputs:
    """The arguments of :func:`~wm_bo.bo.minimize` (see there), checked on construction.

    Raises:
        ValueError: On construction, if the bounds are not a ``2 x d`` box with upper >
            lower, a count or the seed is out of range, ``X_init`` leaves the box,
            ``y_init`` or ``hyperparameters_init`` do not have one entry per row of
            ``X_init``, ``hyperparameters_init`` comes without ``y_init``, or
            ``initial_design``, ``failure_policy``, ``optimizer`` or ``batch_strategy`` is
            not known, a one-point acquisition (``"ts"``) is asked for Monte-Carlo batches
            of q > 1, or ``y_init`` holds a finite value <= 0 with
            ``GPOptions.log_outcome``.
        TypeError: On construction, if the GA or GP options are neither options, a mapping
            nor None.

    """

    f: Callable[[Tensor], Any]
    bounds: Tensor
    settings: BOSettings
    seed: int = 0
    callback: Callable[[Any], bool | None] | None = None
    X_init: Tensor | None = None
    y_init: Tensor | None = None
    hyperparameters_init: Sequence[GPHyperparameters | None] | None = None

    def __post_init__(self) -> None:
        box = self.box
        if box.ndim != 2 or box.shape[0] != 2 or not (box[1] > box[0]).all():
            raise ValueError("bounds must be a 2 x d tensor with upper > lower in every column")
        self._check_settings()
        _ = self.ga, self.gp  # converted now, so that bad options fail here
        X = self.X_given
        if X is None:
            return
        if ((X < box[0]) | (X > box[1])).any():
            raise ValueError("X_init has points outside bounds")
        if self.y_init is None:
            if self.hyperparameters_init is not None:
                raise ValueError("hyperparameters_init needs y_init (evaluated points)")
            return
        if self.y_given is None or self.y_given.numel() != X.shape[0]:
            raise ValueError("y_init must have one value per row of X_init")
        if len(self.hyper_given) != X.shape[0]:
            raise ValueError("hyperparameters_init must have one entry per row of X_init")
        if self.gp.log_outcome:
            log_of(self.y_given)  # raises for a value <= 0 now, before anything is evaluated

    def _check_settings(self) -> None:
        s = self.settings
        if s.initial_design not in ("lhs", "centre"):
            raise ValueError(f"initial_design must be 'lhs' or 'centre', got {s.initial_design!r}")
        if s.n_init < 0 or s.n_iter < 0 or s.q < 1 or self.seed < 0:
            raise ValueError("n_init and n_iter must be >= 0, q >= 1 and seed >= 0")
        if s.failure_policy not in get_args(FailurePolicy):
            raise ValueError(
                f"failure_policy must be 'worst' or 'exclude', got {s.failure_policy!r}"
            )
        if s.batch_strategy not in get_args(BatchStrategy):
            raise ValueError(f"batch_strategy must be 'mc' or 'believer', got {s.batch_strategy!r}")
        believer = s.batch_strategy == "believer"
        if acquisition_misfit(s.acquisition, q=s.q, believer=believer) == "joint_batch":
            raise ValueError(
                f"acquisition {s.acquisition!r} takes one point at a time; for q > 1 use "
                "batch_strategy='believer'"
            )
        if not (callable(s.optimizer) or s.optimizer in get_args(OptimizerName)):
            raise ValueError(f"optimizer must be 'ga', 'lbfgsb' or a callable, got {s.optimizer!r}")

    @cached_property
    def dtype(self) -> torch.dtype:
        """Dtype of the points ``f`` gets and of the result: the bounds', float64 if integer."""
        given = torch.as_tensor(self.bounds)
        return given.dtype if given.is_floating_point() else torch.float64

    @cached_property
    def box(self) -> Tensor:
        """``2 x d`` bounds in float64, on their device (the GP's and the GA's box)."""
        return torch.as_tensor(self.bounds).to(torch.float64)

    @cached_property
    def ga(self) -> GAOptions:
        """The GA options as ``GAOptions``."""
        return options_of(GAOptions, self.settings.ga)

    @cached_property
    def gp(self) -> GPOptions:
        """The GP options as ``GPOptions``."""
        return options_of(GPOptions, self.settings.gp)

    @property
    def total(self) -> int:
        """The budget: ``n_init + n_iter`` evaluations."""
        return self.settings.n_init + self.settings.n_iter

    @property
    def acquisition(self) -> str | AcquisitionFactory:  # noqa: D102 - the settings' field
        return self.settings.acquisition

    @property
    def believer(self) -> bool:
        """Whether a batch is built by the Kriging believer."""
        return self.settings.batch_strategy == "believer"

    @cached_property
    def trust_region(self) -> TrustRegion | None:
        """The search region's trust region, or None for the whole box."""
        return self.settings.region

    @cached_property
    def acq_name(self) -> str:
        """The name the history records for the acquisition."""
        acq = self.acquisition
        return acq if isinstance(acq, str) else getattr(acq, "__name__", type(acq).__name__)

    @cached_property
    def X_given(self) -> Tensor | None:
        """``k x d`` float64 ``X_init`` as ``dtype`` holds it, on the box's device."""
        if self.X_init is None:
            if self.settings.initial_design != "centre" or self.settings.n_init == 0:
                return None
            return held(self.box.mean(dim=0, keepdim=True), self.dtype)  # evaluated first
        X = torch.as_tensor(self.X_init, dtype=torch.float64, device=self.box.device)
        return held(X.reshape(-1, self.box.shape[-1]), self.dtype)

    @cached_property
    def y_given(self) -> Tensor | None:
        """``k`` float64 ``y_init`` as ``dtype`` holds it; None: ``X_init`` is evaluated."""
        if self.X_init is None or self.y_init is None:
            return None
        y = torch.as_tensor(self.y_init, dtype=torch.float64, device=self.box.device)
        return held(y.reshape(-1), self.dtype)

    @cached_property
    def hyper_given(self) -> list[GPHyperparameters | None]:
        """Per given point its recorded hyperparameters (all None if none were given)."""
        if self.hyperparameters_init is not None:
            return list(self.hyperparameters_init)
        return [None] * (0 if self.X_given is None else self.X_given.shape[0])
