"""Experiment configs: TOML files, loaded and validated strictly.

A config names everything a case study depends on; an unknown key, a value of the wrong type
or out of range is a :class:`ConfigError` whose message names the file, the key and what is
allowed. Layout (every table and key optional unless marked)::

    name = "case1_5dv_ei"            # required
    description = "..."
    seed = 0                         # integer >= 0; the CLI's --seed overrides it
    imports = ["mylab.acq"]          # modules imported first (the config's folder on the
                                     # Python path): an acquisition that registers itself

    [design]
    dvs = "5dv"                      # a subset name or a list of DV names (required)
    fixed = { W = 1000.0 }           # values of DVs that are not varied (default nominal)

    [bo]
    n_init = 20                      # LHS points (required)
    n_iter = 50                      # infill evaluations (required)
    acquisition = "ei"               # registered in wm_bo.bo (lb, ei, logei, qei, ...) or
                                     # "package.module:attribute", your own factory
    q = 1                            # points per infill batch
    batch_strategy = "mc"            # q > 1: "mc" (joint Monte-Carlo acquisition) or
                                     # "believer" (Kriging believer; wm_bo.bo.loop docstring)
    include_standard = false         # does iteration 0 (the standard design) train the GP?
    failure_policy = "worst"         # GP stand-in for failed runs: "worst" or "exclude"
    optimizer = "ga"                 # acquisition optimiser: "ga" or "lbfgsb"
    trust_region = false             # maximise the acquisition in a TuRBO-1 trust region
                                     # around the best point (wm_bo.bo.TrustRegion): true
                                     # for its defaults, or a table of its fields,
                                     # { failure_tolerance = 4, length_init = 0.4, ... }
    composite = false                # model each time window's peak, not their max
                                     # (wm_bo.bo.composite, docs/bo.md)
    [bo.acquisition_options]         # keyword options of the acquisition (A = 2.0 for lb)
    [bo.ga]                          # wm_bo.bo.GAOptions fields (population_size = 50, ...)
    [bo.gp]                          # wm_bo.bo.GPOptions fields (prior = "gamma", ...)

    [simulation]                     # fields of SimulationSettings and SolverSettings
    duration = 120.0                 # s
    timestep = 0.004                 # s (default: the simulator's converged setting)
    integrator = "rk4"               # (default: idem)
    max_displacement_mm = 50.0       # ... and the simulator's other scalar settings

    [model]                          # scalar fields of WasherParameters (damping_unit = ...)

    [evaluator]
    kind = "process"                 # "serial", "process" (local cores) or "dask"
    workers = 0                      # 0: every available core
    address = ""                     # Dask scheduler, "tcp://host:port" ("" for a local
                                     # cluster); the CLI's --scheduler sets it and kind
    retries = 1                      # retries of an evaluation whose worker died
    timeout_s = 0.0                  # stop an evaluation past this (s); 0: automatic,
                                     # wm_bo.objective.default_timeout_s (60 s for 120 s runs)

The evaluator changes where simulations run, not what they give: it is not part of the
settings a resumed run must match. ``retries`` and ``timeout_s`` apply to ``process`` and
``dask`` (a ``serial`` run is its own worker).

``include_standard`` defaults to false: the paper's BO "starts with 20 training data obtained
through the LHS", and the standard design appears only as iteration 0 of its traces.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import re
import sys
import types
import typing
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

if sys.version_info >= (3, 11):
    import tomllib
else:  # Python 3.10: the same parser, from PyPI
    import tomli as tomllib

from wm_bo.bo import (
    GAOptions,
    GPOptions,
    TrustRegion,
    available_acquisitions,
    get_acquisition,
)
from wm_bo.bo.acquisition import acquisition_misfit, composite_acquisitions
from wm_bo.bo.loop import BatchStrategy, FailurePolicy, OptimizerName
from wm_bo.design_space import DV_BY_NAME, DV_NAMES, DesignError, DesignSpace
from wm_bo.errors import UserInputError
from wm_bo.evaluators import EVALUATOR_KINDS, check_workers
from wm_bo.experiment.imports import add_to_path, import_modules
from wm_bo.washer.model import INTEGRATORS, SolverSettings, build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.simulate import X_PEAK_WINDOWS, SimulationSettings


class ConfigError(UserInputError):
    """An invalid config; the message names the file, the key and what is allowed."""


@dataclass(frozen=True)
class BOConfig:
    """The optimiser's settings (arguments of :func:`wm_bo.bo.minimize`)."""

    n_init: int
    n_iter: int
    acquisition: str = "ei"
    q: int = 1
    include_standard: bool = False
    failure_policy: FailurePolicy = "worst"
    optimizer: OptimizerName = "ga"
    trust_region: bool | dict[str, Any] = False
    batch_strategy: BatchStrategy = "mc"
    composite: bool = False
    acquisition_options: dict[str, Any] = field(default_factory=dict)
    ga: dict[str, Any] = field(default_factory=dict)
    gp: dict[str, Any] = field(default_factory=dict)


