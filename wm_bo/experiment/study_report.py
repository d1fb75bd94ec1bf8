"""A study's outputs from its run folders: ``runs.csv``, ``curves.csv``, figures, ``REPORT.md``.

Definitions (fixed before any run; the report repeats them):

- A run's **evaluations** are the ``n_init + n_iter`` of its budget, in order; the standard
  design that ``optimize`` simulates first (row 0) is not one of them unless the problem's
  config trains on it (``bo.include_standard``). A failed simulation is an evaluation with
  no value.
- **best so far** after k evaluations: the lowest value among the first k (NaN before the
  first success). The **final best** is its last value.
- The **best known value** f*: a test function's known optimum; for the washer the value of
  the best-known file, else the lowest value any run of the study reached (labelled "best
  seen in this study": then targets are relative to the study itself).
- **Within p of the best known**: best so far ≤ f* + p · max(|f*|, 1), that is within p
  relative to f*, or p in absolute terms where |f*| < 1 (a test function's optimum 0).
  **Evaluations to 1 % / 5 %**: the first k at which a run is within 1 % / 5 %; empty in
  ``runs.csv`` for a run that never gets there, and counted as ``budget + 1`` by the tests.
- **Area**: the mean over the budget of (best so far − f*) / max(|f*|, 1), the normalised
  area between the best-so-far curve and f*; lower is faster convergence. Before the first
  success the run's worst value stands in.
- **Regret**: final best − f*.

The claims: only those the study file declares (``[[claims]]``, :mod:`wm_bo.experiment.claims`),
one-sided tests Holm-corrected together; a study that declares none has no claims' sections.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from wm_bo.errors import MissingFileError
from wm_bo.experiment.claims import Claim, censored, claim_tests, definitions, equal_budget_tests
from wm_bo.experiment.methods import METHODS
from wm_bo.experiment.objective_names import LEGACY_UNIT, objective_columns, unit_of_columns
from wm_bo.experiment.paper import code_version
from wm_bo.experiment.problems import Problem
from wm_bo.experiment.records import RecordError, RunSummary
from wm_bo.experiment.store import HISTORY, SUMMARY, read_history, read_own_json
from wm_bo.experiment.study import STUDY_JSON, BestKnown, Study, Task, run_dir
from wm_bo.files import atomic_write
from wm_bo.study_figures import (
    plot_ecdf,
    plot_final_best,
    plot_final_designs,
    plot_study_convergence,
)

RUNS_CSV = "runs.csv"
CURVES_CSV = "curves.csv"
REPORT = "REPORT.md"
TARGETS = (0.01, 0.05)


@dataclass(frozen=True)
class RunData:
    """What the outputs need from one run folder.

    Attributes:
        task: The run.
        values: The budget's values in order (NaN: failed or not yet evaluated).
        n_done: Evaluations made (of the budget).
        initial: ``n x d`` unit-cube points of its initial phase (the pairing check).
        best_u: Unit-cube point of the final best (NaN if none).
        n_failed: Failed evaluations.
        wall_time_s: Wall time of the run's last invocation (s).
        complete: Whether the whole budget was evaluated.

    """

    task: Task
    values: np.ndarray
    n_done: int
    initial: np.ndarray
    best_u: np.ndarray
    n_failed: int
    wall_time_s: float
    complete: bool

    @property
    def best_so_far(self) -> np.ndarray:
        """Best so far after each evaluation of the budget (NaN before a success)."""
        return np.fmin.accumulate(self.values)


def load_run(out: Path, task: Task) -> RunData | None:
    """Read a run folder (None if the run has not started)."""
    folder = run_dir(out, task)
    if not (folder / HISTORY).exists():
        return None
    problem = task.problem
    include_standard = problem.config is not None and problem.config.include_standard
    history = budget_rows(read_history(folder / HISTORY), problem.budget, include_standard)
    values = np.full(problem.budget, math.nan)
    # Named for the problem's unit; is_complete gave an older folder these names.
    objective = objective_columns(problem.unit)[0]
    values[: len(history)] = history[objective].to_numpy(dtype=float)
    u_cols = [f"u_{n}" for n in problem.names]
    initial = history.loc[history["phase"] == "initial", u_cols].to_numpy(dtype=float)
    wall_time_s = (
        RunSummary.from_json(folder / SUMMARY).wall_time_s
        if (folder / SUMMARY).exists()
        else math.nan
    )
    return RunData(
        task,
        values,
        len(history),
        initial,
        best_point(history, problem.names),
        int((history["status"] != "ok").sum()),
        wall_time_s,
        len(history) >= problem.budget,
    )


def budget_rows(history: pd.DataFrame, budget: int, include_standard: bool) -> pd.DataFrame:
    """The rows of a run's history that are its budget's evaluations, in order.

    The standard design that wm-bo's washer runs simulate first is one of them only where the
    problem's config trains on it (``include_standard``).
    """
    if not include_standard:
        history = history[history["phase"] != "standard"]
    return history.iloc[:budget]


def best_point(rows: pd.DataFrame, names: Sequence[str]) -> np.ndarray:
    """Unit-cube point of the first lowest value among ``rows``; NaN if none succeeded."""
    unit = unit_of_columns(rows.columns)  # the names the history has, its problem's unit's
    values = rows[objective_columns(LEGACY_UNIT if unit is None else unit)[0]].to_numpy(float)
    if not np.isfinite(values).any():
        return np.full(len(names), math.nan)
    best = int(np.nanargmin(np.where(np.isfinite(values), values, np.nan)))
    return rows[[f"u_{n}" for n in names]].to_numpy(dtype=float)[best]


def resolve_best_known(study: Study, problem: Problem, runs: list[RunData]) -> BestKnown:
    """f* of a problem (see the module docstring)."""
    if problem.optimum is not None:
        return BestKnown(problem.optimum, "known optimum")
    if problem.id in study.best_known:
        return study.best_known[problem.id]
    seen = [float(np.nanmin(r.values)) for r in runs if np.isfinite(r.values).any()]
    return BestKnown(min(seen, default=math.nan), "best seen in this study")


def scale(best_known: float) -> float:
    """The unit of targets and area: max(|f*|, 1)."""
    return max(abs(best_known), 1.0)


def evaluations_to(curve: np.ndarray, best_known: float, p: float) -> float:
    """First evaluation (1-based) within ``p`` of the best known value; NaN if none."""
    hit = np.flatnonzero(curve <= best_known + p * scale(best_known))
    return float(hit[0] + 1) if len(hit) else math.nan


def filled(curve: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Best so far with the run's worst value before its first success (as is if none)."""
    if not np.isfinite(values).any():
        return curve
    return np.where(np.isfinite(curve), curve, np.nanmax(values))


