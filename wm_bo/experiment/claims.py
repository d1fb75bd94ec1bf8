"""Claims a study tests, declared in its study file (``[[claims]]``), and their tests.

A study tests only the claims its file declares; the paper's two are declared in the paper's
study files (``configs/studies/study.toml``)::

    [[claims]]
    kind = "paired_faster"        # method a converges faster than method b, on each problem
    a = "wmbo_ei"                 # with both: fewer evaluations to 1 % and a lower area,
    b = "wmbo_lb"                 # paired by seed, one-sided Wilcoxon signed-rank
    name = "EI faster than LB"    # its label in claims.csv (default: "<a> faster than <b>")
    title = "EI converges faster than LB"    # its heading in REPORT.md
    labels = ["EI", "LB"]         # how the effect a − b is written

    [[claims]]
    kind = "lower_final"          # problem a's final bests are lower than problem b's, for
    a = "washer_9dv"              # each method run on both: one-sided Mann-Whitney U, each
    b = "washer_5dv"              # at its own budget; the same test at b's budget beside it

Every test of every claim is Holm-corrected together; a test supports its claim when its Holm
p is below :data:`~wm_bo.experiment.stats.ALPHA`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pandas as pd

from wm_bo.experiment.config import ConfigError, typed_table
from wm_bo.experiment.stats import ALPHA, Comparison, holm, paired_lower, unpaired_lower

KINDS: dict[str, str] = {"paired_faster": "method", "lower_final": "problem"}
"""Claim kind to what its ``a`` and ``b`` name."""


@dataclass(frozen=True)
class Claim:
    """One declared claim.

    Attributes:
        kind: One of :data:`KINDS`.
        a: The method (``paired_faster``) or problem (``lower_final``) claimed better.
        b: The one it is claimed better than.
        name: Its label in ``claims.csv``.
        title: Its heading in ``REPORT.md``.
        labels: How ``a`` and ``b`` are written in the effect ``a − b``.

    """

    kind: str
    a: str
    b: str
    name: str
    title: str
    labels: tuple[str, str]

    @property
    def effect(self) -> str:
        """The effect's label, ``a − b``."""
        return f"{self.labels[0]} − {self.labels[1]}"


def claims_from_list(
    raw: Any, methods: Sequence[str], problems: Sequence[str]
) -> tuple[Claim, ...]:
    """Validate a study file's ``[[claims]]``.

    Args:
        raw: The list of tables.
        methods: The method ids the study may name.
        problems: The study's problem ids.

    Raises:
        ConfigError: naming ``claims[k].<key>`` and what is allowed.

    """
    if not isinstance(raw, list):
        raise ConfigError("claims must be a list of [[claims]] tables")
    hints = {"kind": str, "a": str, "b": str, "name": str, "title": str, "labels": list}
    out = []
    for k, table in enumerate(raw):
        where = f"claims[{k}]"
        fields = typed_table(table, hints, where)
        for key in ("kind", "a", "b"):
            if key not in fields:
                raise ConfigError(f"{where}.{key} is missing; it is required")
        kind = fields["kind"]
        if kind not in KINDS:
            raise ConfigError(f"{where}.kind = {kind!r} is not known; allowed: {', '.join(KINDS)}")
        allowed = methods if KINDS[kind] == "method" else problems
        for key in ("a", "b"):
            if fields[key] not in allowed:
                raise ConfigError(
                    f"{where}.{key} = {fields[key]!r} is no {KINDS[kind]} of the study; "
                    f"allowed: {', '.join(allowed)}"
                )
        a, b = fields["a"], fields["b"]
        labels = fields.get("labels", [a, b])
        if len(labels) != 2 or not all(isinstance(v, str) for v in labels):
            raise ConfigError(f"{where}.labels = {labels!r}; allowed: two strings, for a and b")
        verb = "faster than" if kind == "paired_faster" else "lower than"
        out.append(
            Claim(
                kind,
                a,
                b,
                fields.get("name", f"{a} {verb} {b}"),
                fields.get("title", f"{a} {'converges' if kind == 'paired_faster' else 'ends'} "
                           f"{verb} {b}"),
                (labels[0], labels[1]),
            )
        )  # fmt: skip
    return tuple(out)


class ClaimRun(Protocol):
    """What the tests read of a study's run (``study_report.RunData``)."""

    @property
    def task(self) -> Any:  # noqa: D102
        ...

    @property
    def initial(self) -> np.ndarray:  # noqa: D102
        ...

    @property
    def complete(self) -> bool:  # noqa: D102
        ...

    @property
    def best_so_far(self) -> np.ndarray:  # noqa: D102
        ...


def censored(values: pd.Series, budget: int) -> np.ndarray:
    """Evaluations to a target, a run that never got there counted as ``budget + 1``."""
    return values.fillna(budget + 1).to_numpy(dtype=float)


