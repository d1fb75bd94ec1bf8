"""The held-out benchmark's problems, split by family into a tuning and a held-out set.

``configs/benchmark/split.toml`` (shipped as ``wm_bo/configs/benchmark/split.toml``) fixes the
problems, the split, the budget rule and the rule that chooses a default method, before any
tuning. Each test-function problem is an attribute of this module, a
:class:`~wm_bo.experiment.benchmark.TransformedFunction` built on first use, so a study file
names it as any function of one's own::

    [problems.levy9_shift]
    function = "wm_bo.experiment.benchmark_suite:levy9_shift"
    n_init = 18
    n_iter = 72

The washer problems are the study's built-in ``washer_5dv`` and ``washer_9dv``.
``configs/studies/benchmark.toml`` lists every problem so (:meth:`SuiteProblem.study_table`).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from wm_bo.experiment.benchmark import TransformedFunction, parse_transform
from wm_bo.experiment.config import typed_table
from wm_bo.experiment.config_file import ConfigError, read_toml

SPLIT_FILE = "configs/benchmark/split.toml"
"""The split, below the package (``wm_bo/configs`` links to the repository's ``configs/``)."""
WASHER = "washer"
"""The family of the washer problems (built-in problems, not transformed functions)."""
SETS = ("tuning", "held_out")
MODULE = __name__
"""What a study file's ``function`` names the problems' functions in."""

_BUDGET_KEYS = ("init_per_dim", "min_init", "total_per_dim", "min_total")
_PROBLEM_HINTS = {
    "family": str,
    "dim": int,
    "transforms": list,
    "seed": int,
    "n_init": int,
    "n_iter": int,
}


@dataclass(frozen=True)
class SuiteProblem:
    """One problem of the benchmark.

    Attributes:
        name: Its id: the study's problem id and this module's attribute.
        family: A family of :data:`~wm_bo.experiment.benchmark.FAMILIES`, or ``"washer"``.
        dim: The family's dimension (the washer's: its DVs).
        transforms: The chain, in order, the first next to the BoTorch function.
        seed: Seeds the chain's draws (not the runs': those are the study's seeds).
        n_init: Size of the initial design.
        n_iter: Evaluations after it.
        set: ``"tuning"`` or ``"held_out"``.

    """

    name: str
    family: str
    dim: int
    transforms: tuple[str, ...]
    seed: int
    n_init: int
    n_iter: int
    set: str

    @property
    def d(self) -> int:
        """The problem's variables, inert ones included."""
        kinds = [parse_transform(t) for t in self.transforms]
        return self.dim + sum(int(k) for kind, k in kinds if kind == "inert" and k is not None)

    @property
    def is_washer(self) -> bool:
        """Whether it is one of the built-in washer problems."""
        return self.family == WASHER

    def function(self) -> TransformedFunction:
        """The transformed test function.

        Raises:
            ValueError: for a washer problem, or a chain :func:`~wm_bo.experiment.benchmark.chain`
                refuses.

        """
        if self.is_washer:
            raise ValueError(f"{self.name} is a washer problem, not a test function")
        return TransformedFunction(self.family, self.dim, self.transforms, self.seed)

    def study_table(self) -> dict[str, Any]:
        """Its ``[problems.<name>]`` table in a study file."""
        budget = {"n_init": self.n_init, "n_iter": self.n_iter}
        return budget if self.is_washer else {"function": f"{MODULE}:{self.name}", **budget}


@dataclass(frozen=True)
class Split:
    """The benchmark: its problems, the split by family, the budget rule and the choice rule.

    Attributes:
        tuning: The families of the tuning set.
        held_out: Those of the held-out set.
        budget: ``init_per_dim``, ``min_init``, ``total_per_dim``, ``min_total``.
        rule: The rule's fields (``regret_floor``, ``tie``, ...; the file's comments say it).
        problems: In file order.

    """

    tuning: tuple[str, ...]
    held_out: tuple[str, ...]
    budget: dict[str, int]
    rule: dict[str, Any]
    problems: tuple[SuiteProblem, ...]

    def rule_budget(self, d: int) -> tuple[int, int]:
        """``(n_init, n_iter)`` of a test-function problem of ``d`` variables by the rule."""
        b = self.budget
        n_init = max(b["min_init"], b["init_per_dim"] * d)
        return n_init, max(b["min_total"], b["total_per_dim"] * d) - n_init

    def of_set(self, name: str) -> tuple[SuiteProblem, ...]:
        """The problems of set ``name`` (``"tuning"`` or ``"held_out"``)."""
        return tuple(p for p in self.problems if p.set == name)


def _families(table: Any) -> tuple[tuple[str, ...], tuple[str, ...]]:
    split = typed_table(table, {"tuning": list, "held_out": list}, "split")
    tuning, held_out = tuple(split.get("tuning", ())), tuple(split.get("held_out", ()))
    both = set(tuning) & set(held_out)
    if both or not tuning or not held_out:
        raise ConfigError(
            f"split: {sorted(both)} in both sets; allowed: each family in one non-empty set"
        )
    return tuning, held_out


def _problem(name: str, table: Any, sets: dict[str, str]) -> SuiteProblem:
    where = f"problems.{name}"
    t = typed_table(table, _PROBLEM_HINTS, where)
    missing = [k for k in _PROBLEM_HINTS if k not in t]
    if missing:
        raise ConfigError(f"{where}: {', '.join(missing)} missing")
    if t["family"] not in sets:
        raise ConfigError(f"{where}.family = {t['family']!r} is in neither set of [split]")
    return SuiteProblem(
        name,
        t["family"],
        t["dim"],
        tuple(str(x) for x in t["transforms"]),
        t["seed"],
        t["n_init"],
        t["n_iter"],
        sets[t["family"]],
    )


def load_split(path: Path | None = None) -> Split:
    """The benchmark of a split file (default: the package's ``benchmark/split.toml``).

    Raises:
        ConfigError: for a file that is missing or malformed, or a family in both sets or
            in neither.

    """
    default = Path(str(resources.files("wm_bo") / SPLIT_FILE))
    raw = read_toml(path or default, "benchmark split")
    tuning, held_out = _families(raw.get("split"))
    sets = {**dict.fromkeys(tuning, "tuning"), **dict.fromkeys(held_out, "held_out")}
    problems = tuple(_problem(k, v, sets) for k, v in raw.get("problems", {}).items())
    budget = typed_table(raw.get("budget"), dict.fromkeys(_BUDGET_KEYS, int), "budget")
    return Split(tuning, held_out, budget, dict(raw.get("rule", {})), problems)


@functools.cache
def default_split() -> Split:
    """The package's split (read once)."""
    return load_split()


@functools.cache
def suite_function(name: str) -> TransformedFunction:
    """The test function of problem ``name`` (built once per process).

    Raises:
        KeyError: for a name that is no test-function problem of the split.

    """
    problem = {p.name: p for p in default_split().problems if not p.is_washer}[name]
    return problem.function()


def __getattr__(name: str) -> TransformedFunction:
    """``benchmark_suite.<problem>``: the problem's function, for a study's ``function``."""
    if name.startswith("__"):
        raise AttributeError(name)
    try:
        return suite_function(name)
    except KeyError:
        raise AttributeError(f"module {MODULE!r} has no problem {name!r}") from None