def area(curve: np.ndarray, values: np.ndarray, best_known: float) -> float:
    """Mean of (best so far − f*) / max(|f*|, 1) over the budget (worst value before a success)."""
    if not np.isfinite(values).any() or not math.isfinite(best_known):
        return math.nan
    return float(np.mean((filled(curve, values) - best_known) / scale(best_known)))


def runs_table(runs: list[RunData], best: Mapping[str, BestKnown]) -> pd.DataFrame:
    """``runs.csv``: one row per run."""
    rows = []
    for r in runs:
        p, f_star = r.task.problem, best[r.task.problem.id]
        curve = r.best_so_far
        final = float(curve[r.n_done - 1]) if r.n_done else math.nan
        rows.append(
            {
                "problem": p.id,
                "method": r.task.method,
                "seed": r.task.seed,
                "n_evaluations": r.n_done,
                "budget": p.budget,
                "complete": r.complete,
                "final_best": final,
                "best_known": f_star.value,
                "best_known_source": f_star.source,
                "regret": final - f_star.value,
                "evals_to_1pct": evaluations_to(curve, f_star.value, 0.01),
                "evals_to_5pct": evaluations_to(curve, f_star.value, 0.05),
                "area": area(curve, r.values, f_star.value),
                "n_failed": r.n_failed,
                "wall_time_s": r.wall_time_s,
                "run_dir": f"runs/{r.task.key}",
            }
        )
    return pd.DataFrame(rows)


