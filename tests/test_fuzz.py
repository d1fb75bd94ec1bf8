"""Bad input, fuzzed: the config loader, the ``--set`` parser and the design-space checks.

Every input is either accepted or refused with a :class:`UserInputError` whose message names
the field; an accepted one must then work where the run uses it (no crash mid-run). The
command line turns the refusals into exit status 2 and one ``error:`` line, and anything else
into a traceback with exit status 1 (the last test). The examples are fixed (``FUZZ``); set
``WM_BO_FUZZ_RANDOM=1`` and ``WM_BO_FUZZ_EXAMPLES`` for a longer random search.
"""

import copy
import math
import os
import subprocess
import sys
import tempfile
import typing
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st

from wm_bo.bo import GAOptions, GPOptions, ga_maximize
from wm_bo.bo.settings import BOSettings
from wm_bo.cli import main, parse_sets
from wm_bo.design_space import DV_BY_NAME, DV_NAMES, SUBSETS, DesignError, DesignSpace, make_design
from wm_bo.errors import UserInputError
from wm_bo.experiment.config import (
    ConfigError,
    EvaluatorConfig,
    SimulationConfig,
    config_from_dict,
    load_config,
)
from wm_bo.washer.model import build_model
from wm_bo.washer.parameters import WasherParameters

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "configs" / "smoke.toml"
# The suite's examples are the same on every run (derandomize), so that CI passes or fails on
# the code, not on the draw; a longer random search finds what these miss:
#   WM_BO_FUZZ_EXAMPLES=4000 WM_BO_FUZZ_RANDOM=1 pytest tests/test_fuzz.py
FUZZ = settings(
    max_examples=int(os.environ.get("WM_BO_FUZZ_EXAMPLES", "150")),
    derandomize=os.environ.get("WM_BO_FUZZ_RANDOM", "0") in ("", "0"),
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow],
)

BASE = {
    "name": "fuzz",
    "design": {"dvs": ["K", "C"]},
    "bo": {"n_init": 3, "n_iter": 2},
}

# TOML's value types (datetimes aside), nested a little.
scalars = st.one_of(
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**63 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=12),
    st.sampled_from(["", "ei", "lb", "qei", "5dv", "9dv", "gamma", "rk4", "dask", "W", "K"]),
)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner),
    max_leaves=6,
)


def _keys(table):
    return {
        "": ["name", "description", "seed", "design", "bo", "simulation", "model", "evaluator"],
        "design": ["dvs", "fixed"],
        "bo": [*BOSettings.__dataclass_fields__, "include_standard", "gpu"],
        "bo.ga": [*GAOptions.__dataclass_fields__],
        "bo.gp": [*GPOptions.__dataclass_fields__],
        "bo.acquisition_options": ["A", "eta", "num_samples", "beta"],
        "simulation": [*SimulationConfig.defaults()],
        "model": [k for k, h in typing.get_type_hints(WasherParameters).items() if h is float]
        + ["damping_unit", "shaft_centre"],
        "evaluator": [*EvaluatorConfig.__dataclass_fields__],
    }[table]


TABLES = ["", "design", "bo", "bo.ga", "bo.gp", "bo.acquisition_options", "simulation", "model"]
TABLES.append("evaluator")

edits = st.lists(
    st.sampled_from(TABLES).flatmap(
        lambda t: st.tuples(
            st.just(t), st.sampled_from(_keys(t)) | st.text(max_size=6), values | scalars
        )
    ),
    min_size=1,
    max_size=4,
)


def _apply(raw, edit):
    table, key, value = edit
    node = raw
    for part in filter(None, table.split(".")):
        child = node.get(part)
        if not isinstance(child, dict):
            child = node[part] = {}
        node = child
    node[key] = value


def _assert_names_a_field(err, edits):
    message = str(err)
    named = {k for _, k, _ in edits} | {t.split(".")[-1] for t, _, _ in edits if t}
    named |= {"config", "design", "dvs", "fixed"}
    assert any(n and n in message for n in named), message
    assert "allowed" in message or "missing" in message or "must" in message, message


