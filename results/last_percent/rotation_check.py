"""Would a GP on rotated inputs see the 9-DV washer's oblique valley? A check of the model.

``descent_valley.txt`` finds that from each committed trust-region run's best design
the way to the best known design is a narrow valley, oblique to the design variables, and
``saas_check.txt`` that neither wm-bo's GP (ARD Matérn-5/2) nor a SAAS GP predicts the
descent along it. An ARD kernel has one lengthscale per variable; a valley that mixes several
needs a metric with other axes. This script tries the cheapest such metric, one a run could
compute from its own data at every infill with one setting, the elite's share: rotate the unit-cube
inputs onto the principal axes of the run's best points (the ``--elite`` fraction of them,
the way CMA-ES estimates its search covariance from its best samples; Hansen, "The CMA
Evolution Strategy: A Tutorial", 2016) and fit wm-bo's GP, unchanged, to the rotated inputs.
The rotation is about the cube's centre, so distances are kept and the lengthscale prior means
what it did. On the 20 runs of ``saas_check.txt``:

1. **The premise.** ``|cos|`` between the elite's first principal axis and the direction ``v``
   from the run's best design to the best known one (1: the elite lies along the valley).
2. **Ranking.** Fitted (rotation included) to the first ``--n-fit`` evaluations (default 90),
   Spearman's rho between each GP's mean and the next evaluations' values.
3. **The descent.** Fitted to all 120, each GP's mean along the line to the best known design
   at quarter steps (the simulated values are ``saas_check.txt``'s), and whether it
   predicts any descent there: its mean at the first quarter step below the run's best.

    .venv/bin/python results/last_percent/rotation_check.py \
        --out results/last_percent/rotation_check.txt
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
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


def elite_axes(X: np.ndarray, y: np.ndarray, fraction: float) -> np.ndarray:
    """``d x d`` principal axes (columns, largest variance first) of the best points.

    Args:
        X: ``n x d`` unit-cube points.
        y: ``n`` values (minimised).
        fraction: Share of the points that make the elite (at least ``d + 1`` of them).

    Returns:
        The eigenvectors of the elite's sample covariance, one per column, ordered by
        decreasing eigenvalue: an orthogonal matrix ``R`` whose ``x @ R`` are the coordinates
        along those axes.

    """
    k = max(X.shape[1] + 1, int(np.ceil(fraction * len(y))))
    elite = X[np.argsort(y)[:k]]
    values, vectors = np.linalg.eigh(np.cov(elite, rowvar=False))
    return vectors[:, np.argsort(-values)]


def _mean(X: np.ndarray, y: np.ndarray, Xt: np.ndarray, R: np.ndarray | None) -> np.ndarray:
    """wm-bo's GP fitted to ``X, y`` (rotated onto the axes ``R`` about the centre): mean at ``Xt``.

    ``R`` None: the inputs as they are.
    """
    if R is not None:
        X, Xt = (X - 0.5) @ R + 0.5, (Xt - 0.5) @ R + 0.5
    return gp_mean(X, y, Xt)


def _random_cos(d: int) -> float:
    """Mean ``|cos|`` between a fixed and a uniformly random direction in ``d`` dimensions."""
    return math.gamma(d / 2) / (math.sqrt(math.pi) * math.gamma((d + 1) / 2))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/last_percent/rotation_check.txt"))
    parser.add_argument("--n-fit", type=int, default=90, help="evaluations the ranking fits use")
    parser.add_argument("--elite", type=float, default=0.25, help="share of the best points")
    args = parser.parse_args()
    torch.set_num_threads(1)
    space = builtin_problem("washer_9dv").config.space  # type: ignore[union-attr]
    names = list(space.names)
    best_value, u_best = best_known_9dv(space)
    lines = [
        "python results/last_percent/rotation_check.py " + " ".join(sys.argv[1:]),
        f"code: {code_version()}; best known {best_value:.4f} mm; elite: the best "
        f"{100 * args.elite:g} % of the points",
        "",
    ]
    cosines: list[float] = []
    rho_gp: list[float] = []
    rho_rot: list[float] = []
    down_gp, down_rot = 0, 0
    for run in RUNS:
        X, y, it = run_points(REPO / run, names)
        start = X[np.argmin(y)]
        v = u_best - start
        R_all = elite_axes(X, y, args.elite)
        cos = abs(float(R_all[:, 0] @ v) / float(np.linalg.norm(v)))
        fit, test = it <= args.n_fit, it > args.n_fit
        R_fit = elite_axes(X[fit], y[fit], args.elite)
        r_gp = spearmanr(_mean(X[fit], y[fit], X[test], None), y[test]).statistic
        r_rot = spearmanr(_mean(X[fit], y[fit], X[test], R_fit), y[test]).statistic
        line = np.array([start + t * v for t in STEPS])
        on_gp, on_rot = _mean(X, y, line, None), _mean(X, y, line, R_all)
        cosines.append(cos)
        rho_gp.append(r_gp)
        rho_rot.append(r_rot)
        down_gp += int(on_gp[0] < y.min())
        down_rot += int(on_rot[0] < y.min())
        lines += [
            f"{run}: best {y.min():.4f} mm; |cos(elite axis 1, v)| {cos:.2f}; ranking of "
            f"evaluations {args.n_fit + 1}-120 (Spearman): GP {r_gp:+.2f}, rotated {r_rot:+.2f}",
            "  mean along the line at "
            + ", ".join(f"{t:g}" for t in STEPS)
            + ": GP "
            + " ".join(f"{m:.4f}" for m in on_gp)
            + "; rotated "
            + " ".join(f"{m:.4f}" for m in on_rot),
        ]
        print("\n".join(lines[-2:]), flush=True)
    n = len(RUNS)
    lines += [
        "",
        f"median |cos(elite axis 1, v)| {statistics.median(cosines):.2f} (the mean for a "
        f"random direction in {len(names)}-D: {_random_cos(len(names)):.2f})",
        f"median Spearman over {n} runs: GP {statistics.median(rho_gp):+.2f}, rotated "
        f"{statistics.median(rho_rot):+.2f}; rotated higher in "
        f"{sum(r > g for r, g in zip(rho_rot, rho_gp, strict=True))} of {n}",
        f"mean at the first quarter step below the run's best: GP in {down_gp} of {n}, "
        f"rotated in {down_rot} of {n}",
    ]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-3:]))


if __name__ == "__main__":
    main()