def curves_table(runs: list[RunData]) -> pd.DataFrame:
    """``curves.csv``: median and quartiles of best so far at every evaluation (complete runs).

    Before a run's first successful evaluation its worst value stands in, as in the area; a
    run with no successful evaluation holds the worst value of the method's runs throughout.
    """
    frames = []
    keys = list(dict.fromkeys((r.task.problem.id, r.task.method) for r in runs))
    for problem_id, method in keys:
        group = [r for r in runs if (r.task.problem.id, r.task.method) == (problem_id, method)]
        # Before a run's first success its worst value stands in (as in the area), so that
        # every point of a curve is over the same runs and the median never rises; a run with
        # no success at all holds the group's worst value throughout (it counts in n_runs).
        done = [r for r in group if r.complete]
        if not done:
            continue
        seen = np.concatenate([r.values for r in done])
        worst = float(np.nanmax(seen)) if np.isfinite(seen).any() else math.nan
        curves = np.array(
            [
                filled(r.best_so_far, r.values)
                if np.isfinite(r.values).any()
                else np.full(len(r.values), worst)
                for r in done
            ]
        )
        with np.errstate(all="ignore"):
            q25, median, q75 = np.nanpercentile(curves, [25, 50, 75], axis=0)
        frames.append(
            pd.DataFrame(
                {
                    "problem": problem_id,
                    "method": method,
                    "evaluation": np.arange(1, curves.shape[1] + 1),
                    "n_runs": len(curves),
                    "median": median,
                    "q25": q25,
                    "q75": q75,
                }
            )
        )
    columns = ["problem", "method", "evaluation", "n_runs", "median", "q25", "q75"]
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(columns=columns)


# --- the claims ------------------------------------------------------------------------------


# --- writing ---------------------------------------------------------------------------------


def _g(x: float, digits: int = 4) -> str:
    return "–" if x is None or not math.isfinite(x) else f"{x:.{digits}g}"


def _median_iqr(values: pd.Series) -> str:
    v = values.dropna()
    if v.empty:
        return "–"
    q25, q50, q75 = np.percentile(v, [25, 50, 75])
    return f"{_g(q50)} [{_g(q25)}, {_g(q75)}]"


def _median_evals(values: pd.Series, budget: int) -> str:
    """Median evaluations to a target, a run that misses it counted as ``budget + 1``."""
    median = float(np.median(censored(values, budget)))
    return f"> {budget}" if median > budget else _g(median)


def method_summary(table: pd.DataFrame) -> pd.DataFrame:
    """Per problem and method: medians and success rates of the complete runs."""
    done = table[table["complete"]]
    rows = []
    for (problem_id, method), g in done.groupby(["problem", "method"], sort=False):
        rows.append(
            {
                "problem": problem_id,
                "method": method,
                "runs": len(g),
                "final best, median [IQR]": _median_iqr(g["final_best"]),
                "median regret": g["regret"].median(),
                "within 1 %": f"{int(g['evals_to_1pct'].notna().sum())}/{len(g)}",
                "within 5 %": f"{int(g['evals_to_5pct'].notna().sum())}/{len(g)}",
                "median evals to 5 %": _median_evals(g["evals_to_5pct"], int(g["budget"].iloc[0])),
                "median area": g["area"].median(),
                "failed sims": int(g["n_failed"].sum()),
                "median wall s": g["wall_time_s"].median(),
            }
        )
    return pd.DataFrame(rows)


def _markdown(table: pd.DataFrame) -> str:
    cells = [[_g(v) if isinstance(v, float) else str(v) for v in row] for row in table.to_numpy()]
    head = "| " + " | ".join(table.columns) + " |"
    rule = "|" + "---|" * len(table.columns)
    return "\n".join([head, rule, *("| " + " | ".join(c) + " |" for c in cells)])


def _who_wins(table: pd.DataFrame, problem_id: str) -> str:
    done = table[(table["problem"] == problem_id) & table["complete"]]
    medians = done.groupby("method", sort=False)["final_best"].median().dropna().sort_values()
    if medians.empty:
        return "No complete run yet."
    best = medians.index[0]
    text = f"Lowest median final best: **{best}** ({_g(medians.iloc[0])})."
    # "wm-bo's best": of the package's own methods, not a study's methods on wm-bo's loop.
    ours = medians[[m for m in medians.index if m in METHODS and METHODS[m].is_wmbo]]
    if not ours.empty:
        top = ours.index[0]
        beaten = [m for m in medians.index if medians[m] < ours.iloc[0]]
        text += f" wm-bo's best: {top} ({_g(ours.iloc[0])})"
        text += f"; below it: {', '.join(beaten)}." if beaten else ", no other method is below it."
    return text


