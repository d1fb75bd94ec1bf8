"""Would pydantic v2 validate the ``[bo]`` table as well as ``wm_bo.bo.validation`` does?

A prototype, not a dependency: pydantic models of the ``[bo]`` table and of ``[bo.gp]``
(:class:`~wm_bo.bo.surrogate.GPOptions`) with the rules of
:func:`~wm_bo.bo.settings.settings_from_table` (strict types, ranges, ``Literal`` choices,
unknown keys refused, ``acquisition_options`` checked against the factory's signature, the
joint-batch rule). For representative bad inputs of ``tests/experiment/test_config.py`` it
prints, side by side, today's error line (the real ``config_from_dict``), pydantic's raw
message and pydantic's first error formatted in a few lines; then pydantic's import time, the
first schema build, its installed size and the lines of code of each side. ``[bo.ga]`` and
``trust_region``'s table stay plain tables here: they would follow the pattern of ``[bo.gp]``.

pydantic is not a wm-bo dependency; install it outside the project's venv and run, from the
repository root::

    .venv/bin/python -m pip install --target /tmp/pyd pydantic
    PYTHONPATH=/tmp/pyd .venv/bin/python results/pydantic_probe/probe_pydantic.py \
        > results/pydantic_probe/probe_pydantic.txt

Without pydantic it says so and exits with status 2. Findings: ``docs/development.md``,
"Validation: our own, not pydantic".
"""

from __future__ import annotations

import ast
import copy
import importlib.metadata
import inspect
import statistics
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from typing import Any, Literal

try:
    from pydantic import (
        BaseModel,
        ConfigDict,
        Field,
        ValidationError,
        create_model,
        field_validator,
        model_validator,
    )
except ImportError:
    print(
        "error: pydantic is not installed (it is not a wm-bo dependency); install it apart, "
        "`.venv/bin/python -m pip install --target /tmp/pyd pydantic`, and run this with "
        "PYTHONPATH=/tmp/pyd",
        file=sys.stderr,
    )
    raise SystemExit(2) from None

import wm_bo.bo.settings as settings_module
import wm_bo.bo.validation as validation_module
from wm_bo.bo.acquisition import acquisition_misfit, available_acquisitions
from wm_bo.bo.settings import MAX_BATCH, MAX_EVALUATIONS, MAX_MC_SAMPLES, acquisition_hints
from wm_bo.bo.validation import suggestion
from wm_bo.experiment.config import ConfigError, config_from_dict

# --- the pydantic side (its code is counted below: between the two markers) -----------------
# PYDANTIC-BEGIN

STRICT = ConfigDict(extra="forbid", strict=True, frozen=True)


class GP(BaseModel):
    """``[bo.gp]``: GPOptions' fields, its ``__post_init__`` checks as constraints."""

    model_config = STRICT
    prior: Literal["none", "gamma", "dim_scaled"] = "gamma"
    noise_floor: float = Field(1e-4, ge=0, lt=1, allow_inf_nan=False)
    max_iter: int | None = Field(100, ge=1)
    ftol: float | None = Field(1e-6, gt=0, allow_inf_nan=False)
    warm_start: bool | None = None
    log_outcome: bool = False
    winsorize: bool = False
    nu: Literal[0.5, 1.5, 2.5] = 2.5


class BO(BaseModel):
    """``[bo]``: the fields of BOSettings as a file gives them."""

    model_config = STRICT
    n_init: int = Field(ge=1, le=MAX_EVALUATIONS)
    n_iter: int = Field(ge=0, le=MAX_EVALUATIONS)
    q: int = Field(1, ge=1, le=MAX_BATCH)
    acquisition: str = "ei"
    acquisition_options: dict[str, Any] = {}
    initial_design: Literal["lhs", "centre"] = "lhs"
    failure_policy: Literal["worst", "exclude"] = "worst"
    optimizer: Literal["ga", "lbfgsb"] = "ga"
    trust_region: bool | dict[str, Any] = False
    batch_strategy: Literal["mc", "believer"] = "mc"
    ga: dict[str, Any] = {}
    gp: GP = GP()

    @field_validator("acquisition")
    @classmethod
    def _registered(cls, name: str) -> str:
        if ":" not in name and name not in available_acquisitions():
            choices = ", ".join(available_acquisitions())
            near = suggestion(name, available_acquisitions())
            raise ValueError(f"is not known{near}; allowed: {choices}")
        return name

    @model_validator(mode="after")
    def _batch(self) -> BO:
        believer = self.batch_strategy == "believer"
        if acquisition_misfit(self.acquisition, q=self.q, believer=believer) == "joint_batch":
            raise ValueError(
                f"acquisition = {self.acquisition!r} takes one point at a time, but q = "
                f"{self.q} with batch_strategy = 'mc'; allowed: batch_strategy = 'believer' "
                "(or q = 1)"
            )
        return self


