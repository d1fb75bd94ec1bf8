"""How well and how fast does our GA optimise an acquisition, against BoTorch's optimize_acqf?

Cases: GPs (``fit_gp`` defaults) fitted to n = 20, 40, ..., 120 Latin-hypercube points of
Ackley or Levy (alternating with the replicate) in d = 5 and 9 dimensions on the unit cube,
with the acquisitions EI and LB (A = 2). On each, four optimisers run side by side:

- ``ga``: ``optimize_acqf_ga`` with MATLAB's options (``GAOptions(polish=False)``, stall
  window 50);
- ``ga+polish50``: the same GA, then L-BFGS-B from its elite
  (``GAOptions(polish=True, max_stall_generations=50)``);
- ``ga+polish``: the default ``GAOptions()``: polished, stall window 20;
- ``lbfgsb``: ``optimize_acqf`` with 20 restarts from 1024 raw samples (L-BFGS-B).

"Reached" is the share of the best improvement over a baseline that a method achieves,
(v - v_base) / (v_best - v_base), where v_best is the best value any of the four found and
v_base the median acquisition value of 1024 Sobol points (for EI, whose baseline is ~0,
this is the plain ratio v / v_best; for LB, whose values change sign, the ratio would mean
nothing). Goal: the GA, as the default acquisition optimiser, loses nothing that matters
against BoTorch's own: it reaches >= 0.99 in >= 95 % of cases at no more than 2x the median
time of ``lbfgsb``.

    .venv/bin/python experiments/bench_acqopt.py [--reps 2] [--out results/bench]

Writes ``acqopt.csv`` (one row per case and method) and ``acqopt.txt`` (the summary).
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from pathlib import Path

import torch
from botorch.exceptions.warnings import NumericsWarning
from botorch.optim import optimize_acqf
from botorch.test_functions import Ackley, Levy
from torch.quasirandom import SobolEngine

from wm_bo.bo import (
    AcquisitionContext,
    GAOptions,
    build_acquisition,
    fit_gp,
    latin_hypercube,
    optimize_acqf_ga,
)

METHODS = ("ga", "ga+polish50", "ga+polish", "lbfgsb")


def case_data(d: int, n: int, rep: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    bounds = torch.tensor([[0.0] * d, [1.0] * d], dtype=torch.float64)
    fn = (Ackley if rep % 2 == 0 else Levy)(dim=d).to(torch.float64)
    lo, hi = fn.bounds
    X = latin_hypercube(n, bounds, seed=1000 * d + 10 * n + rep)
    return X, fn(lo + (hi - lo) * X), bounds


def optimise(method: str, acq, bounds: torch.Tensor, seed: int) -> tuple[float, float]:
    start = time.perf_counter()
    if method == "lbfgsb":
        with torch.random.fork_rng():
            torch.manual_seed(seed)
            _, value = optimize_acqf(acq, bounds, q=1, num_restarts=20, raw_samples=1024)
    else:
        options = {
            "ga": GAOptions(polish=False),
            "ga+polish50": GAOptions(polish=True, max_stall_generations=50),
            "ga+polish": GAOptions(),
        }[method]
        _, value = optimize_acqf_ga(acq, bounds, 1, options=options, seed=seed)
    return float(value), time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--reps", type=int, default=2)
    parser.add_argument("--out", type=Path, default=Path("results/bench"))
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.simplefilter("ignore", NumericsWarning)
    rows = []
    for d in (5, 9):
        for n in (20, 40, 60, 80, 100, 120):
            for rep in range(args.reps):
                X, y, bounds = case_data(d, n, rep)
                model = fit_gp(X, y, bounds, seed=rep).model
                context = AcquisitionContext(model, X, y, float(y.min()), bounds, q=1, seed=rep)
                sobol = SobolEngine(d, scramble=True, seed=rep).draw(1024).to(torch.float64)
                for name in ("ei", "lb"):
                    acq = build_acquisition(name, context)
                    with torch.no_grad():
                        base = float(acq(sobol.unsqueeze(1)).median())
                    results = {m: optimise(m, acq, bounds, rep) for m in METHODS}
                    best = max(v for v, _ in results.values())
                    for m, (v, t) in results.items():
                        reached = (v - base) / (best - base) if best > base else 1.0
                        rows.append((d, n, rep, name, m, v, reached, t))
                print(f"d={d} n={n} rep={rep} done", flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    with open(args.out / "acqopt.csv", "w") as fh:
        fh.write("d,n,rep,acquisition,method,value,reached,time_s\n")
        for r in rows:
            fh.write(",".join(str(v) for v in r[:5]) + f",{r[5]:.9g},{r[6]:.6f},{r[7]:.4f}\n")
    lines = [summary(rows, d) for d in (None, 5, 9)]
    text = "\n".join(lines)
    print(text)
    (args.out / "acqopt.txt").write_text(text + "\n")


def summary(rows: list[tuple], d: int | None) -> str:
    sel = [r for r in rows if d is None or r[0] == d]
    n_cases = len(sel) // len(METHODS)
    head = f"{'all d' if d is None else f'd = {d}'}: {n_cases} cases (n = 20..120, EI and LB)"
    out = [
        head,
        f"  {'method':12s} {'>=99%':>7s} {'median reached':>15s} {'min':>7s} "
        f"{'median s':>9s} {'median time / lbfgsb':>21s}",
    ]
    lb_time = {(r[0], r[1], r[2], r[3]): r[7] for r in sel if r[4] == "lbfgsb"}
    for m in METHODS:
        mine = [r for r in sel if r[4] == m]
        reached = [r[6] for r in mine]
        ratio = [r[7] / lb_time[(r[0], r[1], r[2], r[3])] for r in mine]
        share = sum(v >= 0.99 for v in reached) / len(reached)
        out.append(
            f"  {m:12s} {share:7.0%} {statistics.median(reached):15.4f} {min(reached):7.3f} "
            f"{statistics.median(r[7] for r in mine):9.3f} {statistics.median(ratio):21.2f}"
        )
    return "\n".join(out)


if __name__ == "__main__":
    main()