def _paired_faster(claim: Claim, done: pd.DataFrame, runs: Sequence[ClaimRun]) -> list[dict]:
    rows = []
    initial = {(r.task.problem.id, r.task.method, r.task.seed): r.initial for r in runs}
    for problem_id in dict.fromkeys(done["problem"]):
        d = done[done["problem"] == problem_id]
        a = d[d["method"] == claim.a].set_index("seed")
        b = d[d["method"] == claim.b].set_index("seed")
        seeds = sorted(set(a.index) & set(b.index))
        if len(seeds) < 2:
            continue
        same = sum(
            np.array_equal(initial[(problem_id, claim.a, s)], initial[(problem_id, claim.b, s)])
            for s in seeds
        )
        note = f"LHS identical in {same} of {len(seeds)} pairs"
        budget = int(d["budget"].iloc[0])
        for metric in ("evals_to_1pct", "area"):
            x, y = a.loc[seeds, metric], b.loc[seeds, metric]
            if metric == "evals_to_1pct":
                x, y = censored(x, budget), censored(y, budget)
            rows.append(_row(claim, problem_id, metric, paired_lower(x, y), note))
    return rows


def _lower_final(claim: Claim, done: pd.DataFrame) -> list[dict]:
    rows = []
    on_a, on_b = done[done["problem"] == claim.a], done[done["problem"] == claim.b]
    for method in dict.fromkeys(on_a["method"]):
        x = on_a.loc[on_a["method"] == method, "final_best"].dropna()
        y = on_b.loc[on_b["method"] == method, "final_best"].dropna()
        if len(x) >= 2 and len(y) >= 2:
            rows.append(_row(claim, method, "final_best", unpaired_lower(x, y), ""))
    return rows


def _row(claim: Claim, subject: str, metric: str, result: Comparison, note: str) -> dict:
    return {"claim": claim.name, "subject": subject, "metric": metric, **vars(result), "note": note}


def claim_tests(
    table: pd.DataFrame, runs: Sequence[ClaimRun], claims: Sequence[Claim]
) -> pd.DataFrame:
    """Every claim's tests on the complete runs, Holm-corrected together (a row per test)."""
    done = table[table["complete"].astype(bool)] if len(table) else table
    rows: list[dict[str, Any]] = []
    for claim in claims:
        if claim.kind == "paired_faster":
            rows += _paired_faster(claim, done, runs)
        else:
            rows += _lower_final(claim, done)
    columns = ["claim", "subject", "metric", "test", "n", "statistic", "p_value", "effect"]
    out = pd.DataFrame(rows, columns=[*columns, "ci_low", "ci_high", "rank_effect", "note"])
    out["p_holm"] = holm(out["p_value"].tolist()) if len(out) else []
    out["supported"] = out["p_holm"] < ALPHA
    return out


def equal_budget_tests(
    table: pd.DataFrame, runs: Sequence[ClaimRun], claims: Sequence[Claim]
) -> pd.DataFrame:
    """A ``lower_final`` claim's test at equal evaluations: a's best so far at b's budget.

    A check of how much of the claim is a's larger budget; not one of the claims' tests (no
    Holm correction). One row per claim and method run on both problems.
    """
    done = table[table["complete"].astype(bool)] if len(table) else table
    rows: list[dict[str, Any]] = []
    for claim in claims:
        on_b = done[done["problem"] == claim.b] if len(done) else done
        if claim.kind != "lower_final" or on_b.empty:
            continue
        budget = int(on_b["budget"].iloc[0])
        for method in dict.fromkeys(done.loc[done["problem"] == claim.a, "method"]):
            x = np.array(
                [
                    r.best_so_far[budget - 1]
                    for r in runs
                    if r.complete and r.task.problem.id == claim.a and r.task.method == method
                ]
            )
            x = x[np.isfinite(x)]
            y = on_b.loc[on_b["method"] == method, "final_best"].dropna()
            if len(x) >= 2 and len(y) >= 2:
                rows.append(
                    {"claim": claim.name, "subject": method, "evaluations": budget,
                     **vars(unpaired_lower(x, y))}
                )  # fmt: skip
    return pd.DataFrame(rows)


def definitions(claims: Sequence[Claim]) -> list[str]:
    """The report's definition lines of the declared claims (none for none)."""
    if not claims:
        return []
    lines = []
    for k, c in enumerate(claims, start=1):
        if c.kind == "paired_faster":
            lines.append(
                f'- Claim {k}, "{c.title}": {c.a} needs fewer evaluations to 1 % and has a lower '
                f"area than {c.b}, paired by seed (the same seed starts both from the same "
                "design), one-sided Wilcoxon signed-rank."
            )
        else:
            lines.append(
                f'- Claim {k}, "{c.title}": the final bests on {c.a} are lower than on {c.b}, '
                "per method, one-sided Mann-Whitney U, each at its own budget. The same test of "
                f"the best so far on {c.a} after {c.b}'s budget is reported beside it, outside "
                "the Holm family."
            )
    lines += [
        f"- Holm correction over all the tests of the claims; a test supports its claim when its "
        f"Holm p < {ALPHA}. Effects come with a 95 % percentile bootstrap interval.",
        "- rank_effect: for a paired claim, the matched-pairs rank-biserial correlation of "
        "a − b, from −1 to 1, negative in the claim's direction; for an unpaired one, the "
        "probability that a's final best is below b's (ties count half), from 0 to 1, above "
        "0.5 in the claim's direction.",
    ]
    return lines


def by_name(claims: Sequence[Claim]) -> Mapping[str, Claim]:
    """Claims by their ``name``."""
    return {c.name: c for c in claims}