def options_model(acquisition: str) -> type[BaseModel]:
    """The acquisition's keyword options, from its factory's signature (and their ranges)."""
    fields: dict[str, Any] = {}
    for name, hint in acquisition_hints(acquisition).items():
        limits: dict[str, Any] = {}
        if name == "mc_samples" and ":" not in acquisition:
            limits = {"ge": 1, "le": MAX_MC_SAMPLES}
        if name == "A" and acquisition in ("lb", "qlb"):
            limits = {"ge": 0, "allow_inf_nan": False}
        fields[name] = (hint, Field(None, **limits))
    return create_model("acquisition_options", __config__=STRICT, **fields)


class Invalid(ValueError):
    """A table that a model refused: the error, the model and how the table is named."""

    def __init__(self, err: ValidationError, model: type[BaseModel], where: str) -> None:
        super().__init__(str(err))
        self.err, self.model, self.where = err, model, where


def validate(table: Any, where: str = "bo") -> BO:
    """The ``[bo]`` table as a model; its acquisition's options checked by their own."""
    try:
        bo = BO.model_validate(table)
    except ValidationError as err:
        raise Invalid(err, BO, where) from None
    options = options_model(bo.acquisition)
    try:
        options.model_validate(bo.acquisition_options)
    except ValidationError as err:
        raise Invalid(err, options, f"{where}.acquisition_options") from None
    return bo


def one_line(invalid: Invalid) -> str:
    """The first error, as ``where.field = value: what is allowed`` (and did-you-mean)."""
    e = invalid.err.errors(include_url=False)[0]
    loc = [str(p) for p in e["loc"]]
    name = ".".join([invalid.where, *loc])
    if e["type"] == "extra_forbidden":
        model: Any = invalid.model
        for part in loc[:-1]:
            model = model.model_fields[part].annotation
        known = list(model.model_fields)
        return (
            f"{name} is not a known key{suggestion(loc[-1], known)}; "
            f"allowed: {', '.join(sorted(known))}"
        )
    near = ""
    if e["type"] == "literal_error" and isinstance(e["input"], str):
        choices = e["ctx"]["expected"].replace(" or ", ", ").split(", ")
        near = suggestion(e["input"], [c.strip("'") for c in choices])
    if e["type"] == "missing":
        return f"{name} is missing; it is required"
    msg = e["msg"].removeprefix("Value error, ")
    return f"{name}: {msg}" if not loc else f"{name} = {e['input']!r}: {msg}{near}"


# PYDANTIC-END

# --- the inputs: taken from tests/experiment/test_config.py and tests/test_fuzz.py -----------