def _claim_text(tests: pd.DataFrame, claim: Claim) -> list[str]:
    t = tests[tests["claim"] == claim.name]
    if t.empty:
        return ["Not tested: the study has no complete pair of runs for it.", ""]
    lines = []
    effect = claim.effect
    shown = t.assign(
        **{
            f"effect ({effect}), 95 % CI": [
                f"{_g(e)} [{_g(lo)}, {_g(hi)}]"
                for e, lo, hi in zip(t["effect"], t["ci_low"], t["ci_high"], strict=True)
            ],
            "verdict": ["supported" if s else "not supported" for s in t["supported"]],
        }
    )
    cols = ["subject", "metric", "test", "n", f"effect ({effect}), 95 % CI", "rank_effect"]
    lines.append(_markdown(shown[[*cols, "p_value", "p_holm", "verdict", "note"]]))
    lines.append("")
    for _, r in t.iterrows():
        direction = (
            "in the claim's direction"
            if r["effect"] < 0
            else "against the claim"
            if r["effect"] > 0
            else "zero"
        )
        lines.append(
            f"- {r['subject']}, {r['metric']}: {'supported' if r['supported'] else 'not supported'}"
            f" (one-sided p = {_g(r['p_value'], 3)}, Holm p = {_g(r['p_holm'], 3)}); the median "
            f"difference {effect} is {_g(r['effect'])}, {direction}."
        )
    lines.append("")
    return lines


def _equal_budget_text(t: pd.DataFrame, claim: Claim) -> list[str]:
    t = t[t["claim"] == claim.name] if len(t) else t
    if t.empty:
        return []
    budget = int(t["evaluations"].iloc[0])
    lines = [
        f"At equal evaluations (the best so far on {claim.a} after {budget}, {claim.b}'s "
        "budget; a check outside the Holm family, p uncorrected):",
        "",
    ]
    for _, r in t.iterrows():
        lines.append(
            f"- {r['subject']}: one-sided p = {_g(r['p_value'], 3)}, the median difference "
            f"{claim.effect} is {_g(r['effect'])} [{_g(r['ci_low'])}, {_g(r['ci_high'])}]."
        )
    return [*lines, ""]


def _best_known_lines(
    study: Study, table: pd.DataFrame, best: Mapping[str, BestKnown]
) -> list[str]:
    """The best known value per problem, its source, and where the study went below it."""
    known = pd.DataFrame(
        [
            {
                "problem": p.id,
                "budget": f"{p.n_init} + {p.n_iter}",
                "best known": best[p.id].value,
                "source": best[p.id].source,
                "best seen in this study": table.loc[table["problem"] == p.id, "final_best"].min()
                if len(table)
                else math.nan,
            }
            for p in study.problems
        ]
    )
    lines = [_markdown(known), ""]
    below = known[known["best seen in this study"] < known["best known"] - 1e-12]
    for _, r in below.iterrows():
        lines.append(
            f"- {r['problem']}: the study found {_g(r['best seen in this study'])}, below the "
            f"best known value {_g(r['best known'])}; the file should be updated."
        )
    return lines


DEFINITIONS = (
    "- Evaluations: the budget's n_init + n_iter, in order (the standard design that "
    "wm-bo's washer runs simulate first is not one of them). A failed simulation counts "
    "as an evaluation with no value.",
    "- Best so far: the lowest value among the first k evaluations; final best: at the "
    "end of the budget. Regret: final best − best known.",
    "- Within p of the best known f*: best so far ≤ f* + p · max(|f*|, 1). Evaluations to "
    "1 % (5 %): the first k within 1 % (5 %); a run that never gets there counts as "
    "budget + 1 in the tests and in the medians (shown as > budget when the median run "
    "never gets there).",
    "- Area: the mean over the budget of (best so far − f*) / max(|f*|, 1); lower means "
    "faster convergence. Before a run's first success its worst value stands in, here "
    "and in the best-so-far curves.",
)
"""The report's definitions of its measures, whatever the study's claims."""


