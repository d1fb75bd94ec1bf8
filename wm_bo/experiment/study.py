"""A study: problems x methods x seeds, each an ordinary run folder, run in parallel processes.

A study file (TOML)::

    name = "claims"                   # required
    description = ""
    seeds = 10                        # n (seeds 0 .. n-1) or a list of integers >= 0
    methods = ["wmbo_ei", "wmbo_lb"]  # method ids (wm_bo.experiment.baselines) ...
    imports = ["mylab.acq"]           # modules imported first, here and in every worker
    best_known = "best_known.json"    # optional, relative to this file; see below

    [methods.my_ucb]                  # ... or methods of one's own, as data (then a problem
    kind = "wmbo"                     # without its own list runs every declared method;
    acquisition = "mylab.acq:gp_ucb"  # wm_bo.experiment.methods)

    [problems.washer_9dv]             # a built-in problem id (wm_bo.experiment.problems) ...
    [problems.branin]
    n_init = 5                        # ... optionally with another budget,
    n_iter = 25
    methods = ["wmbo_ei", "random"]   # its own methods (default: the study's)
    [problems.case1_paper]            # ... or any id with a run config: its DVs, budget,
    config = "../case1_5dv_ei.toml"   # model, simulation and BO options (relative path)
    duration = 20.0                   # washer problems: simulated seconds of each run
    [problems.bumpy]                  # ... or a function of one's own:
    function = "mylab.problems:bumpy" # a callable of n x d points, or a SyntheticTestFunction
    bounds = [[0.0, 1.0], [0.0, 1.0]] # (a callable's box), optimum = 0.0, unit = "J",
    n_init = 6                        # and its budget (required)
    n_iter = 10

    [[claims]]                        # claims the report tests (wm_bo.experiment.claims);
    kind = "paired_faster"            # without any, the report has no claims' sections
    a = "wmbo_ei"
    b = "wmbo_lb"

``best_known`` is a JSON object from problem id to its best known value (a number, or
``{"value": v, "source": "how it was found"}``); without an entry, a test function's best
known value is its known optimum and a washer problem's the best value the study itself saw
(labelled so in the outputs). The file given in the study, else the repository's
``results/best_known.json`` when it exists, is read.

``wm-bo study FILE --out DIR`` writes ``DIR/runs/<problem>/<method>/seed_<k>/`` (one run
folder each), then ``runs.csv``, ``curves.csv``, ``figures/`` and ``REPORT.md``
(:mod:`wm_bo.experiment.study_report`). ``--quick`` keeps 2 seeds, cuts every budget to
``QUICK_N_INIT`` + ``QUICK_N_ITER`` and simulates ``QUICK_DURATION`` seconds: an end-to-end
check, not a result.

The runs go through the evaluations' own execution layer (:mod:`wm_bo.evaluators`), one run
an item: ``--jobs`` at a time in local worker processes, or, with ``--scheduler``, one Dask
task each, as many at a time as the cluster has worker threads. On a cluster the study folder
must be on a file system that every worker sees at the same path (each run writes its own
folder there), and every worker needs the project's environment, as for ``evaluator.kind =
"dask"`` (``docs/cluster.md``).

Faults: a worker that dies takes only its run with it. The run's rows are on disk, so it is
submitted again (once: :data:`~wm_bo.evaluators.DEFAULT_RETRIES`) and the fresh worker
resumes it from its last row: the final history is that of an uninterrupted run. A run lost
more often is reported as an error of that run; the study goes on, and ``--resume`` continues
it later. A scheduler that goes away stops the study with
:class:`~wm_bo.errors.RunStoppedError`; finished rows are on disk. If the study process
itself stops, its local workers end with it (:mod:`wm_bo.parent_watch`) and its queued Dask
runs are released; a run already on a Dask worker goes on to its end (its folder lock keeps a
``--resume`` that starts meanwhile from writing it twice).

``DIR/cache/`` keeps the washer evaluations that runs share (each seed's starting design,
which several methods start from, and the standard design that every wm-bo washer run
simulates first), so that each is simulated once (:mod:`wm_bo.evaluation_cache`); the
histories are the same without it (``--no-cache``), and deleting it loses nothing.
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import sys
import threading
import time
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from tqdm.auto import tqdm
from tqdm.std import tqdm as tqdm_base

from wm_bo.bo.validation import suggestion
from wm_bo.errors import MissingFileError
from wm_bo.evaluators import (
    DaskEvaluator,
    FaultText,
    ProcessEvaluator,
    available_cores,
    check_workers,
)
from wm_bo.experiment.baselines import Method
from wm_bo.experiment.claims import Claim, claims_from_list
from wm_bo.experiment.config import (
    ConfigError,
    check_budget,
    check_range,
    load_config,
    typed_table,
)
from wm_bo.experiment.config_file import read_toml
from wm_bo.experiment.imports import add_to_path, import_modules
from wm_bo.experiment.methods import METHODS, method_catalog
from wm_bo.experiment.problems import (
    BUILTIN_PROBLEMS,
    FunctionSpecError,
    Problem,
    builtin_problem,
    config_problem,
    function_problem,
)
from wm_bo.experiment.store import RunMismatchError, read_own_json, run_lock, write_json
from wm_bo.experiment.study_run import is_complete, run_task
from wm_bo.parent_watch import ParentGoneError, current_guard

STUDY_JSON = "study.json"
CACHE = "cache"
"""``DIR/cache``: the washer evaluations the runs share (:mod:`wm_bo.evaluation_cache`)."""
DEFAULT_SEEDS = 10
QUICK_SEEDS = 2
QUICK_N_INIT = 4
QUICK_N_ITER = 3
QUICK_DURATION = 5.0
REPO_ROOT = Path(__file__).resolve().parents[2]
DEFAULT_BEST_KNOWN = REPO_ROOT / "results" / "best_known.json"


@dataclass(frozen=True)
class BestKnown:
    """A problem's best known value and where it comes from.

    Attributes:
        value: The value (objective units; NaN if none is known yet).
        source: ``"known optimum"``, ``"file: <path> (<its note>)"`` or
            ``"best seen in this study"``.

    """

    value: float
    source: str


@dataclass(frozen=True)
class Task:
    """One run of a study.

    Attributes:
        problem: The problem.
        method: The method's id (a built-in's or one the study file declares).
        seed: The run seed.
        spec: The method itself (it travels with the task to a worker); default: the
            built-in method of that id.
        imports: Modules a worker imports before it runs (the study file's ``imports``).

    """

    problem: Problem
    method: str
    seed: int
    spec: Method | None = None
    imports: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.spec is None:
            object.__setattr__(self, "spec", METHODS[self.method])

    @property
    def method_spec(self) -> Method:
        """The method (``spec``, filled in)."""
        assert self.spec is not None  # __post_init__ fills it
        return self.spec

    @property
    def key(self) -> str:
        """``problem/method/seed_k``: the run folder below ``DIR/runs``."""
        return f"{self.problem.id}/{self.method}/seed_{self.seed}"


@dataclass(frozen=True)
class Study:
    """A validated study file.

    Attributes:
        name: Short name.
        description: Free text.
        seeds: The run seeds.
        problems: The problems, in file order.
        methods: Problem id to its method ids.
        catalog: Method id to method: the built-in ones and those the study file declares.
        best_known: Problem id to the value the best-known file gives.
        path: The study file.
        imports: Modules imported before the study runs, here and in every worker (where a
            researcher's acquisition registers itself, say).
        notes: One line each on what the study changes of its problems' own settings.
        claims: The claims its report tests (:mod:`wm_bo.experiment.claims`); none: no
            claims' sections.

    """

    name: str
    seeds: tuple[int, ...]
    problems: tuple[Problem, ...]
    methods: dict[str, tuple[str, ...]]
    description: str = ""
    best_known: dict[str, BestKnown] = field(default_factory=dict)
    path: str = ""
    catalog: dict[str, Method] = field(default_factory=lambda: dict(METHODS))
    imports: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    claims: tuple[Claim, ...] = ()

    def tasks(self) -> list[Task]:
        """Every (problem, method, seed), seed by seed.

        A study stopped part way is then a smaller study over every problem and method.
        """
        return [
            Task(p, m, s, self.catalog[m], self.imports)
            for s in self.seeds
            for p in self.problems
            for m in self.methods[p.id]
        ]

    def quick(self) -> Study:
        """The ``--quick`` version: 2 seeds, tiny budgets, short simulations."""
        problems = tuple(
            p.with_budget(min(p.n_init, QUICK_N_INIT), min(p.n_iter, QUICK_N_ITER)).with_duration(
                QUICK_DURATION
            )
            for p in self.problems
        )
        # The washer's best-known values are for its full-length runs, not these.
        washer = {p.id for p in problems if p.is_washer}
        best = {k: v for k, v in self.best_known.items() if k not in washer}
        return dataclasses.replace(
            self, seeds=self.seeds[:QUICK_SEEDS], problems=problems, best_known=best
        )

    def _declared(self) -> list[str]:
        return [m for m in self.catalog if m not in METHODS]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready form (``study.json``)."""
        # A declared function's unit, which its figures name (wm-bo figures redraws them).
        units = {p.id: p.unit for p in self.problems if p.unit}
        return {
            "name": self.name,
            "description": self.description,
            "path": self.path,
            "seeds": list(self.seeds),
            "problems": [p.fingerprint() for p in self.problems],
            "methods": {k: list(v) for k, v in self.methods.items()},
            **(
                {"declared": {m: self.catalog[m].fingerprint() for m in self._declared()}}
                if self._declared()
                else {}
            ),
            "best_known": {k: dataclasses.asdict(v) for k, v in self.best_known.items()},
            **({"claims": [dataclasses.asdict(c) for c in self.claims]} if self.claims else {}),
            **({"units": units} if units else {}),
        }


# --- loading ---------------------------------------------------------------------------------


def _ids(where: str, value: Any, allowed: Mapping[str, Any]) -> tuple[str, ...]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise ConfigError(f"{where} must be a non-empty list of ids; allowed: {', '.join(allowed)}")
    for v in value:
        if v not in allowed:
            raise ConfigError(
                f"{where}: {v!r} is not known{suggestion(v, allowed)}; allowed: "
                f"{', '.join(allowed)}"
            )
    if len(set(value)) != len(value):
        raise ConfigError(f"{where} names a method twice; allowed: each id once")
    return tuple(value)


def _seeds(value: Any) -> tuple[int, ...]:
    if isinstance(value, int) and not isinstance(value, bool):
        check_range("seeds", value, value >= 1, "an integer >= 1 or a list of integers >= 0")
        return tuple(range(value))
    ok = (
        isinstance(value, list)
        and value
        and all(isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value)
        and len(set(value)) == len(value)
    )
    if not ok:
        raise ConfigError(
            f"seeds = {value!r} is not allowed; allowed: an integer >= 1 or a list of distinct "
            "integers >= 0"
        )
    return tuple(value)


_FOLDER_ID = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


def _folder_name(where: str, value: str) -> None:
    """A problem's or method's id names run folders: no path separators, no leading dot."""
    if not _FOLDER_ID.fullmatch(value):
        raise ConfigError(
            f"{where}: the id names its run folders; allowed: letters, digits, '_', '.' and "
            "'-', not starting with '.' or '-'"
        )


def _imports(value: Any, base: Path) -> tuple[str, ...]:
    """``imports``: module names, imported now (with the study file's folder on the path)."""
    if not all(isinstance(v, str) for v in value):
        raise ConfigError("imports must be a list of module names, such as 'mylab.acq'")
    names = tuple(value)
    add_to_path(base)
    import_modules(names, "imports")
    return names


def replaced_settings(
    problems: list[Problem], methods: Mapping[str, tuple[str, ...]], catalog: Mapping[str, Method]
) -> list[str]:
    """A note for each wm-bo method that replaces any of a run config's own ``[bo]`` settings.

    Each names every setting the method changes (its fingerprint's fields, the budget aside:
    a method's small LHS is its own), with the run config's value beside the method's.
    """
    notes = []
    for p in problems:
        if p.config is None or p.id in BUILTIN_PROBLEMS:
            continue
        bo = p.config.bo
        mine = bo.fingerprint()
        for m in methods[p.id]:
            method = catalog[m]
            if not method.is_wmbo:
                continue
            ran = method.bo_settings(bo)
            theirs = ran.fingerprint()
            changed = [
                k
                for k in dict.fromkeys([*mine, *theirs])
                if k not in ("n_init", "n_iter") and mine.get(k) != theirs.get(k)
            ]
            if changed:
                what = "; ".join(
                    f"{k} = {_setting_text(ran, k)} in place of the run config's "
                    f"{_setting_text(bo, k)}"
                    for k in changed
                )
                notes.append(f"problems.{p.id}: method {m} runs {what}")
    return notes


def _setting_text(settings: Any, field_name: str) -> str:
    """A settings field as a note shows it (an option table as its own fields)."""
    value = getattr(settings, field_name)
    return repr(dict(value) if isinstance(value, Mapping) else value)


def _problem(problem_id: str, table: Any, base: Path) -> tuple[Problem, Any]:
    where = f"problems.{problem_id}"
    _folder_name(f"problems.{problem_id!r}", problem_id)
    hints = {
        "config": str,
        "function": str,
        "bounds": list,
        "optimum": float,
        "unit": str,
        "n_init": int,
        "n_iter": int,
        "duration": float,
        "methods": list,
    }
    table = typed_table(table, hints, where)
    if "function" in table:
        problem = _function_problem(problem_id, table)
    elif "config" in table:
        if problem_id in BUILTIN_PROBLEMS:
            raise ConfigError(
                f"{where}.config: {problem_id!r} is a built-in problem; allowed: another id "
                "for a run config"
            )
        problem = config_problem(problem_id, load_config(base / table["config"]))
    else:
        try:
            problem = builtin_problem(problem_id)
        except ValueError as err:
            raise ConfigError(f"{where}: {err}") from None
    n_init, n_iter = table.get("n_init", problem.n_init), table.get("n_iter", problem.n_iter)
    check_budget(where, n_init, n_iter)
    problem = problem.with_budget(n_init, n_iter)
    if "duration" in table:
        if not problem.is_washer:
            raise ConfigError(f"{where}.duration: {problem_id} is not a washer problem")
        d = table["duration"]
        check_range(f"{where}.duration", d, 0 < d <= 3600, "seconds in (0, 3600]")
        problem = problem.with_duration(d)
    return problem, table.get("methods")


def _function_problem(problem_id: str, table: Mapping[str, Any]) -> Problem:
    """``[problems.<id>] function = "package.module:attribute"``: one's own function.

    Raises:
        ConfigError: for a function that names nothing usable, or a missing budget; an error
            of the function's own code is raised as it is (a bug, not bad input).

    """
    where = f"problems.{problem_id}"
    if "config" in table or problem_id in BUILTIN_PROBLEMS:
        raise ConfigError(
            f"{where}.function: a problem is a function or a run config, and {problem_id!r} "
            "must not be a built-in id; allowed: function with another id"
        )
    for key in ("n_init", "n_iter"):
        if key not in table:
            raise ConfigError(f"{where}.{key} is missing; it is required for a function")
    try:
        return function_problem(
            problem_id,
            table["function"],
            table["n_init"],
            table["n_iter"],
            bounds=table.get("bounds"),
            optimum=table.get("optimum"),
            unit=table.get("unit", ""),
        )
    except FunctionSpecError as err:
        raise ConfigError(f"{where}.function = {table['function']!r}: {err}") from None


def _shown(path: Path) -> str:
    """A path as a report names it: relative to the repository when inside it.

    So a committed report does not carry the checkout's path on the machine that ran it.
    """
    try:
        return str(path.resolve().relative_to(REPO_ROOT))
    except ValueError:
        return str(path)


def _best_known_file(path: Path) -> dict[str, BestKnown]:
    try:
        raw = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"best_known: {path} does not exist") from None
    except (OSError, json.JSONDecodeError) as err:
        raise ConfigError(f"best_known: {path} is not a readable JSON file: {err}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"best_known: {path} must hold an object of problem id to value")
    out = {}
    for key, entry in raw.items():
        note = ""
        if isinstance(entry, dict):
            note = str(entry.get("source", ""))
            entry = entry.get("value")
        if not isinstance(entry, int | float) or isinstance(entry, bool):
            raise ConfigError(f"best_known: {path}: {key} must be a number or {{value, source}}")
        source = f"file: {_shown(path)}" + (f" ({note})" if note else "")
        out[key] = BestKnown(float(entry), source)
    return out


def _same_settings(best: dict[str, BestKnown], problems: list[Problem]) -> dict[str, BestKnown]:
    """The committed best-known values of the problems still at their built-in settings.

    ``results/best_known.json`` was measured on the built-in washer problems (120 s runs, the
    default model); a problem given another duration (or model) is another function.
    """
    kept = dict(best)
    for p in problems:
        if p.id in kept and p.is_washer and p.id in BUILTIN_PROBLEMS:
            ours = p.config.result_fields()  # type: ignore[union-attr]
            builtin = builtin_problem(p.id).config.result_fields()  # type: ignore[union-attr]
            if (ours["simulation"], ours["model"]) != (builtin["simulation"], builtin["model"]):
                del kept[p.id]
    return kept


def _misplaced(method: Method, problem: Problem) -> str | None:
    """Why ``method`` cannot run on ``problem`` (the rest of a one-line error), or None.

    Only what the problem's data rule out: log f needs a function that is > 0.
    """
    settings = method.settings or {}
    log_outcome = (settings.get("gp") or {}).get("log_outcome")
    if log_outcome and (problem.optimum is None or problem.optimum < 0):
        return (
            "which models log f; allowed: it on a test function whose optimum is >= 0 "
            "(f > 0 elsewhere)"
        )
    return None


def _problems(
    tables: Mapping[str, Any],
    base: Path,
    catalog: Mapping[str, Method],
    default_methods: tuple[str, ...] | None,
) -> tuple[list[Problem], dict[str, tuple[str, ...]]]:
    """The study's problems and each one's methods (its own list, else the study's).

    Raises:
        ConfigError: for a problem without methods, or a method its data rule out.

    """
    problems, methods = [], {}
    for problem_id, table in tables.items():
        problem, own = _problem(problem_id, table, base)
        if own is not None:
            methods[problem_id] = _ids(f"problems.{problem_id}.methods", own, catalog)
        elif default_methods is not None:
            methods[problem_id] = default_methods
        else:
            raise ConfigError(f"problems.{problem_id}.methods is missing and so is study.methods")
        for method_id in methods[problem_id]:
            why = _misplaced(catalog[method_id], problem)
            if why:
                raise ConfigError(f"problems.{problem_id}.methods has {method_id!r}, {why}")
        problems.append(problem)
    return problems, methods


def study_from_dict(raw: Mapping[str, Any], base: Path = Path(".")) -> Study:
    """Validate a study table (as read from TOML); paths are relative to ``base``.

    Raises:
        ConfigError: naming the first offending key and what is allowed there.

    """
    top = {
        "name": str,
        "description": str,
        "seeds": int | list,
        "methods": list | dict,
        "imports": list,
        "best_known": str,
        "problems": dict,
        "claims": list,
    }
    raw = typed_table(raw, top, "study")
    for key in ("name", "problems"):
        if key not in raw:
            raise ConfigError(f"study.{key} is missing; it is required")
    if not raw["problems"]:
        raise ConfigError("problems is empty; allowed: at least one [problems.<id>] table")
    imports = _imports(raw.get("imports", []), base)
    seeds = _seeds(raw.get("seeds", DEFAULT_SEEDS))
    given = raw.get("methods")
    declared: dict[str, Any] = given if isinstance(given, dict) else {}
    for method_id in declared:
        _folder_name(f"methods.{method_id!r}", method_id)
    catalog = method_catalog(declared)
    # methods = [...]: every problem's default; [methods.<id>] tables: the declared ones.
    default_methods = (
        _ids("methods", raw["methods"], catalog)
        if isinstance(raw.get("methods"), list)
        else tuple(declared) or None
    )
    problems, methods = _problems(raw["problems"], base, catalog, default_methods)
    if "best_known" in raw:
        best_known = _best_known_file(base / raw["best_known"])
    elif DEFAULT_BEST_KNOWN.exists():
        best_known = _same_settings(_best_known_file(DEFAULT_BEST_KNOWN), problems)
    else:
        best_known = {}
    return Study(
        name=raw["name"],
        description=raw.get("description", ""),
        seeds=seeds,
        problems=tuple(problems),
        methods=methods,
        best_known=best_known,
        catalog=catalog,
        imports=imports,
        notes=tuple(replaced_settings(problems, methods, catalog)),
        claims=claims_from_list(raw.get("claims", []), list(catalog), [p.id for p in problems]),
    )


def load_study(path: str | Path) -> Study:
    """Read and validate a study file.

    Raises:
        ConfigError: if the file is missing, is not TOML or is not a valid study; the
            message starts with the file's path.

    """
    path = Path(path)
    raw = read_toml(path, "study")
    try:
        study = study_from_dict(raw, path.parent)
    except ConfigError as err:
        raise ConfigError(f"study {path}: {err}") from None
    return dataclasses.replace(study, path=str(path))


# --- running ---------------------------------------------------------------------------------


Work = tuple[Task, str, "str | None"]
"""One run as a worker gets it: the task, its run folder, the study's cache folder (or None)."""
RUN_FAULTS = FaultText(
    name=lambda item: f"run {item[0].key}", on_retry="it resumes from its last row"
)
"""How the fault warnings name a run, and what a retried one does."""


def run_work(item: Work) -> tuple[str, str, str]:
    """Run one task in a worker (a pool's or a Dask cluster's); returns ``(key, status, error)``.

    A run's own error comes back as its status ``"error"``, so that the other runs go on.
    """
    import torch

    task, run_dir, cache = item
    # One BO run's linear algebra is small; several runs share the cores instead. A fixed
    # thread count also keeps a resumed run's floating point equal to an uninterrupted one's.
    torch.set_num_threads(1)
    # The run's progress bar is off, but tqdm still makes its lock, by default a named
    # semaphore held by the resource tracker it shares with the study: a pool worker ended by
    # SIGKILL (a fault, or the pool's close) cannot release it, and the tracker's warning of a
    # "leaked semaphore" would end the study's output. A thread lock is all one worker needs.
    tqdm_base.set_lock(threading.RLock())  # every tqdm class's (a subclass has none of its own)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        import_modules(task.imports, "imports")
        try:
            # A pool worker's guard stops the run once the study is gone; a Dask worker's
            # parent is its nanny: no guard there.
            status = run_task(
                task.problem, task.method_spec, task.seed, run_dir, current_guard(), cache
            )
        except ParentGoneError:
            os._exit(1)  # the study is gone: so is this worker (its lock goes with it)
    return task.key, *status


def _lost(item: Work, reason: str, elapsed_s: float) -> tuple[str, str, str]:
    """A run lost past its retries (its worker died each time): an error of that run.

    Its line (``run KEY failed: …``) says what died, without the ``worker lost:`` that heads
    a failed evaluation's reason in a history: a run's line has always read that way.
    """
    return item[0].key, "error", f"{reason.removeprefix('worker lost: ')}; --resume continues it"


def _start(study: Study, out: Path, resume: bool) -> None:
    """Create ``DIR/study.json`` or check that ``--resume`` finds a study there."""
    path = out / STUDY_JSON
    if not resume:
        if path.exists():
            raise RunMismatchError(
                f"--out {out} already holds a study; allowed: --resume to continue it, or a "
                "new --out"
            )
        out.mkdir(parents=True, exist_ok=True)
        write_json(path, study.to_dict())
        return
    if not path.exists():
        raise MissingFileError(f"--resume: {path} does not exist; allowed: a folder a study wrote")
    stored = read_own_json(path)
    if stored.get("name") != study.name:
        raise RunMismatchError(
            f"--resume: {out} holds study {stored.get('name')!r}, not {study.name!r}; allowed: "
            "the same study file, or a new --out"
        )
    # Methods, seeds or problems may be added: each run checks its own config.json.
    write_json(path, study.to_dict())


def available_methods(study: Study) -> tuple[Study, list[str]]:
    """The study without the methods whose package is missing, and a note for each."""
    notes: list[str] = list(study.notes)
    methods = {}
    for problem_id, ids in study.methods.items():
        kept = []
        for m in ids:
            note = study.catalog[m].missing()
            if note is None:
                kept.append(m)
            elif note not in notes:
                notes.append(note)
        methods[problem_id] = tuple(kept)
    return dataclasses.replace(study, methods=methods), notes


def run_dir(out: Path, task: Task) -> Path:
    """The run folder of a task."""
    return out / "runs" / task.key


def _runs_evaluator(jobs: int, scheduler: str) -> ProcessEvaluator | DaskEvaluator:
    """Where the runs go: ``jobs`` local worker processes, or the Dask cluster at ``scheduler``.

    The evaluations' own layer (:mod:`wm_bo.evaluators`), with its retry of a run whose
    worker died and its parent watch; no time limit (a run takes what its budget takes).
    One Dask task per worker thread: a run waiting on a busy worker would not move to an
    idle one.
    """
    if scheduler:
        return DaskEvaluator(
            scheduler,
            tasks_per_thread=1,
            address_option="--scheduler",
            needed_by="wm-bo study --scheduler",
            kept="every finished row is on disk",
        )
    return ProcessEvaluator(jobs)


def _execute(
    work: list[Work],
    jobs: int,
    scheduler: str,
    record: Callable[[str, str, str], None],
) -> None:
    """Run every task and ``record(key, status, error)`` each as it ends.

    On a local pool of ``jobs`` spawned processes, or on the Dask cluster at ``scheduler``.
    """
    with _runs_evaluator(jobs, scheduler) as runs:
        for result in runs.imap(run_work, work, _lost, text=RUN_FAULTS, ordered=False):
            record(*result)


def run_study(
    study: Study,
    out: str | Path,
    *,
    resume: bool = False,
    jobs: int = 0,
    progress: bool = True,
    scheduler: str = "",
    cache: bool = True,
) -> dict[str, Any]:
    """Run (or resume) every run of a study, ``jobs`` at a time in worker processes.

    Finished runs are reused; the others start or resume. Workers are spawned processes,
    each with one torch thread; ``jobs = 0`` means one per available core. With a
    ``scheduler``, the runs go to that Dask cluster instead, as many at a time as it has
    worker threads (the module's docstring: the folder must be shared).

    Args:
        study: The validated study (``Study.quick()`` for ``--quick``).
        out: The study folder.
        resume: Continue the study in ``out``.
        jobs: Runs at a time (0: one per core); unused with a ``scheduler``.
        progress: Show a tqdm bar over runs, with the estimated time left.
        scheduler: A Dask scheduler's address (``tcp://host:port``); empty: a local pool.
        cache: Keep the washer runs' shared designs (each seed's starting design, the
            standard design) in ``DIR/cache`` and simulate each once
            (:mod:`wm_bo.evaluation_cache`); False: every run simulates its own. Either way
            every run's history is the same: a simulation is deterministic.

    Returns:
        ``{"notes": [...], "reused": n, "done": n, "errors": {key: message}, "wall_time_s": s}``.

    Raises:
        RunMismatchError: ``out`` holds another study, or a run folder of another run.
        FolderInUseError: another process is running a study in ``out``.
        UserInputError: for ``jobs`` outside :func:`~wm_bo.evaluators.check_workers`' range.

    """
    jobs = check_workers(jobs, "jobs")  # before anything is written, as the CLI's --jobs
    out = Path(out)
    with run_lock(out):  # one study per folder: a second would write the same files
        return _run_locked(study, out, resume, jobs, progress, scheduler, cache)


def _run_locked(
    study: Study,
    out: Path,
    resume: bool,
    jobs: int,
    progress: bool,
    scheduler: str,
    cache: bool,
) -> dict[str, Any]:
    """The body of :func:`run_study`, with the study folder's lock held."""
    _start(study, out, resume)
    study, notes = available_methods(study)
    for note in notes:
        print(note, file=sys.stderr)
    tasks = study.tasks()
    todo = [t for t in tasks if not is_complete(run_dir(out, t), t.problem, t.method_spec, t.seed)]
    summary: dict[str, Any] = {"notes": notes, "reused": len(tasks) - len(todo), "done": 0}
    errors: dict[str, str] = {}
    jobs = min(jobs or available_cores(), max(len(todo), 1))
    start = time.perf_counter()
    bar = tqdm(
        total=len(tasks),
        initial=summary["reused"],
        disable=not progress,
        desc=study.name,
        unit="run",
        dynamic_ncols=True,
    )

    def record(key: str, status: str, error: str) -> None:
        if status == "error":
            errors[key] = error
        elif status == "reused":  # finished, but left to its worker (an older folder's names)
            summary["reused"] += 1
        else:
            summary["done"] += 1
        bar.set_postfix(last=key, errors=len(errors), refresh=False)
        bar.update(1)

    try:
        # Absolute paths: a Dask worker need not share the study's working directory.
        shared = str((out / CACHE).resolve()) if cache else None
        work = [(t, str(run_dir(out, t).resolve()), shared) for t in todo]
        if work:
            _execute(work, jobs, scheduler, record)
    finally:
        bar.close()
    summary["errors"] = errors
    summary["wall_time_s"] = time.perf_counter() - start
    return summary