BASE = {
    "name": "t",
    "design": {"dvs": ["K", "C"]},
    "bo": {"n_init": 3, "n_iter": 2, "acquisition": "lb", "acquisition_options": {"A": 2}},
}
MISSING = object()
CASES: list[tuple[str, str, Any]] = [
    ("unknown key, near miss", "bo.n_inti", 3),
    ("required key missing", "bo.n_iter", MISSING),
    ("unknown nested key", "bo.gp.noise", 1e-3),
    ("string for an int", "bo.n_init", "3"),
    ("out of range (below)", "bo.n_init", 0),
    ("out of range (above)", "bo.n_iter", 10**10),
    ("float for an int", "bo.n_iter", 1.5),
    ("bool for an int", "bo.q", True),
    ("Literal, case slip", "bo.failure_policy", "Worst"),
    ("Literal, wrong type", "bo.failure_policy", 1),
    ("registry name, near miss", "bo.acquisition", "logie"),
    ("bool-or-table, neither", "bo.trust_region", 1),
    ("nested Literal", "bo.gp.prior", "flat"),
    ("nested float choice", "bo.gp.nu", 2.0),
    ("nested range", "bo.gp.noise_floor", 1e300),
    ("nested int for a bool", "bo.gp.winsorize", 1),
    ("nested table not a table", "bo.gp", 3),
    ("factory option unknown", "bo.acquisition_options.B", 1.0),
    ("factory option type", "bo.acquisition_options.A", "two"),
    ("factory option range", "bo.acquisition_options.A", -2.0),
    ("cross-field rule", "bo", {"n_init": 3, "n_iter": 2, "acquisition": "ts", "q": 2}),
]
# The words the existing bad-input tests require of the [bo] lines ([bo.ga] and the trust
# region's table aside): tests/experiment/test_config.py's test_invalid_values_name_the_key,
# test_a_mistyped_key_or_value_suggests_the_closest_one and the mc_samples test.
TEST_WORDS: list[tuple[str, Any, list[str]]] = [
    ("bo.n_inti", 3, ["bo.n_inti", "n_init"]),
    ("bo.n_init", "3", ["bo.n_init", "integer"]),
    ("bo.n_init", 0, ["bo.n_init", ">= 1"]),
    ("bo.n_init", 10**10, ["bo.n_init", "at most 10000"]),
    ("bo.n_iter", 10**10, ["bo.n_iter", "at most 10000"]),
    ("bo.q", 10**6, ["bo.q", "[1, 1000]"]),
    ("bo.n_iter", 1.5, ["bo.n_iter", "integer"]),
    ("bo.q", True, ["bo.q", "integer"]),
    ("bo.acquisition", "pi", ["bo.acquisition", "ei", "lb"]),
    ("bo.acquisition_options.B", 1.0, ["bo.acquisition_options.B", "A"]),
    ("bo.acquisition_options.A", "two", ["bo.acquisition_options.A", "number"]),
    ("bo.acquisition_options.A", -2.0, ["bo.acquisition_options.A"]),
    ("bo.acquisition_options.mc_samples", 0, ["bo.acquisition_options.mc_samples", "[1, 65536]"]),
    ("bo.gp.prior", "flat", ["bo.gp.prior", "dim_scaled"]),
    ("bo.gp.nu", 2.0, ["bo.gp", "nu"]),
    ("bo.gp.winsorize", 1, ["bo.gp.winsorize"]),
    ("bo.gp.noise_floor", 1e300, ["bo.gp", "noise_floor", "[0, 1)"]),
    ("bo.failure_policy", "skip", ["bo.failure_policy", "not known", "'worst', 'exclude'"]),
    ("bo.failure_policy", 1, ["bo.failure_policy", "wrong type", "'worst', 'exclude'"]),
    ("bo.optimizer", "adam", ["bo.optimizer", "not known", "'ga', 'lbfgsb'"]),
    ("bo.acqusition", "ei", ["did you mean 'acquisition'?"]),
    ("bo.acquisition", "logie", ["did you mean 'logei'?"]),
    ("bo.failure_policy", "Worst", ["did you mean 'worst'?"]),
]
ACCEPTED: list[tuple[str, str, Any]] = [
    ("TOML integer for a float", "bo.gp.noise_floor", 0),
]


def with_(path: str, value: Any) -> dict[str, Any]:
    raw = copy.deepcopy(BASE)
    *parents, key = path.split(".")
    table = raw
    for p in parents:
        table = table.setdefault(p, {})
    if value is MISSING:
        del table[key]
    else:
        table[key] = value
    return raw


def today(raw: dict[str, Any]) -> str:
    try:
        config_from_dict(raw)
    except ConfigError as err:
        return str(err)
    return "(accepted)"


def theirs(raw: dict[str, Any]) -> tuple[str, str]:
    try:
        bo = validate(raw["bo"])
    except Invalid as invalid:
        return str(invalid), one_line(invalid)
    return "(accepted)", f"(accepted: noise_floor = {bo.gp.noise_floor!r})"


def cell(text: str) -> str:
    return "`" + text.replace("\n", " / ").replace("|", "\\|").replace("`", "'") + "`"