def _header_lines(study: Study, table: pd.DataFrame, context: Mapping[str, Any]) -> list[str]:
    """The report's title, command, code, invocation and seeds, then its notes and errors."""
    n_complete = int(table["complete"].sum()) if len(table) else 0
    lines = [
        f"# Study: {study.name}",
        "",
        study.description,
        "",
        f"Command: `{context.get('command', '')}`. Code: {code_version()}. This invocation took "
        f"{_g(context.get('wall_time_s', math.nan))} s ({context.get('done', 0)} runs run or "
        f"resumed now, {context.get('reused', 0)} reused"
        + (", made by earlier invocations, maybe at other commits" if context.get("reused") else "")
        + f"); {n_complete} of {len(table)} runs are complete. Seeds: "
        f"{', '.join(map(str, study.seeds))}.",
        "",
    ]
    lines += [f"- {note}" for note in context.get("notes", [])]
    lines += [f"- run {key} failed: {err}" for key, err in context.get("errors", {}).items()]
    return lines


def _problem_lines(study: Study, table: pd.DataFrame) -> list[str]:
    """Per problem, the methods' summary table and who wins."""
    lines: list[str] = []
    summary = method_summary(table) if len(table) else pd.DataFrame()
    for p in study.problems:
        unit = ", max |X| in mm" if p.is_washer else f", f in {p.unit}" if p.unit else ""
        lines += [f"### {p.id} ({p.dim} variables{unit}, budget {p.n_init} + {p.n_iter})", ""]
        if summary.empty or p.id not in set(summary["problem"]):
            lines += ["No complete run yet.", ""]
            continue
        lines += [_markdown(summary[summary["problem"] == p.id].drop(columns="problem")), ""]
        lines += [_who_wins(table, p.id), ""]
    return lines


def write_report(
    out: Path,
    study: Study,
    table: pd.DataFrame,
    tests: pd.DataFrame,
    best: Mapping[str, BestKnown],
    figures: list[Path],
    context: Mapping[str, Any],
    equal: pd.DataFrame | None = None,
) -> Path:
    """``REPORT.md`` in plain words; every number in it comes from the tables above.

    ``equal`` is :func:`~wm_bo.experiment.claims.equal_budget_tests`' table, reported under
    its claims.
    """
    lines = _header_lines(study, table, context)
    lines += ["", "## Definitions (fixed before the runs)", ""]
    lines += [*DEFINITIONS, *definitions(study.claims), "", "## Best known values", ""]
    lines += _best_known_lines(study, table, best)
    lines += ["", "## Methods", ""]
    used = dict.fromkeys(m for p in study.problems for m in study.methods.get(p.id, ()))
    lines += [f"- {m}: {study.catalog[m].description}" for m in used if m in study.catalog]
    lines += ["", "## Results per problem", ""]
    lines += _problem_lines(study, table)
    for k, claim in enumerate(study.claims, start=1):
        lines += [f"## Claim {k}: {claim.title}", ""]
        lines += _claim_text(tests, claim)
        lines += _equal_budget_text(pd.DataFrame() if equal is None else equal, claim)
    lines += [
        "## Files",
        "",
        f"- `{RUNS_CSV}`, `{CURVES_CSV}`, one run folder per run under `runs/`",
    ]
    lines += [f"- `{f.relative_to(out)}`" for f in figures]
    path = out / REPORT
    atomic_write(path, "\n".join(lines) + "\n")
    return path


def value_label(is_washer: bool, unit: str) -> str:
    """How a study's figures name a problem's values: ``max |X| (mm)``, ``f(x) (J)``."""
    return "max |X| (mm)" if is_washer else f"f(x) ({unit})" if unit else "f(x)"


def _u_columns(names: Sequence[str], u: np.ndarray) -> dict[str, float]:
    return dict(zip((f"u_{n}" for n in names), u, strict=True))


def problem_figures(
    out: Path,
    problem_id: str,
    names: Sequence[str],
    budget: int,
    label: str,
    rows: pd.DataFrame,
    curves: pd.DataFrame,
    designs: pd.DataFrame,
) -> list[Path]:
    """Draw ``figures/<problem>/``: convergence, final bests, ECDF and final designs.

    Args:
        out: The study folder.
        problem_id: The problem.
        names: Its variables.
        budget: Its evaluations per run.
        label: How its values are named (:func:`value_label`).
        rows: Its complete runs' rows of ``runs.csv`` (none: nothing is drawn).
        curves: ``curves.csv`` (the problem's rows are drawn).
        designs: ``method`` and ``u_<name>`` of each complete run's final best point.

    """
    if rows.empty:
        return []
    fig_dir = out / "figures" / problem_id
    best_known = float(rows["best_known"].iloc[0])  # the problem's f*, on each of its rows
    return [
        plot_study_convergence(
            curves[curves["problem"] == problem_id],
            best_known,
            fig_dir / "convergence.png",
            problem_id,
            f"best so far, {label}",
        ),
        plot_final_best(rows, fig_dir / "final_best.png", problem_id, f"final best, {label}"),
        plot_ecdf(rows, budget, fig_dir / "ecdf.png", problem_id),
        plot_final_designs(designs, names, fig_dir / "final_designs.png"),
    ]


