"""Where a study's time goes: simulations, wm-bo's BO, each peer's own overhead, per seed.

Reads a study folder's ``runs.csv`` (each run's wall time) and, for the washer problems, the
runs' ``history.csv`` (each evaluation's ``sim_time_s``); tells per problem and method the
median run time and its split, then per seed the run time of the whole study and of the set
of runs that the committed study is designed to hold, with the least wall time on 2 cores
(the run time over 2: both cores busy all along, no gap between runs)::

    wm-bo study-time results/study [--out results/study_time.txt]

The committed runs' wall times are those of the pieces the study was run in, some beside
other work on the same machine (``docs/study.md`` says which). So a washer run whose simulations
took over ``CONTENDED`` times longer per simulation than the study's pace (the median of its
problem's simulation-only runs: random search, the LHS, the GA, CMA-ES) is taken at that pace,
all of its time scaled alike; the per-seed table shows the totals as run too.

The last column estimates each set's time with the evaluation cache (``wm-bo study``'s
default since 07711ff; the committed runs were made without it): every shared evaluation (a
washer run's standard-design and initial-design rows whose design another run of the set, at
the same problem, also evaluated there) is paid once, the other runs' simulation seconds of it
subtracted (a row the cache answered already has ``sim_time_s`` 0).
``experiments/bench_study_cache.py`` measures the cache's effect side by side.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from wm_bo.errors import MissingFileError
from wm_bo.experiment.objective_names import objective_columns
from wm_bo.experiment.paper import code_version
from wm_bo.experiment.problems import WASHER_PROBLEMS
from wm_bo.washer.simulate import OBJECTIVE_UNIT

REQUIRED = {
    # The study design: its problems and methods (the 9-DV washer has the longest list).
    "washer_9dv": (
        "wmbo_lb wmbo_ei wmbo_logei wmbo_qlogei_q2 wmbo_qlogei_q4 random lhs ga_direct cma_es "
        "optuna_tpe optuna_gp botorch_qlognei ax_default"
    ).split(),
    "washer_5dv": ["wmbo_lb", "wmbo_ei", "random", "cma_es"],
    **{
        f: "wmbo_ei wmbo_lb optuna_tpe optuna_gp botorch_qlognei ax_default random".split()
        for f in ("branin", "hartmann6", "levy9")
    },
}
"""The runs the committed study (``configs/studies/study.toml``) is designed to hold."""
GOALS = {
    # The methods the goals are judged by: wm-bo's best on the 9-DV washer, and the one that
    # is at or below every peer on every test function.
    "washer_9dv": ["wmbo_logei_tr_2lhs"],
    **{f: ["wmbo_logei_tr_centre_wins"] for f in ("branin", "hartmann6", "levy9")},
}
"""The runs the issue's goals are measured on."""
PEERS_WITH_MODELS = ("ax_default", "botorch_qlognei")
SIMULATION_ONLY = ("random", "lhs", "ga_direct", "cma_es")
"""Washer methods whose run time is their simulations (no model): the study's pace."""
CONTENDED = 1.25
"""A washer run simulating this many times slower per simulation than the study's pace
shared the machine with other work (the pieces' runs scatter by less, ``docs/study.md``)."""


def sim_seconds(study: Path, run_dir: str) -> tuple[float, int]:
    """A run's summed ``sim_time_s`` and how many of its rows it simulated (time > 0).

    A row the evaluation cache answered has ``sim_time_s`` 0: not one of the run's
    simulations. A test function's rows: its evaluations' time.
    """
    history = pd.read_csv(study / run_dir / "history.csv", usecols=lambda c: c == "sim_time_s")
    if "sim_time_s" not in history:
        return 0.0, 0
    return float(history["sim_time_s"].sum()), int((history["sim_time_s"] > 0).sum())


def shared_rows(study: Path, runs: pd.DataFrame) -> pd.DataFrame:
    """Standard- and initial-design rows of the washer runs: run index, key, ``sim_time_s``.

    The key is the problem, the phase and the design's values as written: two rows with one
    key are one simulation for the cache.
    """
    frames = []
    for index, problem, run_dir in zip(runs.index, runs.problem, runs.run_dir, strict=True):
        if problem not in WASHER_PROBLEMS:
            continue
        history = pd.read_csv(study / run_dir / "history.csv", dtype=str)
        rows = history[history.phase.isin(["standard", "initial"])]
        if rows.empty:  # random search: every point is its own
            continue
        objective = objective_columns(OBJECTIVE_UNIT)[0]  # a washer run's
        names = list(history.columns[3 : history.columns.get_loc(objective)])  # the DVs
        key = problem + "|" + rows.phase + "|" + rows[names].agg(",".join, axis=1)
        frames.append(
            pd.DataFrame({"run": index, "key": key, "sim_s": rows.sim_time_s.astype(float)})
        )
    if not frames:  # no washer run with a starting design
        return pd.DataFrame({"run": pd.Series(dtype=int), "key": [], "sim_s": []})
    return pd.concat(frames, ignore_index=True)