def import_seconds(code: str, repeats: int = 7) -> float:
    """Median wall time of ``python -c code`` (a fresh interpreter each time)."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def installed_kib(name: str) -> float:
    dist = importlib.metadata.distribution(name)
    return sum(f.size or 0 for f in dist.files or []) / 1024


def code_lines(source: str) -> int:
    """Lines of code: not blank, not a comment, not a docstring."""
    tree = ast.parse(source)
    docs = set()
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(body, list) and body and isinstance(body[0], ast.Expr):
            if isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
                docs.update(range(body[0].lineno, body[0].end_lineno + 1))
    lines = source.splitlines()
    return sum(
        1
        for i, line in enumerate(lines, 1)
        if line.strip() and not line.strip().startswith("#") and i not in docs
    )


def main() -> None:
    core = importlib.metadata.version("pydantic-core")
    version = importlib.metadata.version("pydantic")
    print(f"pydantic {version}, pydantic-core {core}, Python {sys.version.split()[0]}\n")
    print("| input | value | today (wm_bo.bo.validation) | pydantic, formatted | pydantic, raw |")
    print("|---|---|---|---|---|")
    for label, path, value in CASES + ACCEPTED:
        raw = with_(path, value)
        mine = today(raw)
        raw_text, formatted = theirs(raw)
        shown = f"{path} left out" if value is MISSING else f"{path} = {value!r}"
        print(f"| {label} | {cell(shown)} | {cell(mine)} | {cell(formatted)} | {cell(raw_text)} |")

    passed, failed = 0, []
    for path, value, words in TEST_WORDS:
        raw = with_(path, value)
        if path.endswith("mc_samples"):
            raw["bo"]["acquisition"] = "qei"
            raw["bo"]["acquisition_options"] = {"mc_samples": value}
        mine, (_, formatted) = today(raw), theirs(raw)
        assert all(w in mine for w in words), (path, mine)  # today's lines pass them all
        missing = [w for w in words if w not in formatted]
        passed += not missing
        failed += [f"{path} = {value!r}: lacks {', '.join(map(repr, missing))}"] if missing else []
    print(f"\nthe existing tests' required words: today's lines hold all {len(TEST_WORDS)};")
    print(f"pydantic's formatted lines hold them in {passed} of {len(TEST_WORDS)}; failing:")
    print("\n".join(f"  {line}" for line in failed))

    names = "BaseModel, Field, ValidationError, create_model"
    plain = import_seconds("pass")
    ours = import_seconds("import difflib, math, types, typing")  # validation.py's imports
    torch = import_seconds("import wm_bo.bo", repeats=3)
    pyd = import_seconds(f"from pydantic import {names}")
    after = (
        "import time, wm_bo.experiment.config; t = time.perf_counter(); "
        f"from pydantic import {names}; print(time.perf_counter() - t)"
    )
    runs = [
        subprocess.run([sys.executable, "-c", after], capture_output=True, text=True, check=True)
        for _ in range(3)
    ]
    later = statistics.median(float(r.stdout) for r in runs)
    start = time.perf_counter()
    create_model("Probe", __config__=STRICT, x=(int, 1), y=(Literal["a", "b"], "a"))
    build = time.perf_counter() - start
    ms = {k: f"{v * 1e3:.0f} ms" for k, v in dict(plain=plain, later=later).items()}
    ms.update(
        {
            k: f"+{(v - plain) * 1e3:.0f} ms"
            for k, v in dict(ours=ours, torch=torch, pyd=pyd).items()
        }
    )
    print(f"\nimport, median of 7 fresh interpreters (python -c pass: {ms['plain']}):")
    print(f"  wm_bo/bo/validation.py's own imports (difflib, math, types, typing): {ms['ours']}")
    print(f"  wm_bo.bo (torch, botorch; every command loads it; median of 3): {ms['torch']}")
    print(f"  pydantic ({names}): {ms['pyd']}")
    print(f"  pydantic once wm_bo.experiment.config is loaded (median of 3): +{ms['later']}")
    print(f"  a first small model, built after the import: {build * 1e3:.1f} ms")

    names = (
        "pydantic",
        "pydantic-core",
        "annotated-types",
        "typing-inspection",
        "typing-extensions",
    )
    print("\ninstalled size (KiB):", ", ".join(f"{n} {installed_kib(n):.0f}" for n in names))
    for n in names:
        requires = importlib.metadata.requires(n) or []
        print(f"  {n} requires: {', '.join(r for r in requires if 'extra ==' not in r) or '-'}")

    prototype = Path(__file__).read_text().split("# PYDANTIC-BEGIN")[1]
    prototype = prototype.split("# PYDANTIC-END")[0]
    ours = code_lines(inspect.getsource(validation_module))
    checks = inspect.getsource(settings_module).split("# --- the validator")[1].split("\n", 1)[1]
    post_init = inspect.getsource(settings_module.GPOptions.__post_init__)
    print(
        "\nlines of code (no blanks, comments, docstrings): the pydantic prototype "
        f"{code_lines(prototype)}; ours: wm_bo/bo/validation.py {ours} (shared with the config "
        f"and study loaders), settings.py's checks {code_lines(checks)}, GPOptions.__post_init__ "
        f"{code_lines(textwrap.dedent(post_init))}"
    )


if __name__ == "__main__":
    main()
