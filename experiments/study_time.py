"""Where a study's time goes: simulations, wm-bo's BO, each peer's own overhead, per seed.

Reads a study folder's ``runs.csv`` (each run's wall time) and, for the washer problems, the
runs' ``history.csv`` (each evaluation's ``sim_time_s``); prints per problem and method the
median run time and its split, then per seed the run time of the whole study and of the set
of runs that issue 11 asks the committed study to hold, with the lower bound on 2 cores (the
run time over 2: both cores busy all along, no gap between runs).

    .venv/bin/python experiments/study_time.py results/study [--out results/study_time.txt]

The committed runs' wall times are those of the pieces the study was run in, some beside
other work on the same machine (``README.md`` says which); ``--rerun`` takes, for the runs a
from-scratch rerun on an idle machine made again (the same final best; its ``runs.csv``,
``results/study_rerun/runs_seed0.csv``), the rerun's time over the committed one of seed 0 as
a factor on every seed's time of that method.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd

from wm_bo.experiment.paper import code_version

REQUIRED = {
    # Issue 11, item 6 (and item 2's method list for the 9-DV washer).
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
"""The runs issue 11 asks the committed study to hold."""
GOALS = {
    # The methods the goals are judged by: wm-bo's best on each problem.
    "washer_9dv": ["wmbo_logei_tr_2lhs"],
    "branin": ["wmbo_logei_tr", "wmbo_lb_centre_logy"],
    "hartmann6": ["wmbo_logei_tr"],
    "levy9": ["wmbo_lb_centre_logy"],
}
"""The runs the issue's goals are measured on: wm-bo's best method per problem."""
PEERS_WITH_MODELS = ("ax_default", "botorch_qlognei")


def sim_seconds(study: Path, run_dir: str) -> float:
    """The summed ``sim_time_s`` of a run's history (0 for a test function's run)."""
    history = pd.read_csv(study / run_dir / "history.csv", usecols=lambda c: c == "sim_time_s")
    return float(history["sim_time_s"].sum()) if "sim_time_s" in history else 0.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("study", type=Path)
    parser.add_argument("--rerun", type=Path, help="a rerun's runs_seed0.csv")
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    runs = pd.read_csv(args.study / "runs.csv")
    runs["sim_s"] = [sim_seconds(args.study, d) for d in runs.run_dir]
    if args.rerun is not None:
        # Per method, the rerun's time over the committed one of the same run, applied to all
        # its seeds (the rerun's runs are seed 0 only).
        # Only where the rerun made the same run (the same final best): runs made again later
        # with other code keep their own times.
        rerun = pd.read_csv(args.rerun).set_index(["problem", "method"])
        seed0 = runs[runs.seed == 0].set_index(["problem", "method"])
        both = pd.merge(rerun, seed0, left_index=True, right_index=True, suffixes=("_rerun", ""))
        both = both[(both.final_best_rerun - both.final_best).abs() < 1e-12]
        factor = both.wall_time_s_rerun / both.wall_time_s
        key = list(zip(runs.problem, runs.method, strict=True))
        scale = pd.Series([factor.get(k, 1.0) for k in key], index=runs.index)
        runs["wall_time_s"] *= scale
        runs["sim_s"] *= scale
    runs["other_s"] = runs.wall_time_s - runs.sim_s
    seeds = runs.seed.nunique()
    lines = [
        f"experiments/study_time.py {args.study}"
        + (f" --rerun {args.rerun}" if args.rerun else "")
        + f": {len(runs)} runs, {seeds} seeds",
        f"code: {code_version()}",
        "",
        "per run, median s: wall = simulations + the rest (the method's own model, "
        "acquisition and bookkeeping)",
        f"  {'problem':<11} {'method':<28} {'wall':>7} {'sims':>7} {'rest':>7}",
    ]
    med = runs.groupby(["problem", "method"])[["wall_time_s", "sim_s", "other_s"]].median()
    for (problem, method), row in med.iterrows():
        lines.append(
            f"  {problem:<11} {method:<28} {row.wall_time_s:>7.1f} {row.sim_s:>7.1f} "
            f"{row.other_s:>7.1f}"
        )

    def chosen(table: dict[str, list[str]]) -> pd.Series:
        return pd.Series(
            [m in table.get(p, ()) for p, m in zip(runs.problem, runs.method, strict=True)],
            index=runs.index,
        )

    required, goals = chosen(REQUIRED), chosen(GOALS)
    peers = runs.method.isin(PEERS_WITH_MODELS)
    parts = {
        "the whole study": runs.index == runs.index,
        "the runs the issue asks for": required,
        "those and wm-bo's best per problem": required | goals,
        "  of which: simulations": None,
        "  of which: Ax's and plain BoTorch's own time": None,
    }
    lines += [
        "",
        "per seed, s of run time (all runs' wall times summed, over the seeds); on 2 cores at "
        "best half of it, so the study's least wall time is that times the seeds",
        f"  {'runs':<46} {'runs/seed':>9} {'run s/seed':>10} {'2 cores, h':>10}",
    ]
    base = required | goals
    for name, mask in parts.items():
        if name.endswith("simulations"):
            total, n = runs.sim_s[base].sum(), base.sum()
        elif name.endswith("own time"):
            total, n = runs.other_s[base & peers].sum(), (base & peers).sum()
        else:
            total, n = runs.wall_time_s[mask].sum(), mask.sum()
        lines.append(
            f"  {name:<46} {n / seeds:>9.0f} {total / seeds:>10.0f} {total / 2 / 3600:>10.2f}"
        )
    text = "\n".join(lines) + "\n"
    print(text, end="")
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