def _check_usable(config):
    """What the run does with an accepted config, short of simulating and fitting."""
    space = config.space
    assert space.dim >= 1
    options = GAOptions(**config.bo.ga)
    options.sizes(space.dim)
    GPOptions(**config.bo.gp)
    settings = config.simulation.settings()
    standard = space.design([DV_BY_NAME[n].nominal for n in space.names])
    build_model(make_design(standard), config.params, settings.solver)
    config.result_fields()


@FUZZ
@given(edits)
@example([("design", "fixed", {"": False})])  # once said only "is not a number"
@example([("bo", "acquisition", 3)])
def test_config_loader_accepts_or_names_the_field(edit_list):
    raw = copy.deepcopy(BASE)
    for edit in edit_list:
        _apply(raw, edit)
    try:
        config = config_from_dict(raw)
    except ConfigError as err:
        _assert_names_a_field(err, edit_list)
        return
    _check_usable(config)


@FUZZ
@given(st.text(max_size=200))
def test_config_file_of_any_text_is_accepted_or_refused(text):
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fuzz.toml"
        path.write_text(text)
        try:
            _check_usable(load_config(path))
        except ConfigError as err:
            assert str(err).startswith(f"config {path}"), err


ga_tables = st.fixed_dictionaries(
    {},
    optional={
        "population_size": st.integers(-3, 30),
        "elite_count": st.integers(-3, 35),
        "crossover_fraction": st.floats(allow_nan=True, allow_infinity=True),
        "mutation_scale": st.floats(allow_nan=True, allow_infinity=True),
        "mutation_shrink": st.floats(allow_nan=True, allow_infinity=True),
        "max_generations": st.integers(-3, 4),
        "max_stall_generations": st.integers(-3, 4),
        "function_tolerance": st.floats(allow_nan=True, allow_infinity=True),
        "polish": st.booleans(),
    },
)


@FUZZ
@given(ga_tables, st.integers(1, 9))
def test_ga_options_that_load_also_run(table, dim):
    raw = copy.deepcopy(BASE)
    raw["design"]["dvs"] = list(DV_NAMES[:dim])
    raw["bo"]["ga"] = table
    try:
        config = config_from_dict(raw)
    except ConfigError as err:
        assert "bo.ga" in str(err), err
        return
    # The crash this guards against (crossover_fraction > 1, an elite as large as the
    # population) happened inside the GA, after the initial design had run.
    options = GAOptions(**config.bo.ga)
    if options.max_generations is None:
        options = GAOptions(**{**config.bo.ga, "max_generations": 3})
    if options.population_size is None and dim > 5:
        options = GAOptions(**{**config.bo.ga, "population_size": 30, "elite_count": None})
    bounds = torch.tensor([[0.0] * dim, [1.0] * dim], dtype=torch.float64)
    result = ga_maximize(
        lambda X: -(X - 0.5).pow(2).sum(-1),
        bounds,
        options=options,
        generator=torch.Generator().manual_seed(0),
    )
    assert torch.isfinite(result.fitness).all()


set_items = st.one_of(
    st.text(max_size=20),
    st.tuples(
        st.sampled_from([*DV_NAMES, "w", "Q", "", " K"]),
        st.sampled_from(["=", "==", ":", ""]),
        st.one_of(
            st.floats(allow_nan=True, allow_infinity=True).map(repr),
            st.text(max_size=8),
            st.sampled_from(["1e400", "-0", "nan", "inf", "0x10", "1_000", " 1.2 "]),
        ),
    ).map("".join),
)


@FUZZ
@given(st.lists(set_items, max_size=3))
def test_set_parser_accepts_or_names_the_field(items):
    try:
        values = parse_sets(items)
        design = make_design(values)
    except DesignError as err:
        message = str(err)
        assert message.startswith("--set") or "design variable" in message, message
        assert "allowed" in message or "expected NAME=VALUE" in message, message
        return
    for name, value in values.items():
        dv = DV_BY_NAME[name]
        assert dv.lower <= design[name] == value <= dv.upper


