"""Would a SAAS GP help the 9-DV washer's trust-region runs? Two checks of the model, not of BO.

Issue 11 names SAAS priors (Eriksson and Jankowiak, "High-Dimensional Bayesian Optimization
with Sparse Axis-Aligned Subspaces", UAI 2021) among the stronger methods to try where the
9-DV runs stop short of the best known design. A SAAS GP is BoTorch's
``SaasFullyBayesianSingleTaskGP``: half-Cauchy priors that shrink every inverse lengthscale
towards 0 (an inert input) unless the data say otherwise, its hyperparameters sampled by NUTS
and the posterior averaged over the samples. It is built for many inputs of which few matter.
Before a BO run with it (each fit is NUTS, tens of seconds, against the MAP fit's ~0.1 s),
this script asks whether its model is any better where the runs need one, on the 20
trust-region runs already committed (``results/study``'s ``wmbo_logei_tr_2lhs`` and
``results/candidates``' ``wmbo_logei_tr``, seeds 0-9 each), against wm-bo's GP (ARD
Matérn-5/2, Gamma(3, 6) lengthscale priors, MAP):

1. **Ranking.** Fitted to a run's first ``--n-fit`` evaluations (default 90), how well does
   each model's posterior mean rank the run's next ones (Spearman's rho)? The infills a run
   made are where its own acquisition went, so a model that ranks them better would have
   sent it to better ones.
2. **The descent the runs miss.** The straight line from a run's best design (after all 120
   evaluations) to the best known design (``results/best_known.json``) descends in the
   objective; wm-bo's GP predicts a rise along it (docs/study.md, "Tuning the recommended
   config": "Where the runs that end above 1 % sit"). The script simulates the line at
   quarter steps and compares both models' means (fitted to all 120 evaluations) with the
   simulated values: a model that predicts the descent would let an acquisition follow it.

Writes ``--out`` (text): per run the two Spearman rhos, the lengthscales' medians, and along
the line the simulated values against the two models' means; then medians over the runs.
Needs BoTorch's fully Bayesian extra, ``pip install "botorch[fully_bayesian]"`` (JAX and
NumPyro; not a wm-bo dependency).

    .venv/bin/python results/last_percent/saas_check.py --out results/last_percent/saas_check.txt
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch
from scipy.stats import spearmanr

# tr_runs.py lies beside this script (Python puts the script's folder on sys.path).
from tr_runs import REPO, RUNS, best_known_9dv, gp_mean, run_points

from wm_bo.experiment.paper import code_version
from wm_bo.experiment.problems import builtin_problem

STEPS = (0.25, 0.5, 0.75, 1.0)
"""Fractions of the way from a run's best design to the best known design."""


def _saas_mean(
    X: np.ndarray, y: np.ndarray, Xt: np.ndarray, seed: int
) -> tuple[np.ndarray, np.ndarray]:
    """A SAAS GP fitted to ``X, y`` by NUTS: its mean at ``Xt`` (mm), median lengthscales.

    NUTS as in BoTorch's SAAS tutorial: 512 warm-up steps, 256 samples, every 16th kept.
    """
    from botorch.fit import fit_fully_bayesian_model_nuts
    from botorch.models.fully_bayesian import SaasFullyBayesianSingleTaskGP
    from botorch.models.transforms.outcome import Standardize

    model = SaasFullyBayesianSingleTaskGP(
        torch.from_numpy(X), torch.from_numpy(y).unsqueeze(-1), outcome_transform=Standardize(m=1)
    )
    fit_fully_bayesian_model_nuts(
        model, warmup_steps=512, num_samples=256, thinning=16, disable_progbar=True, seed=seed
    )
    with torch.no_grad():
        # The mixture's mean: the mean over the hyperparameter samples' posterior means.
        mean = model.posterior(torch.from_numpy(Xt)).mixture_mean.flatten().numpy()
    return mean, model.median_lengthscale.detach().numpy()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/last_percent/saas_check.txt"))
    parser.add_argument("--n-fit", type=int, default=90, help="evaluations the ranking fits use")
    parser.add_argument("--runs", type=int, default=len(RUNS), help="the first N of the 20 runs")
    args = parser.parse_args()
    torch.set_num_threads(1)
    problem = builtin_problem("washer_9dv")
    space = problem.config.space  # type: ignore[union-attr]
    names = list(space.names)
    best_value, u_best = best_known_9dv(space)
    evaluate = problem.objective()
    lines = [
        "python results/last_percent/saas_check.py " + " ".join(sys.argv[1:]),
        f"code: {code_version()}; best known {best_value:.4f} mm",
        "",
    ]
    rho_map: list[float] = []
    rho_saas: list[float] = []
    hits_map, hits_saas = 0, 0
    for run in RUNS[: args.runs]:
        X, y, it = run_points(REPO / run, names)
        fit, test = it <= args.n_fit, it > args.n_fit
        t0 = time.perf_counter()
        r_map = spearmanr(gp_mean(X[fit], y[fit], X[test]), y[test]).statistic
        saas, ls = _saas_mean(X[fit], y[fit], X[test], seed=0)
        r_saas = spearmanr(saas, y[test]).statistic
        rho_map.append(r_map)
        rho_saas.append(r_saas)
        # The line from the run's best design to the best known one, simulated.
        start = X[np.argmin(y)]
        line = np.array([start + t * (u_best - start) for t in STEPS])
        true = np.array([e.objective_mm for e in evaluate(line)])
        on_map = gp_mean(X, y, line)
        on_saas, _ = _saas_mean(X, y, line, seed=0)
        # Does the model predict the descent: its mean at the far end below the run's best?
        hits_map += int(on_map[-1] < y.min())
        hits_saas += int(on_saas[-1] < y.min())
        lines += [
            f"{run}: best {y.min():.4f} mm; ranking of evaluations {args.n_fit + 1}-120 "
            f"(Spearman): GP {r_map:+.2f}, SAAS {r_saas:+.2f}; SAAS median lengthscales "
            + " ".join(f"{n}={v:.2f}" for n, v in zip(names, ls, strict=True))
            + f" ({time.perf_counter() - t0:.0f} s)",
            "  line to the best known at " + ", ".join(f"{t:g}" for t in STEPS) + ":",
            "    simulated " + " ".join(f"{v:.4f}" for v in true),
            "    GP mean   " + " ".join(f"{v:.4f}" for v in on_map),
            "    SAAS mean " + " ".join(f"{v:.4f}" for v in on_saas),
        ]
        print("\n".join(lines[-5:]), flush=True)
    n = len(rho_map)
    lines += [
        "",
        f"median Spearman over {n} runs: GP {statistics.median(rho_map):+.2f}, "
        f"SAAS {statistics.median(rho_saas):+.2f}; SAAS higher in "
        f"{sum(s > m for s, m in zip(rho_saas, rho_map, strict=True))} of {n}",
        f"mean at the best known design below the run's best: GP in {hits_map} of {n}, "
        f"SAAS in {hits_saas} of {n}",
    ]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-2:]))


if __name__ == "__main__":
    main()
