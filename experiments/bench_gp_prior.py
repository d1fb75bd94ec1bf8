"""Which GP hyperparameter prior makes BO work best? Chooses ``GPOptions.prior``'s default.

BO with EI and the default GA on Branin (2-D), Hartmann-6 and Hartmann-6 embedded in 9-D
(three inert variables, the case ARD must detect), each prior on the same seeds. Prints the
median and mean final simple regret per problem and prior, the mean rank of each prior
among the three on the same problem and seed (1 = best), and the median GP fit time.

    .venv/bin/python experiments/bench_gp_prior.py [--seeds 5] [--jobs 2] [--out results/bench]

Writes ``gp_prior.csv`` (one row per run) and ``gp_prior.txt`` (the summary).
"""

from __future__ import annotations

import argparse
import statistics
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import torch
from botorch.test_functions import Branin, Hartmann

from wm_bo.bo import minimize

PRIORS = ("none", "gamma", "dim_scaled")


def problem(name: str):
    if name == "branin":
        fn = Branin().to(torch.float64)
        return fn, fn.bounds, fn.optimal_value, 10, 20
    h6 = Hartmann(dim=6).to(torch.float64)
    if name == "hartmann6":
        return h6, h6.bounds, h6.optimal_value, 20, 40
    bounds = torch.tensor([[0.0] * 9, [1.0] * 9], dtype=torch.float64)
    return (lambda X: h6(X[:, :6])), bounds, h6.optimal_value, 20, 40


def run(args: tuple[str, str, int]) -> tuple[str, str, int, float, float]:
    torch.set_num_threads(1)
    name, prior, seed = args
    f, bounds, opt, n_init, n_iter = problem(name)
    result = minimize(
        f, bounds, n_init=n_init, n_iter=n_iter, seed=seed, gp_options={"prior": prior}
    )
    fit = statistics.median(r.fit_time_s for r in result.history if r.phase == "infill")
    return name, prior, seed, result.best_y - opt, fit


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()
    tasks = [
        (name, prior, seed)
        for name in ("branin", "hartmann6", "hartmann6_in_9d")
        for prior in PRIORS
        for seed in range(args.seeds)
    ]
    with ProcessPoolExecutor(args.jobs) as pool:
        rows = list(pool.map(run, tasks))
    rank = {}
    for name, _, seed, _, _ in rows:
        same = sorted((r[3], r[1]) for r in rows if r[0] == name and r[2] == seed)
        for position, (_, prior) in enumerate(same, start=1):
            rank[(name, prior, seed)] = position
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "gp_prior.csv", "w") as fh:
        fh.write("problem,prior,seed,regret,median_fit_s\n")
        for name, prior, seed, regret, fit in rows:
            fh.write(f"{name},{prior},{seed},{regret:.6g},{fit:.4f}\n")
    lines = [
        f"{len(tasks) // 9} seeds per problem and prior; rank 1 = lowest regret of the three",
        f"{'problem':18s} {'prior':11s} {'median regret':>14s} {'mean regret':>12s} "
        f"{'mean rank':>10s} {'fit s':>6s}",
    ]
    for name in ("branin", "hartmann6", "hartmann6_in_9d", "all"):
        for prior in PRIORS:
            sel = [r for r in rows if (name == "all" or r[0] == name) and r[1] == prior]
            regrets = [r[3] for r in sel]
            mean_rank = statistics.mean(rank[(r[0], prior, r[2])] for r in sel)
            lines.append(
                f"{name:18s} {prior:11s} {statistics.median(regrets):14.4g} "
                f"{statistics.mean(regrets):12.4g} {mean_rank:10.2f} "
                f"{statistics.median(r[4] for r in sel):6.2f}"
            )
    text = "\n".join(lines)
    print(text)
    (args.out / "gp_prior.txt").write_text(text + "\n")


if __name__ == "__main__":
    main()