def redraw_figures(out: str | Path) -> list[Path]:
    """Draw a study folder's figures again, from the tables its report was written from.

    ``runs.csv`` and ``curves.csv`` give the curves, final bests and ECDFs, each complete
    run's history its final best point, and ``study.json`` the problems: the figures
    :func:`write_outputs` drew, without the study file or a run.

    Raises:
        MissingFileError: if the folder lacks ``study.json`` or a table.
        RecordError: if ``study.json`` names no problems.

    """
    out = Path(out)
    for name in (RUNS_CSV, CURVES_CSV):
        if not (out / name).exists():
            raise MissingFileError(
                f"{out / name} does not exist; allowed: a study folder whose report was "
                "written (wm-bo study ... --resume writes it)"
            )
    stored = read_own_json(out / STUDY_JSON)
    problems = stored.get("problems") if isinstance(stored, dict) else None
    if not isinstance(problems, list) or not all(
        isinstance(p, dict) and {"id", "names", "n_init", "n_iter"} <= set(p) for p in problems
    ):
        raise RecordError(f"{out / STUDY_JSON} names no study's problems; allowed: a study folder")
    units = stored.get("units") or {}
    table = pd.read_csv(out / RUNS_CSV)
    curves = pd.read_csv(out / CURVES_CSV)
    figures: list[Path] = []
    for p in problems:
        names, budget = p["names"], int(p["n_init"]) + int(p["n_iter"])
        washer = p.get("washer")
        include_standard = isinstance(washer, dict) and bool(
            (washer.get("bo") or {}).get("include_standard", False)
        )
        rows = table[(table["problem"] == p["id"]) & table["complete"].astype(bool)]
        designs = []
        for _, r in rows.iterrows():
            history = read_history(out / r["run_dir"] / HISTORY)
            u = best_point(budget_rows(history, budget, include_standard), names)
            designs.append({"method": r["method"], **_u_columns(names, u)})
        label = value_label(washer is not None, str(units.get(p["id"], "")))
        figures += problem_figures(
            out, p["id"], names, budget, label, rows, curves, pd.DataFrame(designs)
        )
    return figures


def write_outputs(out: str | Path, study: Study, context: Mapping[str, Any]) -> Path:
    """Read every run folder of a study and write its tables, figures and report."""
    out = Path(out)
    runs = [r for r in (load_run(out, t) for t in study.tasks()) if r is not None]
    best = {
        p.id: resolve_best_known(study, p, [r for r in runs if r.task.problem.id == p.id])
        for p in study.problems
    }
    table = runs_table(runs, best)
    if table.empty:
        table = pd.DataFrame(columns=["problem", "method", "seed", "complete", "final_best"])
    atomic_write(out / RUNS_CSV, lambda p: table.to_csv(p, index=False))
    curves = curves_table(runs)
    atomic_write(out / CURVES_CSV, lambda p: curves.to_csv(p, index=False))
    tests = claim_tests(table, runs, study.claims)
    atomic_write(out / "claims.csv", lambda p: tests.to_csv(p, index=False))
    figures: list[Path] = []
    for p in study.problems:
        rows = table[(table["problem"] == p.id) & table["complete"].astype(bool)]
        designs = pd.DataFrame(
            [
                {"method": r.task.method, **_u_columns(p.names, r.best_u)}
                for r in runs
                if r.task.problem.id == p.id and r.complete
            ]
        )
        label = value_label(p.is_washer, p.unit)
        figures += problem_figures(out, p.id, p.names, p.budget, label, rows, curves, designs)
    equal = equal_budget_tests(table, runs, study.claims) if len(table) else pd.DataFrame()
    return write_report(out, study, table, tests, best, figures, context, equal)
