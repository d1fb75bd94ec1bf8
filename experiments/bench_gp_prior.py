"""Which GP options make BO work best? Chooses ``GPOptions.prior`` and ``warm_start``.

BO with EI and the default GA on Branin (2-D), Hartmann-6 and Hartmann-6 embedded in 9-D
(three inert variables, the case ARD must detect), each variant on the same seeds. Prints the
median and mean final simple regret per problem and variant, the mean rank of each variant
among all on the same problem and seed (1 = best), and the median GP fit time; with two
variants also the paired Wilcoxon signed-rank test of their log regrets.

``--compare prior`` (default): the three priors, each with the other options at their
defaults. ``--compare warm_start``: the default fits (warm-started, ``ftol`` 1e-6) against
cold fits to scipy's tolerance (``warm_start=False, ftol=None``), default prior.

    .venv/bin/python experiments/bench_gp_prior.py [--compare prior] [--seeds 5] [--jobs 2]
        [--out results/bench]

Writes ``gp_<compare>.csv`` (one row per run) and ``gp_<compare>.txt`` (the summary).
"""

from __future__ import annotations

import argparse
import math
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch
from botorch.test_functions import Branin, Hartmann
from scipy.stats import wilcoxon

from wm_bo.bo import minimize

VARIANTS = {
    "prior": {p: {"prior": p} for p in ("none", "gamma", "dim_scaled")},
    # The defaults (warm start, ftol 1e-6) against every fit from the initial
    # hyperparameters to scipy's tolerance (the defaults before warm starts).
    "warm_start": {"warm": {}, "cold": {"warm_start": False, "ftol": None}},
}


def problem(name: str):
    if name == "branin":
        fn = Branin().to(torch.float64)
        return fn, fn.bounds, fn.optimal_value, 10, 20
    h6 = Hartmann(dim=6).to(torch.float64)
    if name == "hartmann6":
        return h6, h6.bounds, h6.optimal_value, 20, 40
    bounds = torch.tensor([[0.0] * 9, [1.0] * 9], dtype=torch.float64)
    return (lambda X: h6(X[:, :6])), bounds, h6.optimal_value, 20, 40


def run(args: tuple[str, str, str, int]) -> tuple[str, str, int, float, float]:
    torch.set_num_threads(1)
    name, compare, variant, seed = args
    f, bounds, opt, n_init, n_iter = problem(name)
    options = VARIANTS[compare][variant]
    result = minimize(f, bounds, n_init=n_init, n_iter=n_iter, seed=seed, gp=options)
    fit = statistics.median(r.fit_time_s for r in result.history if r.phase == "infill")
    return name, variant, seed, result.best_y - opt, fit


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--compare", choices=sorted(VARIANTS), default="prior")
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()
    variants = list(VARIANTS[args.compare])
    problems = ("branin", "hartmann6", "hartmann6_in_9d")
    tasks = [
        (name, args.compare, variant, seed)
        for name in problems
        for variant in variants
        for seed in range(args.seeds)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run, tasks))
    rank = {}
    for name, _, seed, _, _ in rows:
        same = sorted((r[3], r[1]) for r in rows if r[0] == name and r[2] == seed)
        for position, (_, variant) in enumerate(same, start=1):
            rank[(name, variant, seed)] = position
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / f"gp_{args.compare}.csv", "w") as fh:
        fh.write(f"problem,{args.compare},seed,regret,median_fit_s\n")
        for name, variant, seed, regret, fit in rows:
            fh.write(f"{name},{variant},{seed},{regret:.6g},{fit:.4f}\n")
    lines = [
        f"{args.seeds} seeds per problem and {args.compare} variant; rank 1 = lowest regret "
        f"of the {len(variants)} on the same problem and seed",
        f"{'problem':18s} {'variant':11s} {'median regret':>14s} {'mean regret':>12s} "
        f"{'mean rank':>10s} {'fit s':>6s}",
    ]
    for name in (*problems, "all"):
        for variant in variants:
            sel = [r for r in rows if (name == "all" or r[0] == name) and r[1] == variant]
            regrets = [r[3] for r in sel]
            mean_rank = statistics.mean(rank[(r[0], variant, r[2])] for r in sel)
            lines.append(
                f"{name:18s} {variant:11s} {statistics.median(regrets):14.4g} "
                f"{statistics.mean(regrets):12.4g} {mean_rank:10.2f} "
                f"{statistics.median(r[4] for r in sel):6.2f}"
            )
    if len(variants) == 2:
        # Paired by problem and seed; log regret, since regrets span orders of magnitude.
        key = {(r[0], r[2], r[1]): r[3] for r in rows}
        pairs = [
            (key[(name, seed, variants[0])], key[(name, seed, variants[1])])
            for name in problems
            for seed in range(args.seeds)
        ]
        diff = [math.log10(max(a, 1e-12)) - math.log10(max(b, 1e-12)) for a, b in pairs]
        wins = sum(d < 0 for d in diff)
        p_value = wilcoxon(diff).pvalue if any(diff) else 1.0
        lines.append(
            f"paired, all problems: {variants[0]} lower regret in {wins} of {len(diff)} runs, "
            f"median log10 ratio {statistics.median(diff):+.3f}, "
            f"Wilcoxon signed-rank p = {p_value:.3g}"
        )
    text = "\n".join(lines)
    print(text)
    (args.out / f"gp_{args.compare}.txt").write_text(text + "\n")


if __name__ == "__main__":
    main()
