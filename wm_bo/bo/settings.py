"""One settings type for the BO loop: :class:`BOSettings`, its one validator and its fingerprint.

The ``[bo]`` table of a run config, the keyword settings of :func:`~wm_bo.bo.minimize` and a
study's wm-bo method are the same object. :func:`settings_from_table` checks a table of them
(TOML or a dict) and names the field and what is allowed in one line; ``minimize`` builds the
same object from its keyword arguments.

A run's record of its settings is :meth:`BOSettings.fingerprint`: the fields that differ from
the defaults of :data:`SETTINGS_SCHEMA`, computed, never edited by hand. A default that changes
is a new schema version (``tests/bo/test_settings.py`` holds the defaults of each version), and
a run written under an older one is migrated to the current one by the code that reads it.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import typing
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

from torch import Tensor

from wm_bo.bo.acquisition import (
    AcquisitionFactory,
    acquisition_misfit,
    available_acquisitions,
    get_acquisition,
)
from wm_bo.bo.failures import FailurePolicy
from wm_bo.bo.ga import GAOptions
from wm_bo.bo.surrogate import GPOptions
from wm_bo.bo.trust_region import TrustRegion, as_trust_region
from wm_bo.bo.validation import SettingsError, check_one_of, check_range, typed_table

SETTINGS_SCHEMA = 2
"""Version of the settings' defaults; 1 was the record written before :class:`BOSettings`
(every GA and GP option written out, optional ones left out by hand)."""

BatchStrategy = Literal["mc", "believer"]
"""How an infill batch of ``q > 1`` points is chosen (``wm_bo.bo.loop``, "Batches")."""
OptimizerName = Literal["ga", "lbfgsb"]
"""The built-in acquisition optimisers, by name."""
AcqOptimizer = Callable[..., tuple[Tensor, Tensor]]
"""``optimizer(acq_function, bounds, q, *, seed) -> (q x d candidates, values)``, the
signature of :func:`~wm_bo.bo.ga.optimize_acqf_ga` (and of ``optimize_acqf`` up to ``seed``)."""
Optimizer = OptimizerName | AcqOptimizer
InitialDesign = Literal["lhs", "centre"]
"""The initial design: the seeded Latin hypercube, or the box centre then that LHS's points
2 .. n_init (Ax's default's first point, ``CenterGenerationNode``)."""

RENAMED = {
    "acq_options": "acquisition_options",
    "ga_options": "ga",
    "gp_options": "gp",
    "centre": "initial_design='centre'",
}
"""Keyword arguments of ``minimize`` before :class:`BOSettings`, and what took their place."""

MAX_EVALUATIONS = 10_000
"""Largest ``n_init`` and ``n_iter``: an exact GP on 10 000 points holds a 10^4 x 10^4 kernel
matrix (0.8 GB of float64) and takes minutes a fit, so a larger budget would not end; 10^10 LHS
points would fail only after the run's config and header were written (numpy's out-of-memory
error)."""
MAX_BATCH = 1_000
"""Largest ``q``: every point of a batch is one more input of a joint acquisition."""
MAX_MC_SAMPLES = 2**16
"""Most Monte-Carlo samples an acquisition may take (``acquisition_options.mc_samples``)."""


@dataclass(frozen=True)
class BOSettings:
    """What :func:`~wm_bo.bo.minimize` does, besides the function, the box and the seed.

    Attributes:
        n_init: Size of the initial design.
        n_iter: Number of infill evaluations (points, not batches).
        acquisition: A registered name, ``"package.module:attribute"`` or a factory.
        acquisition_options: Keyword options of the acquisition's factory (``{"A": 2.0}``).
        q: Points per infill batch (the last batch may be smaller).
        initial_design: ``"lhs"``, or ``"centre"``: the box centre first, then the LHS's
            points 2 .. ``n_init``.
        failure_policy: ``"worst"`` or ``"exclude"`` (``wm_bo.bo.loop``'s docstring).
        optimizer: ``"ga"``, ``"lbfgsb"`` or a callable (``docs/extending.md``).
        trust_region: The search region: False for the box, True for a TuRBO-1 trust region
            with :class:`~wm_bo.bo.trust_region.TrustRegion`'s defaults, or one (or a
            mapping of its fields).
        batch_strategy: For ``q > 1``: ``"mc"`` or ``"believer"``.
        ga: GA options: a :class:`~wm_bo.bo.ga.GAOptions` or a mapping of its fields.
        gp: GP options: a :class:`~wm_bo.bo.surrogate.GPOptions` or a mapping of its fields.

    """

    n_init: int
    n_iter: int
    acquisition: str | AcquisitionFactory = "ei"
    acquisition_options: Mapping[str, Any] = field(default_factory=dict)
    q: int = 1
    initial_design: InitialDesign = "lhs"
    failure_policy: FailurePolicy = "worst"
    optimizer: Optimizer = "ga"
    trust_region: TrustRegion | Mapping[str, Any] | bool = False
    batch_strategy: BatchStrategy = "mc"
    ga: GAOptions | Mapping[str, Any] = field(default_factory=dict)
    gp: GPOptions | Mapping[str, Any] = field(default_factory=dict)

    @property
    def ga_options(self) -> GAOptions:
        """The GA options as :class:`~wm_bo.bo.ga.GAOptions`."""
        return self.ga if isinstance(self.ga, GAOptions) else GAOptions(**self.ga)

    @property
    def gp_options(self) -> GPOptions:
        """The GP options as :class:`~wm_bo.bo.surrogate.GPOptions`."""
        return self.gp if isinstance(self.gp, GPOptions) else GPOptions(**self.gp)

    @property
    def region(self) -> TrustRegion | None:
        """The trust region, or None for the whole box."""
        return as_trust_region(self.trust_region)

    def replace(self, **fields: Any) -> BOSettings:
        """A copy with ``fields`` changed (GA and GP options merged into these)."""
        for key, options in (("ga", self.ga), ("gp", self.gp)):
            if key in fields and isinstance(options, Mapping) and isinstance(fields[key], Mapping):
                fields[key] = {**options, **fields[key]}
        return dataclasses.replace(self, **fields)

    def to_table(self) -> dict[str, Any]:
        """Every field, as a settings table holds it (callables by ``module:qualname``)."""
        out: dict[str, Any] = {}
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if callable(value):
                value = _qualified_name(value)
            elif dataclasses.is_dataclass(value) and not isinstance(value, type):
                value = dataclasses.asdict(value)
            elif isinstance(value, Mapping):
                value = dict(value)
            out[f.name] = value
        return out

    def fingerprint(self) -> dict[str, Any]:
        """The settings that differ from :data:`SETTINGS_SCHEMA`'s defaults (JSON-ready).

        ``n_init`` and ``n_iter`` always; a GA or GP option that depends on another written
        as what the run does (the stall window, whether fits warm-start), so that two
        settings that run alike have one fingerprint.
        """
        out: dict[str, Any] = {"n_init": self.n_init, "n_iter": self.n_iter}
        defaults = BOSettings(self.n_init, self.n_iter)
        names = ("acquisition", "q", "initial_design", "failure_policy", "optimizer")
        for name in (*names, "batch_strategy"):
            value = getattr(self, name)
            if value != getattr(defaults, name):
                out[name] = _qualified_name(value) if callable(value) else value
        if self.acquisition_options:
            out["acquisition_options"] = dict(self.acquisition_options)
        region = self.region
        if region is not None:
            out["trust_region"] = _changed(dataclasses.asdict(region), _TR_DEFAULT) or True
        ga = _changed(_canonical_ga(self.ga_options), _canonical_ga(GAOptions()))
        gp = _changed(_canonical_gp(self.gp_options), _canonical_gp(GPOptions()))
        out.update({k: v for k, v in (("ga", ga), ("gp", gp)) if v})
        return out


_TR_DEFAULT = dataclasses.asdict(TrustRegion())


def _qualified_name(obj: Any) -> str:
    return f"{getattr(obj, '__module__', '?')}:{getattr(obj, '__qualname__', type(obj).__name__)}"


def _canonical_ga(ga: GAOptions) -> dict[str, Any]:
    return {**dataclasses.asdict(ga), "max_stall_generations": ga.stall_window(polished=ga.polish)}


def _canonical_gp(gp: GPOptions) -> dict[str, Any]:
    return {**dataclasses.asdict(gp), "warm_start": gp.warm_starts}


def _changed(values: Mapping[str, Any], defaults: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in values.items() if v != defaults.get(k)}


# --- the validator ----------------------------------------------------------------------------

TABLE_HINTS: dict[str, Any] = {
    "n_init": int,
    "n_iter": int,
    "acquisition": str,
    "acquisition_options": dict,
    "q": int,
    "initial_design": InitialDesign,
    "failure_policy": FailurePolicy,
    "optimizer": OptimizerName,
    "trust_region": bool | dict,
    "batch_strategy": BatchStrategy,
    "ga": dict,
    "gp": dict,
}
"""The keys of a settings table and the TOML types of their values."""


def check_budget(where: str, n_init: int, n_iter: int) -> None:
    """``n_init`` in [1, :data:`MAX_EVALUATIONS`], ``n_iter`` in [0, it]; ``where`` names them.

    Raises:
        SettingsError: naming the field and the range.

    """
    top = MAX_EVALUATIONS
    check_range(f"{where}.n_init", n_init, 1 <= n_init <= top, f"an integer >= 1, at most {top}")
    check_range(f"{where}.n_iter", n_iter, 0 <= n_iter <= top, f"an integer >= 0, at most {top}")


def acquisition_hints(name: str) -> dict[str, Any]:
    """Keyword options of a registered (or ``module:attribute``) factory, with their types."""
    factory = get_acquisition(name)
    fn = getattr(factory, "func", factory)
    hints = typing.get_type_hints(fn)
    params = inspect.signature(fn).parameters
    return {k: hints.get(k, Any) for k, p in params.items() if p.kind is p.KEYWORD_ONLY}


def settings_from_table(
    table: Any,
    where: str = "bo",
    *,
    dim: int,
    extra: Mapping[str, Any] | None = None,
    budget: bool = True,
) -> tuple[BOSettings, dict[str, Any]]:
    """Check a settings table and build the settings: the one validator of every caller.

    Args:
        table: Field name to value, as read from TOML.
        where: How the errors name the table (``"bo"``, ``"methods.my_ucb"``).
        dim: The number of variables (the GA's population must hold its elite).
        extra: Keys the caller checks itself, with their types (a run config's
            ``include_standard``); their values come back in the second return.
        budget: Whether ``n_init`` and ``n_iter`` are required (a method has no budget:
            ``budget=False`` leaves them at 1 and 0 unless given).

    Returns:
        The settings, and the ``extra`` keys' values that ``table`` holds.

    Raises:
        SettingsError: naming the first offending field and what is allowed.

    """
    values = typed_table(table, {**TABLE_HINTS, **(extra or {})}, where)
    own = {k: values.pop(k) for k in list(values) if k in (extra or {})}
    if budget:
        for key in ("n_init", "n_iter"):
            if key not in values:
                raise SettingsError(f"{where}.{key} is missing; it is required")
    values.setdefault("n_init", 1)
    values.setdefault("n_iter", 0)
    check_budget(where, values["n_init"], values["n_iter"])
    q = values.get("q", 1)
    check_range(f"{where}.q", q, 1 <= q <= MAX_BATCH, f"an integer in [1, {MAX_BATCH}]")
    acquisition = values.get("acquisition", "ei")
    _check_acquisition(where, acquisition)
    _check_batch(where, acquisition, q, values)
    values["acquisition_options"] = _acquisition_options(
        where, acquisition, values.get("acquisition_options", {})
    )
    for key, cls in (("ga", GAOptions), ("gp", GPOptions)):
        values[key] = typed_table(values.get(key, {}), typing.get_type_hints(cls), f"{where}.{key}")
        try:
            options = cls(**values[key])
            if isinstance(options, GAOptions):
                options.sizes(dim)  # the elite must fit the population the GA will use
        except (ValueError, TypeError) as err:
            raise SettingsError(f"{where}.{key}: {err}") from None
    if isinstance(values.get("trust_region"), dict):
        hints = typing.get_type_hints(TrustRegion)
        region = typed_table(values["trust_region"], hints, f"{where}.trust_region")
        try:
            TrustRegion(**region)
        except ValueError as err:
            raise SettingsError(f"{where}.trust_region: {err}") from None
        values["trust_region"] = region or True  # an empty table is the defaults
    return BOSettings(**values), own


def _check_acquisition(where: str, acquisition: str) -> None:
    if ":" not in acquisition:
        choices = [*available_acquisitions(), "or 'package.module:attribute'"]
        check_one_of(f"{where}.acquisition", acquisition, choices)
        return
    # "package.module:attribute": a researcher's own factory, imported here so that a typo
    # fails at load time, not after the initial design has run.
    try:
        if not callable(get_acquisition(acquisition)):
            raise TypeError("it is not callable")
        acquisition_hints(acquisition)
    except (ImportError, AttributeError, ValueError, TypeError, NameError) as err:
        raise SettingsError(
            f"{where}.acquisition = {acquisition!r} cannot be imported ({err}); allowed: "
            f"{', '.join(available_acquisitions())} or 'package.module:attribute'"
        ) from None


def _check_batch(where: str, acquisition: str, q: int, values: Mapping[str, Any]) -> None:
    strategy = values.get("batch_strategy", "mc")
    if acquisition_misfit(acquisition, q=q, believer=strategy == "believer") == "joint_batch":
        raise SettingsError(
            f"{where}.acquisition = {acquisition!r} takes one point at a time, but {where}.q = "
            f"{q} with {where}.batch_strategy = 'mc'; allowed: {where}.batch_strategy = "
            "'believer' (or q = 1)"
        )


def _acquisition_options(where: str, acquisition: str, table: Any) -> dict[str, Any]:
    options = typed_table(table, acquisition_hints(acquisition), f"{where}.acquisition_options")
    a = options.get("A")
    if acquisition in ("lb", "qlb") and a is not None and not (math.isfinite(a) and a >= 0):
        raise SettingsError(f"{where}.acquisition_options.A must be a finite number >= 0, got {a}")
    samples = options.get("mc_samples")
    if ":" not in acquisition and samples is not None:
        # Each sample is a posterior draw at every point the GA scores: 2^16 of them already
        # take GBs at a population of hundreds.
        check_range(
            f"{where}.acquisition_options.mc_samples",
            samples,
            1 <= samples <= MAX_MC_SAMPLES,
            f"an integer in [1, {MAX_MC_SAMPLES}]",
        )
    return options
