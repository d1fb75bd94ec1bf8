"""Is the 9-DV washer's descent to the best known design a narrow valley, oblique to the axes?

The committed trust-region runs on the 9-DV washer end 0.4-4.3 % above the best known design;
from each run's best design the straight line to the best known descends, and both wm-bo's GP
and a SAAS GP predict a rise along it (``saas_check.txt``). One explanation is a valley
whose floor runs obliquely to the design variables: an ARD kernel's axis-aligned lengthscales
cannot represent it from the points a trust region puts around the incumbent, most of which
lie on the valley's walls. This script measures the valley's width at each run's best design:

- ``v``: the step from the run's best design ``u0`` (unit cube) to the best known one;
- along it, the simulated change ``f(u0 + s v) - f(u0)`` at ``s = --step`` (default 0.25);
- across it, ``--directions`` random directions orthogonal to ``v`` (seeded; in the
  subspace of the variables not on a bound at ``u0``), each scaled to the length of ``s v``
  and taken both ways from ``u0``; directions whose steps would leave the box are drawn again,
  so that no step is clipped (the output says where fewer were found).

In a valley, the step along ``v`` descends while most steps of the same length across it
rise, both ways, by more than the descent; the valley is oblique where ``v`` is not along one
variable's axis (the share of its squared length on its largest component is well below 1).
Writes ``--out`` (text) with the values per run and the counts over the runs (20 runs x
(1 + 2 x directions) simulations of 120 s; about 2 min on one core).

    .venv/bin/python results/last_percent/descent_valley.py \
        --out results/last_percent/descent_valley.txt
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

import numpy as np

# tr_runs.py lies beside this script (Python puts the script's folder on sys.path).
from tr_runs import REPO, RUNS, best_known_9dv, run_points

from wm_bo.experiment.paper import code_version
from wm_bo.experiment.problems import builtin_problem

ON_BOUND = 1e-3
"""A variable within this of a bound (unit cube) at the run's best design is left out of the
directions across (the spin speed, the spring angle, the counterweight density and the
damping mostly sit on a bound there)."""
TRIES = 10_000
"""Random directions drawn per run, at most, to find ``--directions`` whose steps both ways
stay inside the box (a step that left it would have to be clipped, shortened and turned)."""


def _across(
    u0: np.ndarray, v: np.ndarray, free: np.ndarray, length: float, k: int, rng: np.random.Generator
) -> np.ndarray:
    """Up to ``k`` steps of ``length`` orthogonal to ``v``, zero outside ``free``, in the box.

    Args:
        u0: ``d`` centre (unit cube).
        v: ``d`` direction the steps are orthogonal to.
        free: ``d`` booleans, the variables the steps may change.
        length: Each step's length.
        k: Steps wanted.
        rng: Draws the directions (uniform on the sphere of the free variables, less ``v``).

    Returns:
        ``m x d`` steps, ``m <= k``, each with ``u0 + w`` and ``u0 - w`` inside the unit cube.

    """
    v_free = np.where(free, v, 0.0)
    v_free /= np.linalg.norm(v_free)
    out: list[np.ndarray] = []
    for _ in range(TRIES):
        w = np.where(free, rng.standard_normal(v.size), 0.0)
        w -= (w @ v_free) * v_free  # Gram-Schmidt against the free part of v
        w *= length / np.linalg.norm(w)
        if np.all((u0 + w >= 0) & (u0 + w <= 1) & (u0 - w >= 0) & (u0 - w <= 1)):
            out.append(w)
            if len(out) == k:
                break
    return np.array(out).reshape(-1, v.size)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/last_percent/descent_valley.txt"))
    parser.add_argument("--step", type=float, default=0.25, help="fraction of the way, s")
    parser.add_argument("--directions", type=int, default=4, help="directions across, each way")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    problem = builtin_problem("washer_9dv")
    space = problem.config.space  # type: ignore[union-attr]
    names = list(space.names)
    best_value, u_best = best_known_9dv(space)
    evaluate = problem.objective()
    rng = np.random.default_rng(args.seed)
    lines = [
        "python results/last_percent/descent_valley.py " + " ".join(sys.argv[1:]),
        f"code: {code_version()}; best known {best_value:.4f} mm; step s = {args.step}, "
        f"{args.directions} directions across, both ways; changes in % of the run's best",
        "",
    ]
    along_down, wider = 0, 0
    across_up: list[float] = []
    axis_share: list[float] = []
    for run in RUNS:
        X, y, _ = run_points(REPO / run, names)
        u0, f0 = X[np.argmin(y)], float(y.min())
        v = u_best - u0
        free = (u0 > ON_BOUND) & (u0 < 1 - ON_BOUND)
        step = args.step * v
        # How oblique v is: the share of its squared length on its largest component (1: along
        # one variable's axis; 1/d: equally on all d).
        share = v**2 / float(v @ v)
        axis_share.append(float(share.max()))
        w = _across(u0, v, free, float(np.linalg.norm(step)), args.directions, rng)
        points = np.vstack([u0 + step, u0 + w, u0 - w])
        f = np.array([e.objective_mm for e in evaluate(points)])
        change = 100 * (f / f0 - 1)
        d_along, d_across = change[0], change[1:]
        along_down += int(d_along < 0)
        up = int((d_across > 0).sum())
        across_up.append(up / d_across.size)
        # The valley is narrower than the step across it where the step along descends and the
        # median step across rises by more.
        wider += int(d_along < 0 and np.nanmedian(d_across) > -d_along)
        lines += [
            f"{run}: best {f0:.4f} mm; step length {np.linalg.norm(step):.3f}; "
            f"variables across: {' '.join(n for n, fr in zip(names, free, strict=True) if fr)}; "
            "v's largest components: "
            + " ".join(f"{names[i]} {share[i]:.2f}" for i in np.argsort(-share)[:3]),
            f"  along: {d_along:+.2f} %; across: "
            + " ".join(f"{c:+.2f}" for c in d_across)
            + f" % ({up} of {d_across.size} rise; {len(w)} directions of {args.directions} "
            "found inside the box)",
        ]
        print("\n".join(lines[-2:]), flush=True)
    n = len(RUNS)
    lines += [
        "",
        f"the step along descends in {along_down} of {n} runs; steps across rise in a median "
        f"{100 * statistics.median(across_up):.0f} % of the directions; the median step across "
        f"rises by more than the step along descends (which it does) in {wider} of {n} runs",
        f"v's largest component holds a median {statistics.median(axis_share):.2f} of its squared "
        f"length (1: along one axis), at most {max(axis_share):.2f}",
    ]
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines[-2:]))


if __name__ == "__main__":
    main()