def _read_runs(study: Path) -> tuple[pd.DataFrame, pd.Series]:
    """``runs.csv`` with ``sim_s``, ``as_run_s`` and ``other_s``; and each washer run's scale.

    A washer run that simulated more than ``CONTENDED`` times slower per simulation than its
    problem's simulation-only runs (their median) shared the machine with other work: its
    wall and simulation times are scaled to that pace (the scale is below 1 for those runs).
    """
    if not (study / "runs.csv").exists():
        raise MissingFileError(f"STUDY_DIR: {study} holds no runs.csv; allowed: a study folder")
    runs = pd.read_csv(study / "runs.csv")
    runs["sim_s"], simulated = zip(*(sim_seconds(study, d) for d in runs.run_dir), strict=True)
    runs["as_run_s"] = runs.wall_time_s
    washer = runs.problem.isin(list(WASHER_PROBLEMS))
    per_sim = runs.sim_s / pd.Series(simulated, index=runs.index).clip(lower=1)
    plain = washer & runs.method.isin(SIMULATION_ONLY)
    reference = per_sim[plain].groupby(runs.problem[plain]).median()
    pace = per_sim[washer] / runs.problem[washer].map(reference)
    scale = (1 / pace).where(pace > CONTENDED, 1.0)
    runs.loc[washer, "wall_time_s"] *= scale
    runs.loc[washer, "sim_s"] *= scale
    runs["other_s"] = runs.wall_time_s - runs.sim_s
    return runs, scale


def _per_method_lines(runs: pd.DataFrame) -> list[str]:
    """Per problem and method: the median run's wall time, simulations and the rest."""
    lines = [
        "per run, median s: wall = simulations + the rest (the method's own model, "
        "acquisition and bookkeeping)",
        f"  {'problem':<11} {'method':<28} {'wall':>7} {'sims':>7} {'rest':>7}",
    ]
    med = runs.groupby(["problem", "method"])[["wall_time_s", "sim_s", "other_s"]].median()
    for (problem, method), (wall, sims, rest) in zip(
        med.index.tolist(), med.to_numpy().tolist(), strict=True
    ):
        lines.append(f"  {problem:<11} {method:<28} {wall:>7.1f} {sims:>7.1f} {rest:>7.1f}")
    return lines


def _chosen(runs: pd.DataFrame, table: dict[str, list[str]]) -> pd.Series:
    """Which runs are of a method ``table`` lists for their problem."""
    return pd.Series(
        [m in table.get(p, ()) for p, m in zip(runs.problem, runs.method, strict=True)],
        index=runs.index,
        dtype=bool,
    )


def _per_seed_lines(runs: pd.DataFrame, shared: pd.DataFrame) -> list[str]:
    """Per seed: the run time of each set of runs, on 2 cores, as run and with the cache."""
    seeds = runs.seed.nunique()
    required, goals = _chosen(runs, REQUIRED), _chosen(runs, GOALS)
    base = required | goals
    peers = runs.method.isin(PEERS_WITH_MODELS)
    # (runs, seconds) per part: whole runs' wall times, or one part of each run's time.
    parts = {
        "the whole study": (pd.Series(True, index=runs.index), "wall_time_s"),
        "the runs the issue asks for": (required, "wall_time_s"),
        "those and wm-bo's best per problem": (base, "wall_time_s"),
        "  of which: simulations": (base, "sim_s"),
        "  of which: Ax's and plain BoTorch's own time": (base & peers, "other_s"),
    }
    lines = [
        "per seed, s of run time (all runs' wall times summed, over the seeds; 'as run': "
        "without the scaling); on 2 cores at best half of it, so the study's least wall time "
        "is that times the seeds",
        f"  {'runs':<46} {'runs/seed':>9} {'run s/seed':>10} {'2 cores, h':>10} "
        f"{'as run, h':>10} {'cached, h':>10}",
    ]
    for name, (mask, column) in parts.items():
        total = runs[column][mask].sum()
        as_run = runs.as_run_s[mask].sum() if column == "wall_time_s" else None
        mine = shared[shared.run.isin(runs.index[mask])]
        # One row per key is simulated (the longest counted), the cache answers the rest (in a
        # study made with the cache their sim_time_s is already 0, and nothing is saved twice).
        saved = mine.sim_s.sum() - mine.groupby("key").sim_s.max().sum()
        cached = (total - saved) if column in ("wall_time_s", "sim_s") else total
        lines.append(
            f"  {name:<46} {mask.sum() / seeds:>9.0f} {total / seeds:>10.0f} "
            f"{total / 2 / 3600:>10.2f} "
            + (f"{as_run / 2 / 3600:>10.2f}" if as_run is not None else f"{'':>10}")
            + f" {cached / 2 / 3600:>10.2f}"
        )
    return lines


def study_time_text(study: Path, command: str = "") -> str:
    """The tables of where ``study``'s time goes, as text.

    Args:
        study: A study folder (``runs.csv`` and its runs' ``history.csv``).
        command: What the first line names as having made the text (default: the
            ``wm-bo study-time`` command for ``study``).

    Raises:
        MissingFileError: ``study`` holds no ``runs.csv``.

    """
    study = Path(study)
    runs, scale = _read_runs(study)
    washer = runs.problem.isin(list(WASHER_PROBLEMS))
    shared = shared_rows(study, runs)
    shared["sim_s"] *= shared.run.map(scale.reindex(runs.index, fill_value=1.0))
    slow = runs.method[washer][scale < 1].value_counts()
    lines = [
        f"{command or f'wm-bo study-time {study}'}: {len(runs)} runs, {runs.seed.nunique()} "
        f"seeds; {int((scale < 1).sum())} washer runs at over {CONTENDED:g} times the study's "
        f"simulation time per simulation taken at its pace: "
        + ", ".join(f"{m} {n}" for m, n in slow.items()),
        f"code: {code_version()}",
        "",
        *_per_method_lines(runs),
        "",
        *_per_seed_lines(runs, shared),
    ]
    return "\n".join(lines) + "\n"