@FUZZ
@given(
    st.sampled_from(DV_NAMES),
    st.one_of(
        st.none(),
        st.text(max_size=6),
        st.lists(st.floats()),
        st.floats(),
        st.booleans(),
        st.integers(),
        st.just(10**400),  # TOML takes it; float() overflows
    ),
)
def test_a_design_from_python_values_is_made_or_a_design_error(name, value):
    try:
        design = make_design({name: value})
    except DesignError as err:
        assert f"design variable {name}=" in str(err) and "allowed" in str(err), str(err)
        return
    assert DV_BY_NAME[name].lower <= design[name] <= DV_BY_NAME[name].upper


@FUZZ
@given(st.lists(set_items, min_size=1, max_size=2))
def test_set_through_the_command_line_is_ok_or_one_error_line(items):
    with tempfile.TemporaryDirectory() as tmp:
        argv = ["export", *(f"--set={i}" for i in items), "--out", f"{tmp}/m.xml"]
        err = _run_main(argv)
        if err is None:
            assert (Path(tmp) / "m.xml").stat().st_size > 0
        else:
            status, stderr = err
            assert status == 2, stderr
            lines = stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("error: "), stderr


def _run_main(argv):
    """``main(argv)``; None when it succeeded, else (status, stderr)."""
    import contextlib
    import io

    stderr = io.StringIO()
    with contextlib.redirect_stderr(stderr), contextlib.redirect_stdout(io.StringIO()):
        try:
            status = main(argv)
        except SystemExit as exc:  # argparse's usage errors
            status = exc.code
    return None if status == 0 else (status, stderr.getvalue())


design_names = st.one_of(
    st.sampled_from([*SUBSETS, "10dv", "", "5DV"]),
    st.lists(st.sampled_from([*DV_NAMES, "X", "k", ""]), max_size=10),
)
fixed_tables = st.dictionaries(
    st.sampled_from([*DV_NAMES, "X", ""]),
    st.floats(allow_nan=True, allow_infinity=True) | st.integers() | st.text(max_size=4),
    max_size=4,
)


@FUZZ
@given(design_names, fixed_tables, st.lists(st.floats(allow_nan=True), max_size=10))
def test_design_space_checks(names, fixed, x):
    try:
        space = DesignSpace.from_names(names, fixed)
    except DesignError as err:
        assert any(w in str(err) for w in ("dvs", "fixed", "design variable", "subset")), err
        return
    except (TypeError, ValueError):
        # A non-number fixed value: the config loader wraps these as ConfigError (next test).
        assert any(not isinstance(v, int | float) for v in fixed.values())
        return
    try:
        design = space.design(x)
    except DesignError as err:
        assert "expected" in str(err) or "out of range" in str(err), err
        return
    assert set(design) == set(DV_NAMES)
    assert all(math.isfinite(v) for v in design.values())


@FUZZ
@given(design_names, fixed_tables)
def test_design_table_through_the_loader(names, fixed):
    raw = copy.deepcopy(BASE)
    raw["design"] = {"dvs": names, "fixed": fixed}
    try:
        config = config_from_dict(raw)
    except ConfigError as err:
        assert str(err).startswith("design"), err
        return
    _check_usable(config)


def test_user_input_errors_share_one_base():
    assert issubclass(ConfigError, UserInputError) and issubclass(DesignError, UserInputError)
    from wm_bo.experiment.store import RunMismatchError

    assert issubclass(RunMismatchError, UserInputError)


