"""BO overhead per iteration (GP fit + acquisition optimisation) at n = 120, d = 9.

The loop itself is timed: ``minimize`` is given 120 evaluated points (a Latin hypercube of
Hartmann-6 embedded in 9 dimensions, three inert variables, like the paper's 9-DV case with
its 120 evaluations) and runs ``--iters`` + 1 infill iterations; each record's
``fit_time_s`` and ``acq_time_s`` are what the loop measured. The first iteration's fit has
no previous fit to warm-start from (as after a resume from points alone), so the medians
are over the ``--iters`` after it, as in a running optimisation; the first is reported
apart. Without a prior (``"none"``) every fit is cold, as ``GPOptions`` has it. Every GP
prior and both of the paper's acquisitions, with the default GA and GP options. Goal: an
iteration's overhead below half the cost of one washer evaluation, so that a run's time is
set by its simulations, not by the optimiser (0.17 s of the 0.34 s that
``experiments/bench_simulation.py`` measures now, ``results/bench/simulation.txt``; 0.31 s of
0.62 s when the goal was set, before RK4 at 4 ms).

    .venv/bin/python experiments/bench_bo_overhead.py [--iters 10] [--out results/bench]

Writes ``bo_overhead.csv`` (one row per iteration) and ``bo_overhead.txt`` (medians).
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import torch
from botorch.test_functions import Hartmann

from wm_bo.bo import latin_hypercube, minimize

PRIORS = ("none", "gamma", "dim_scaled")


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--iters", type=int, default=10)
    parser.add_argument("--n", type=int, default=120)
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    h6 = Hartmann(dim=6).to(torch.float64)
    bounds = torch.tensor([[0.0] * 9, [1.0] * 9], dtype=torch.float64)

    def f(X: torch.Tensor) -> torch.Tensor:
        return h6(X[:, :6])

    X0 = latin_hypercube(args.n, bounds, seed=0)
    y0 = f(X0)
    rows = []
    for acquisition in ("ei", "lb"):
        for prior in PRIORS:
            result = minimize(
                f,
                bounds,
                n_init=args.n,
                n_iter=args.iters + 1,
                acquisition=acquisition,
                gp={"prior": prior},
                X_init=X0,
                y_init=y0,
                seed=0,
            )
            for r in result.history[args.n :]:
                rows.append((acquisition, prior, r.index, r.fit_time_s, r.acq_time_s))
            print(f"{acquisition} {prior} done", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "bo_overhead.csv", "w") as fh:
        fh.write("acquisition,prior,n_train,fit_time_s,acq_time_s,overhead_s\n")
        for a, p, i, fit, acq in rows:
            fh.write(f"{a},{p},{i},{fit:.4f},{acq:.4f},{fit + acq:.4f}\n")
    lines = [
        f"BO overhead per iteration, n = {args.n + 1}..{args.n + args.iters}, d = 9, "
        f"default GA and GP options, medians of the {args.iters} iterations after the first "
        f"(warm-started fits, cold for prior none)",
        f"  {'acq':4s} {'prior':11s} {'fit s':>7s} {'GA s':>7s} {'total s':>8s}"
        f"  {'first (cold) fit s':>18s}",
    ]
    for acquisition in ("ei", "lb"):
        for prior in PRIORS:
            sel = [r for r in rows if r[0] == acquisition and r[1] == prior]
            first, sel = sel[0], sel[1:]
            fit = statistics.median(r[3] for r in sel)
            acq = statistics.median(r[4] for r in sel)
            total = statistics.median(r[3] + r[4] for r in sel)
            lines.append(
                f"  {acquisition:4s} {prior:11s} {fit:7.3f} {acq:7.3f} {total:8.3f}"
                f"  {first[3]:18.3f}"
            )
    text = "\n".join(lines)
    print(text)
    (args.out / "bo_overhead.txt").write_text(text + "\n")


if __name__ == "__main__":
    main()
