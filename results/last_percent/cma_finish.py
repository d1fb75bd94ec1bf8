"""Would CMA-ES finish the 9-DV washer's trust-region runs better than BO does? A probe.

``descent_valley.txt`` finds the way from the committed 9-DV trust-region runs' bests
to the best known design a narrow valley, oblique to the design variables, which none of the
models in ``saas_check.txt`` and ``rotation_check.txt`` predicts. CMA-ES adapts
its search covariance to such valleys from the values alone (Hansen, "The CMA Evolution
Strategy: A Tutorial", 2016), and the best known design is a CMA-ES run's. This script asks
whether a hybrid, BO for the first ``START`` evaluations and CMA-ES for the rest of the 120,
would end lower than the committed runs' own last infills: for each of the 20 runs of
``saas_check.txt`` and each ``--starts`` value, ``cma``'s CMA-ES (default population,
10 in 9-D) starts at the run's best design among its first ``START`` evaluations with
``sigma0`` a quarter of the run's trust-region side at that point (``wm_bo.bo.TrustRegion``
replayed on its values; the box's ±2 sigma), in the unit cube, and runs ``120 - START``
evaluations (a failed simulation told as the worst value seen). The hybrid's final best is the
lower of the run's best at ``START`` and CMA-ES's best.

Writes ``--out`` (text): per run and start, the committed run's final best against the
hybrid's, and per start the medians, the runs within 1 % of the best known design and the
wins. Needs the ``peers`` extra (``cma``). 20 runs x (120 - START) simulations per start,
``--jobs`` runs at a time.

    .venv/bin/python results/last_percent/cma_finish.py \
        --out results/last_percent/cma_finish.txt --jobs 2
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import statistics
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import torch

# tr_runs.py lies beside this script (Python puts the script's folder on sys.path).
from tr_runs import REPO, RUNS, best_known_9dv

from wm_bo.bo import TrustRegion
from wm_bo.experiment.paper import code_version
from wm_bo.experiment.problems import builtin_problem

BUDGET = 120
"""Evaluations of a run, the paper's 9-DV budget."""


def _finish(task: tuple[str, int, int]) -> dict[str, Any]:
    """CMA-ES from a run's state after ``start`` evaluations to the budget; the two bests."""
    import cma

    run, start, seed = task
    problem = builtin_problem("washer_9dv")
    names = list(problem.config.space.names)  # type: ignore[union-attr]
    h = pd.read_csv(REPO / run / "history.csv")
    h = h[h["phase"] != "standard"]  # the budget's evaluations, iteration 1 on
    n_init = int((h["phase"] == "initial").sum())
    y_all = h["objective_mm"].to_numpy(dtype=float)  # NaN where a simulation failed
    before = h[h["iteration"] <= start]
    ok = before[before["status"] == "ok"]
    x0 = ok.loc[ok["objective_mm"].idxmin(), [f"u_{n}" for n in names]].to_numpy(dtype=float)
    best_start = float(ok["objective_mm"].min())
    y = torch.tensor(y_all[:start])
    side = TrustRegion().length(torch.where(torch.isnan(y), math.inf, y), n_init, 1, len(names))
    evaluate = problem.objective()
    options = {"bounds": [0.0, 1.0], "seed": seed, "verbose": -9, "verb_log": 0, "verb_disp": 0}
    es = cma.CMAEvolutionStrategy(x0.tolist(), side / 4, options)
    seen = [v for v in y_all[:start] if math.isfinite(v)]
    left, best_cma = BUDGET - start, math.inf
    while left > 0:
        X = np.asarray(es.ask())[:left]
        values = [e.objective_mm for e in evaluate(X)]
        left -= len(X)
        seen += [v for v in values if math.isfinite(v)]
        best_cma = min([best_cma, *(v for v in values if math.isfinite(v))])
        if len(X) < es.popsize:
            break  # the budget ends within a generation: nothing more to tell
        es.tell(list(X), [v if math.isfinite(v) else max(seen) for v in values])
    return {
        "run": run,
        "start": start,
        "sigma0": side / 4,
        "committed": float(np.nanmin(y_all[:BUDGET])),
        "at_start": best_start,
        "hybrid": min(best_start, best_cma),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/last_percent/cma_finish.txt"))
    parser.add_argument("--starts", type=int, nargs="+", default=[60, 90])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1, help="CMA-ES's seed (cma: not 0)")
    args = parser.parse_args()
    best, _ = best_known_9dv(builtin_problem("washer_9dv").config.space)  # type: ignore[union-attr]
    target = 1.01 * best
    tasks = [(run, start, args.seed) for start in args.starts for run in RUNS]
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.jobs, initializer=torch.set_num_threads, initargs=(1,)) as pool:
        done = pool.map(_finish, tasks, chunksize=1)
    lines = [
        "python results/last_percent/cma_finish.py " + " ".join(sys.argv[1:]),
        f"code: {code_version()}; best known {best:.4f} mm, 1 % target {target:.4f} mm",
        "",
    ]
    for start in args.starts:
        mine = [r for r in done if r["start"] == start]
        lines.append(f"BO to {start}, then CMA-ES to {BUDGET}:")
        for r in mine:
            lines.append(
                f"  {r['run']}: at {start} {r['at_start']:.4f}, sigma0 {r['sigma0']:.3f}; "
                f"committed {r['committed']:.4f}, hybrid {r['hybrid']:.4f} mm"
            )
        committed = [r["committed"] for r in mine]
        hybrid = [r["hybrid"] for r in mine]
        wins = sum(h < c for h, c in zip(hybrid, committed, strict=True))
        losses = sum(h > c for h, c in zip(hybrid, committed, strict=True))
        lines += [
            f"  median: committed {statistics.median(committed):.4f}, hybrid "
            f"{statistics.median(hybrid):.4f} mm; within 1 %: committed "
            f"{sum(c <= target for c in committed)} of {len(mine)}, hybrid "
            f"{sum(h <= target for h in hybrid)}; the hybrid lower in {wins}, higher in {losses}",
            "",
        ]
    args.out.write_text("\n".join(lines))
    print("\n".join(lines))


if __name__ == "__main__":
    main()