def test_an_internal_error_shows_its_traceback_and_exits_1(tmp_path):
    """A ValueError that is not bad input (here: a bug in a researcher's acquisition factory)
    used to be reported as one ``error:`` line with exit status 2, as if the config were wrong.
    """
    (tmp_path / "broken_acq.py").write_text(
        "def factory(context):\n    raise ValueError('a bug in the factory')\n"
    )
    config = tmp_path / "c.toml"
    config.write_text(
        SMOKE.read_text()
        .replace('acquisition = "ei"', 'acquisition = "broken_acq:factory"')
        .replace("duration = 20.0", "duration = 2.0")
    )
    run = subprocess.run(
        [sys.executable, "-m", "wm_bo.cli", "optimize", str(config), "--out", str(tmp_path / "o")],
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": str(tmp_path)},
    )
    assert run.returncode == 1, run.stderr
    assert "Traceback" in run.stderr and "ValueError: a bug in the factory" in run.stderr
    assert "error: " not in run.stderr.splitlines()[-1]


@pytest.mark.parametrize("bad", ["crossover_fraction = 1.5", "population_size = 1"])
def test_known_ga_crash_is_refused_at_load(tmp_path, bad):
    path = tmp_path / "c.toml"
    path.write_text(SMOKE.read_text().replace("population_size = 20", bad))
    run = _run_main(["optimize", str(path), "--out", str(tmp_path / "o")])
    assert run is not None and run[0] == 2
    assert "bo.ga" in run[1] and bad.split()[0] in run[1] and "must be" in run[1], run[1]
    assert not (tmp_path / "o" / "history.csv").exists()


model_floats = [k for k, h in typing.get_type_hints(WasherParameters).items() if h is float]


@FUZZ
@given(
    st.dictionaries(
        st.sampled_from(model_floats),
        st.floats(allow_nan=True, allow_infinity=True) | st.integers(-(10**6), 10**6),
        min_size=1,
        max_size=3,
    )
)
def test_model_overrides_that_load_also_build(model):
    raw = copy.deepcopy(BASE)
    raw["model"] = model
    try:
        config = config_from_dict(raw)
    except ConfigError as err:
        assert str(err).startswith("model"), err
        return
    _check_usable(config)


@pytest.mark.parametrize(
    ("table", "words"),
    [
        ({"retries": -1}, ["evaluator.retries", "[0, 100]"]),
        ({"timeout_s": -5.0}, ["evaluator.timeout_s", ">= 0"]),
        ({"timeout_s": math.nan}, ["evaluator.timeout_s"]),
        ({"kind": "process", "address": "tcp://h:8786"}, ["evaluator.address", "kind = 'dask'"]),
        ({"kind": "dask", "address": "tcp://h:99999"}, ["evaluator.address", "tcp://host:port"]),
        ({"kind": "dask", "address": "h o s t"}, ["evaluator.address", "tcp://host:port"]),
    ],
)
def test_evaluator_table_is_checked(table, words):
    raw = copy.deepcopy(BASE)
    raw["evaluator"] = table
    with pytest.raises(ConfigError) as err:
        config_from_dict(raw)
    for word in words:
        assert word in str(err.value), err.value


def test_evaluator_table_accepts_a_scheduler_address():
    raw = copy.deepcopy(BASE)
    raw["evaluator"] = {"kind": "dask", "address": "tcp://10.0.0.5:8786", "retries": 2}
    ev = config_from_dict(raw).evaluator
    assert (ev.kind, ev.address, ev.retries, ev.timeout_s) == ("dask", "tcp://10.0.0.5:8786", 2, 0)


@FUZZ
@given(st.text(max_size=30))
def test_scheduler_option_accepts_or_names_it(text):
    config = config_from_dict(copy.deepcopy(BASE))
    try:
        ev = config.with_scheduler(text).evaluator
    except ConfigError as err:
        assert str(err).startswith("--scheduler = ") and "allowed: tcp://host:port" in str(err)
        return
    assert (ev.kind, ev.address) == ("dask", text)


def test_the_default_time_limit_is_generous():
    from wm_bo.objective import default_timeout_s
    from wm_bo.washer.simulate import SimulationSettings

    paper = default_timeout_s(SimulationSettings())
    assert paper == 60.0  # the floor: a 120 s run at 4 ms takes ~0.35 s on the reference machine
    long = default_timeout_s(SimulationSettings(duration=3600.0))
    assert long == 20 * SimulationSettings(duration=3600.0).nstep / 50_000 > paper