def _settings_fields(cls: type) -> dict[str, Any]:
    """Scalar fields of a settings dataclass with their defaults."""
    hints = typing.get_type_hints(cls)
    return {
        f.name: f.default
        for f in dataclasses.fields(cls)
        if hints[f.name] in (int, float, str, bool) and f.default is not dataclasses.MISSING
    }


@dataclass(frozen=True)
class SimulationConfig:
    """How each design is simulated, as one flat table of settings.

    The scalar fields of ``SimulationSettings`` and of its ``SolverSettings``, every one
    resolved to its value. The keys follow those dataclasses, so a setting the simulator
    adds is a config key.

    Attributes:
        values: Field name to value, defaults filled in.

    """

    values: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def defaults(cls) -> dict[str, Any]:
        """Every key with its default value."""
        return {**_settings_fields(SimulationSettings), **_settings_fields(SolverSettings)}

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> SimulationConfig:
        """Fill in the defaults of the keys not given."""
        return cls({**cls.defaults(), **values})

    @property
    def duration(self) -> float:
        """Simulated time of a run (s)."""
        return self.values["duration"]

    def settings(self) -> SimulationSettings:
        """The corresponding :class:`SimulationSettings`."""
        solver_keys = _settings_fields(SolverSettings)
        solver = SolverSettings(**{k: v for k, v in self.values.items() if k in solver_keys})
        rest = {k: v for k, v in self.values.items() if k not in solver_keys}
        return SimulationSettings(solver=solver, **rest)


@dataclass(frozen=True)
class EvaluatorConfig:
    """Where the simulations run (does not change any result), and how faults are survived."""

    kind: str = "process"
    workers: int = 0
    address: str = ""
    retries: int = 1
    timeout_s: float = 0.0


MAX_EVALUATIONS = 10_000
"""Largest ``bo.n_init`` and ``bo.n_iter`` (and a study problem's): an exact GP on 10 000 points
holds a 10^4 x 10^4 kernel matrix (0.8 GB of float64) and takes minutes a fit, so a larger
budget would not end; 10^10 LHS points would fail only after the run's config and header were
written (numpy's out-of-memory error)."""
MAX_BATCH = 1_000
"""Largest ``bo.q``: every point of a batch is one more input of a joint acquisition."""
MAX_MC_SAMPLES = 2**16
"""Most Monte-Carlo samples an acquisition may take (``bo.acquisition_options.mc_samples``)."""
PAPER_NU = 2.5
"""The Matérn smoothness of the paper's kernel, which every run made before ``GPOptions.nu``
used: a run config at it leaves ``nu`` out of its result fields."""

_ADDRESS = re.compile(r"((tcp|tls|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)(:\d{1,5})?")


def check_address(address: str, where: str = "evaluator.address") -> str:
    """A Dask scheduler address, ``[tcp://]host[:port]``; ``where`` names it in errors.

    Raises:
        ConfigError: for anything else.

    """
    match = _ADDRESS.fullmatch(address)
    port = match and match.group(4)
    if not match or (port and not 0 < int(port[1:]) < 65536):
        raise ConfigError(
            f"{where} = {address!r} is not a scheduler address; allowed: tcp://host:port "
            "(also tls://, ucx://, ws://, wss://)"
        )
    return address


@dataclass(frozen=True)
class ExperimentConfig:
    """A validated case-study config.

    Attributes:
        name: Short name (used for run folders and figure titles).
        description: Free text.
        seed: Run seed.
        dvs: The varied DVs, in column order.
        fixed: Values of DVs that are not varied (the rest are nominal).
        bo: Optimiser settings.
        simulation: Simulation settings.
        model: Overrides of :class:`WasherParameters` fields.
        evaluator: Where the simulations run.
        imports: Modules imported before the config is checked and before a run (a study's
            worker too): one's own acquisition that registers itself.

    """

    name: str
    bo: BOConfig
    dvs: tuple[str, ...]
    description: str = ""
    seed: int = 0
    fixed: dict[str, float] = field(default_factory=dict)
    simulation: SimulationConfig = field(default_factory=lambda: SimulationConfig.from_mapping({}))
    model: dict[str, Any] = field(default_factory=dict)
    evaluator: EvaluatorConfig = field(default_factory=EvaluatorConfig)
    imports: tuple[str, ...] = ()

    @property
    def space(self) -> DesignSpace:
        """The design space of the varied DVs."""
        return DesignSpace.from_names(self.dvs, self.fixed)

    @property
    def params(self) -> WasherParameters:
        """Model constants with the config's overrides."""
        return DEFAULT_PARAMETERS.with_(**self.model)

    def with_scheduler(self, address: str | None) -> ExperimentConfig:
        """A copy that runs on the Dask scheduler at ``address`` (``None`` keeps this one)."""
        if address is None:
            return self
        check_address(address, "--scheduler")
        ev = dataclasses.replace(self.evaluator, kind="dask", address=address)
        return dataclasses.replace(self, evaluator=ev)

    def with_seed(self, seed: int | None) -> ExperimentConfig:
        """A copy with another seed (``None`` keeps this one)."""
        if seed is None:
            return self
        if seed < 0:
            raise ConfigError(f"--seed={seed} is out of range; allowed: an integer >= 0")
        return dataclasses.replace(self, seed=seed)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``summary.json``, ``config.json`` of a run)."""
        d = dataclasses.asdict(self)
        d["dvs"] = list(self.dvs)
        d["simulation"] = dict(self.simulation.values)
        d["imports"] = list(self.imports)
        if not self.imports:  # written only when given: a run's config.json as it was before
            del d["imports"]
        # Written only when not the default: runs made before the options existed still match.
        if not self.bo.trust_region:
            del d["bo"]["trust_region"]
        if self.bo.batch_strategy == "mc":
            del d["bo"]["batch_strategy"]
        if not self.bo.composite:
            del d["bo"]["composite"]
        return d

    @property
    def n_outputs(self) -> int:
        """Outputs per evaluation the BO models: the window peaks with ``bo.composite``, else 0.

        0 means the objective alone (one GP); ``history.csv`` has an ``output_<k>`` column
        for each output.
        """
        return X_PEAK_WINDOWS if self.bo.composite else 0

    def result_fields(self) -> dict[str, Any]:
        """The settings a history depends on (everything but names, imports and the evaluator).

        GA and GP options are written out in full, defaults included, so that a run made
        under other library defaults is not resumed (or reused) as if it were this one; the
        GP options added later (``input_warping``, ``log_outcome``, ``winsorize`` when off,
        ``nu`` at the paper's 2.5) are left out, as the runs made before them have them.
        """
        d = self.to_dict()
        for key in ("name", "description", "evaluator"):
            d.pop(key)
        d.pop("imports", None)  # where the code comes from, not what it does
        ga, gp = GAOptions(**self.bo.ga), GPOptions(**self.bo.gp)
        # Defaults that depend on other options are written as what the run does.
        d["bo"]["ga"] = {
            **dataclasses.asdict(ga),
            "max_stall_generations": ga.stall_window(polished=ga.polish),
        }
        d["bo"]["gp"] = {**dataclasses.asdict(gp), "warm_start": gp.warm_starts}
        for opt_in in ("input_warping", "log_outcome", "winsorize"):
            if not getattr(gp, opt_in):  # absent when off, so that older runs still match
                del d["bo"]["gp"][opt_in]
        # Likewise absent at the paper's Matérn-5/2, what every run before the option had,
        # whatever the default may become.
        if gp.nu == PAPER_NU:
            del d["bo"]["gp"]["nu"]
        return d


# --- validation ------------------------------------------------------------------------------


def _type_name(hint: Any) -> str:
    if typing.get_origin(hint) is typing.Literal:
        return "one of " + ", ".join(repr(a) for a in typing.get_args(hint))
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " or ".join(_type_name(a) for a in typing.get_args(hint) if a is not type(None))
    return {int: "an integer", float: "a number", bool: "true or false", str: "a string"}.get(
        hint, getattr(hint, "__name__", str(hint))
    )


def _matches(value: Any, hint: Any) -> bool:
    """Whether a TOML value fits a type hint (an int is a float, a bool is not an int)."""
    origin = typing.get_origin(hint)
    if origin is typing.Literal:
        return value in typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return any(_matches(value, a) for a in typing.get_args(hint) if a is not type(None))
    if hint is float:
        return isinstance(value, int | float) and not isinstance(value, bool)
    if hint is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if hint is Any:  # an option the factory did not annotate: any TOML value
        return True
    return isinstance(value, hint)


def typed_table(table: Any, hints: Mapping[str, Any], where: str) -> dict[str, Any]:
    """Check a table's keys against ``hints`` and its values against their types.

    Raises:
        ConfigError: naming the first unknown key (and the known ones) or mistyped value.

    """
    if not isinstance(table, Mapping):
        raise ConfigError(f"{where} must be a table")
    out: dict[str, Any] = {}
    for key, value in table.items():
        if key not in hints:
            raise ConfigError(
                f"{where}.{key} is not a known key; allowed: {', '.join(sorted(hints))}"
            )
        if not _matches(value, hints[key]):
            # A string outside a Literal's values is the right type, just not a known value.
            choices = typing.get_origin(hints[key]) is typing.Literal
            problem = "is not known" if choices and isinstance(value, str) else "has the wrong type"
            raise ConfigError(
                f"{where}.{key} = {value!r} {problem}; allowed: {_type_name(hints[key])}"
            )
        out[key] = float(value) if hints[key] is float else value
    return out


def check_range(where: str, value: float, ok: bool, allowed: str) -> None:
    """Refuse a value that is not ``ok`` (or a non-finite float), naming ``where`` and the range.

    Raises:
        ConfigError: ``<where> = <value> is out of range; allowed: <allowed>``.

    """
    if not ok or (isinstance(value, float) and not math.isfinite(value)):
        raise ConfigError(f"{where} = {value!r} is out of range; allowed: {allowed}")


def check_one_of(where: str, value: str, allowed: typing.Iterable[str]) -> None:
    """Refuse a value outside ``allowed``, naming ``where`` and the choices.

    Raises:
        ConfigError: ``<where> = <value> is not known; allowed: <the choices>``.

    """
    allowed = list(allowed)
    if value not in allowed:
        raise ConfigError(f"{where} = {value!r} is not known; allowed: {', '.join(allowed)}")


def _acquisition_hints(name: str) -> dict[str, Any]:
    """Keyword options of a registered acquisition factory, with their types."""
    factory = get_acquisition(name)
    fn = getattr(factory, "func", factory)
    hints = typing.get_type_hints(fn)
    params = inspect.signature(fn).parameters
    return {k: hints.get(k, Any) for k, p in params.items() if p.kind is p.KEYWORD_ONLY}


def _scalar_param_hints() -> dict[str, Any]:
    hints = typing.get_type_hints(WasherParameters)
    return {k: h for k, h in hints.items() if h in (int, float, str, bool)}


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def config_from_dict(raw: Mapping[str, Any]) -> ExperimentConfig:
    """Validate a config table (as read from TOML) and build the config.

    Raises:
        ConfigError: naming the first offending key and what is allowed there.

    """
    top = {
        "name": str,
        "description": str,
        "seed": int,
        "design": dict,
        "bo": dict,
        "simulation": dict,
        "model": dict,
        "evaluator": dict,
        "imports": list,
    }
    raw = typed_table(raw, top, "config")
    for key in ("name", "design", "bo"):
        if key not in raw:
            raise ConfigError(f"config.{key} is missing; it is required")
    check_range("seed", raw.get("seed", 0), raw.get("seed", 0) >= 0, "an integer >= 0")
    imports = raw.get("imports", [])
    if not all(isinstance(v, str) for v in imports):
        raise ConfigError("imports must be a list of module names, such as 'mylab.acq'")
    import_modules(imports, "imports")  # before [bo]: an acquisition they register is known

    space = _design_table(raw["design"])
    bo = _bo_table(raw["bo"], space)
    sim_cfg = _simulation_table(raw.get("simulation", {}))
    model = _model_table(raw.get("model", {}), space, sim_cfg)
    ev_cfg = _evaluator_table(raw.get("evaluator", {}))
    return ExperimentConfig(
        name=raw["name"],
        description=raw.get("description", ""),
        seed=raw.get("seed", 0),
        dvs=space.names,
        fixed=dict(space.fixed),
        bo=bo,
        simulation=sim_cfg,
        model=model,
        evaluator=ev_cfg,
        imports=tuple(imports),
    )


def _design_table(table: Any) -> DesignSpace:
    """``[design]``: the varied DVs and the fixed values."""
    design = typed_table(table, {"dvs": str | list, "fixed": dict}, "design")
    if "dvs" not in design:
        raise ConfigError("design.dvs is missing; allowed: a subset name (5dv, 9dv) or DV names")
    for name, value in (design.get("fixed") or {}).items():
        if not _matches(value, float):  # a bool would pass as 1.0 and break the summary
            raise ConfigError(
                f"design.fixed.{name} = {value!r} is not allowed; it must be a number"
            )
    try:
        space = DesignSpace.from_names(design["dvs"], design.get("fixed"))
    except (DesignError, TypeError, ValueError) as err:
        raise ConfigError(f"design: {err}") from None

    return space


def check_budget(where: str, n_init: int, n_iter: int) -> None:
    """``n_init`` in [1, :data:`MAX_EVALUATIONS`], ``n_iter`` in [0, it]; ``where`` names them.

    Raises:
        ConfigError: naming the field and the range.

    """
    top = MAX_EVALUATIONS
    check_range(f"{where}.n_init", n_init, 1 <= n_init <= top, f"an integer >= 1, at most {top}")
    check_range(f"{where}.n_iter", n_iter, 0 <= n_iter <= top, f"an integer >= 0, at most {top}")


def _bo_table(table: Any, space: DesignSpace) -> BOConfig:
    """``[bo]``: budget, acquisition and its options, GA and GP options."""
    bo_hints = {
        **_hints(BOConfig),
        "trust_region": bool | dict,
        "acquisition_options": dict,
        "ga": dict,
        "gp": dict,
    }
    bo = typed_table(table, bo_hints, "bo")
    for key in ("n_init", "n_iter"):
        if key not in bo:
            raise ConfigError(f"bo.{key} is missing; it is required")
    check_budget("bo", bo["n_init"], bo["n_iter"])
    q = bo.get("q", 1)
    check_range("bo.q", q, 1 <= q <= MAX_BATCH, f"an integer in [1, {MAX_BATCH}]")
    acquisition = bo.get("acquisition", "ei")
    if not isinstance(acquisition, str):
        raise ConfigError(f"bo.acquisition = {acquisition!r} is not allowed; it must be a string")
    if ":" in acquisition:
        # "package.module:attribute": a researcher's own factory, imported here so that a
        # typo fails at load time, not after the initial design has run.
        try:
            if not callable(get_acquisition(acquisition)):
                raise TypeError("it is not callable")
            _acquisition_hints(acquisition)
        except (ImportError, AttributeError, ValueError, TypeError, NameError) as err:
            raise ConfigError(
                f"bo.acquisition = {acquisition!r} cannot be imported ({err}); allowed: "
                f"{', '.join(available_acquisitions())} or 'package.module:attribute'"
            ) from None
    else:
        check_one_of(
            "bo.acquisition",
            acquisition,
            [*available_acquisitions(), "or 'package.module:attribute'"],
        )
    q, strategy = bo.get("q", 1), bo.get("batch_strategy", "mc")
    if bo.get("composite", False) and strategy == "believer":
        raise ConfigError(
            "bo.composite = true takes bo.batch_strategy = 'mc'; allowed: 'mc' "
            "(the Kriging believer conditions one GP, not one per output)"
        )
    misfit = acquisition_misfit(
        acquisition, q=q, believer=strategy == "believer", composite=bo.get("composite", False)
    )
    if misfit == "joint_batch":
        raise ConfigError(
            f"bo.acquisition = {acquisition!r} takes one point at a time, but bo.q = {q} with "
            "bo.batch_strategy = 'mc'; allowed: bo.batch_strategy = 'believer' (or q = 1)"
        )
    if misfit == "composite":
        raise ConfigError(
            f"bo.composite = true needs a Monte-Carlo acquisition, but bo.acquisition = "
            f"{acquisition!r}; allowed: {', '.join(composite_acquisitions())}"
        )
    bo["acquisition_options"] = typed_table(
        bo.get("acquisition_options", {}),
        _acquisition_hints(acquisition),
        "bo.acquisition_options",
    )
    a = bo["acquisition_options"].get("A")
    if acquisition in ("lb", "qlb") and a is not None and not (math.isfinite(a) and a >= 0):
        raise ConfigError(f"bo.acquisition_options.A must be a finite number >= 0, got {a}")
    samples = bo["acquisition_options"].get("mc_samples")
    if ":" not in acquisition and samples is not None:
        # Each sample is a posterior draw at every point the GA scores: 2^16 of them already
        # take GBs at a population of hundreds.
        check_range(
            "bo.acquisition_options.mc_samples",
            samples,
            1 <= samples <= MAX_MC_SAMPLES,
            f"an integer in [1, {MAX_MC_SAMPLES}]",
        )
    for key, cls in (("ga", GAOptions), ("gp", GPOptions)):
        bo[key] = typed_table(bo.get(key, {}), _hints(cls), f"bo.{key}")
        try:
            options = cls(**bo[key])
            if isinstance(options, GAOptions):
                options.sizes(space.dim)  # the elite must fit the population the GA will use
        except (ValueError, TypeError) as err:
            raise ConfigError(f"bo.{key}: {err}") from None
    if isinstance(bo.get("trust_region"), dict):
        region = typed_table(bo["trust_region"], _hints(TrustRegion), "bo.trust_region")
        try:
            TrustRegion(**region)
        except ValueError as err:
            raise ConfigError(f"bo.trust_region: {err}") from None
        # An empty table is the defaults: written as true, as a run made with true was.
        bo["trust_region"] = region or True

    return BOConfig(**bo)


def check_bo_fields(where: str, fields: Mapping[str, Any]) -> BOConfig:
    """Check fields of a ``[bo]`` table given elsewhere (a study's method), named ``where``.

    The same checks as a run config's ``[bo]`` (the acquisition is imported, its options are
    its factory's keyword arguments, ...), with the budget left out: a method has none.

    Raises:
        ConfigError: naming ``<where>.<field>`` and what is allowed.

    """
    space = DesignSpace.from_names(DV_NAMES, {})
    try:
        return _bo_table({**fields, "n_init": 1, "n_iter": 0}, space)
    except ConfigError as err:
        raise ConfigError(str(err).replace("bo.", f"{where}.")) from None


def _simulation_table(table: Any) -> SimulationConfig:
    """``[simulation]``: the simulator's scalar settings."""
    sim_hints = {
        **typing.get_type_hints(SimulationSettings),
        **typing.get_type_hints(SolverSettings),
    }
    sim_hints = {k: sim_hints[k] for k in SimulationConfig.defaults()}
    sim_cfg = SimulationConfig.from_mapping(typed_table(table, sim_hints, "simulation"))
    check_one_of("simulation.integrator", sim_cfg.values["integrator"], INTEGRATORS)
    for key, value in sim_cfg.values.items():
        if isinstance(value, float):
            check_range(f"simulation.{key}", value, value > 0, "a number > 0")
    try:
        sim_cfg.settings()
    except ValueError as err:
        raise ConfigError(f"simulation: {err}") from None

    return sim_cfg


def _model_table(table: Any, space: DesignSpace, sim_cfg: SimulationConfig) -> dict[str, Any]:
    """``[model]``: overrides of the model's constants; the standard design must build."""
    model = typed_table(table, _scalar_param_hints(), "model")
    for key, value in model.items():
        if isinstance(value, float):
            check_range(f"model.{key}", value, True, "a finite number")
    try:
        params = DEFAULT_PARAMETERS.with_(**model)
        _ = params.damping_factor
        # The standard design's model must compile (MuJoCo refuses, e.g., a body's mass it
        # cannot invert), or the run would stop at its first simulation. Absurd constants
        # overflow on the way there: the error line below says so, numpy's warnings would not.
        standard = space.design([DV_BY_NAME[n].nominal for n in space.names])
        with np.errstate(all="ignore"):
            build_model(standard, params, sim_cfg.settings().solver)
    except (ValueError, ArithmeticError) as err:
        message = " ".join(str(err).split()) or type(err).__name__
        raise ConfigError(
            f"model: {', '.join(model)} give no model that can be built ({message}); allowed: "
            "values near those of docs/model.md"
        ) from None

    return model


def _evaluator_table(table: Any) -> EvaluatorConfig:
    """``[evaluator]``: where the simulations run, retries and time limit."""
    ev = typed_table(table, _hints(EvaluatorConfig), "evaluator")
    ev_cfg = EvaluatorConfig(**ev)
    check_one_of("evaluator.kind", ev_cfg.kind, EVALUATOR_KINDS)
    # The bound every --workers shares (check_workers says why); a cluster's workers come
    # through its address.
    try:
        check_workers(ev_cfg.workers, "evaluator.workers")
    except UserInputError as err:
        raise ConfigError(str(err)) from None
    retries, timeout_s = ev_cfg.retries, ev_cfg.timeout_s
    check_range("evaluator.retries", retries, 0 <= retries <= 100, "an integer in [0, 100]")
    check_range("evaluator.timeout_s", timeout_s, timeout_s >= 0, "seconds >= 0 (0: automatic)")
    if ev_cfg.address:
        check_address(ev_cfg.address)
        if ev_cfg.kind != "dask":
            raise ConfigError(
                f"evaluator.address is set but evaluator.kind = {ev_cfg.kind!r}; allowed: "
                "kind = 'dask' with an address, or no address"
            )

    return ev_cfg


def read_toml(path: Path, what: str) -> dict[str, Any]:
    """The table of a TOML file; ``what`` ("config", "study") names it in the errors.

    Raises:
        ConfigError: if the file is missing or is not TOML.

    """
    try:
        return tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{what} file {str(path)!r} does not exist") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ConfigError(f"{what} {path}: not a readable TOML file: {err}") from None


def load_config(path: str | Path) -> ExperimentConfig:
    """Read and validate a TOML config.

    Raises:
        ConfigError: if the file is missing, is not TOML or is not a valid config; the
            message starts with the file's path.

    """
    path = Path(path)
    raw = read_toml(path, "config")
    if "imports" in raw:
        add_to_path(path.parent)  # a package beside the config is found
    try:
        return config_from_dict(raw)
    except ConfigError as err:
        raise ConfigError(f"config {path}: {err}") from None
