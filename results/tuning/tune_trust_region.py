"""Tune the recommended 9-DV config's trust region, on seeds the committed study does not use.

The study found ``wmbo_logei_tr`` (LogEI after 10 LHS points, maximised in a TuRBO-1 trust region
with the tutorial's schedule; its runs are now in ``results/candidates``) the best method on the
9-DV washer, but with its median 1.4 % above the best known design: the runs that come within 1 % do
so only in their last 20 evaluations. This script varies the trust region's schedule
(``wm_bo.bo.TrustRegion`` fields), the acquisition and the LHS/infill split (``VARIANTS``) of
``configs/recommended_9dv.toml`` as it was then (10 + 110, ``BASE``) at its budget of 120
evaluations, on seeds 100 and up (``--seeds``), so that the choice is not made on the seeds that
then judge it.

Each (variant, seed) is an ordinary run folder, ``OUT/VARIANT/seed_N`` (``history.csv``,
``summary.json``): a complete one is reused, an interrupted one resumed. ``--jobs`` runs go
at a time, each on one core (its simulations serial). Writes ``OUT/tuning.csv`` (one row per
run: variant, seed, final best, evaluations to within 1 % of the best known) and
``OUT/tuning.txt`` (per variant: median final best, its gap to the best known, runs within
1 %). Only ``history.csv``, ``config.json`` and ``summary.json`` of each run are committed
(``results/tuning``); the time series are left out (60 MB) and are not needed for a reuse.

    .venv/bin/python results/tuning/tune_trust_region.py --out results/tuning --jobs 2

At the defaults (24 variants x 8 seeds, 120 evaluations of 120 s each) on an otherwise idle
2-core machine: the last six variants took 9 and 20 min for 16 and 32 runs (at e39c7f0 and
c06927a, about 1 min per run, 2 min for ``init20_q2``); the earlier ones, run at older commits
with slower simulations, 2-7 min per run and 10 for ``init20_ts``. ``--variants`` picks some.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import statistics
import sys
from pathlib import Path
from typing import Any

import pandas as pd
import torch

from wm_bo.evaluators import SerialEvaluator
from wm_bo.experiment.config import load_config
from wm_bo.experiment.paper import code_version
from wm_bo.experiment.runner import run_optimization
from wm_bo.experiment.store import read_history

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / "configs" / "recommended_9dv.toml"
BEST_KNOWN = REPO / "results" / "best_known.json"
VARIANTS: dict[str, dict[str, Any]] = {
    # TuRBO's tutorial: start at 0.8, halve after ceil(max(4, d)) = 9 failures in a row.
    "tutorial": {},
    # Halve after 4 failures in a row: the box shrinks onto the incumbent sooner.
    "fail4": {"trust_region": {"failure_tolerance": 4}},
    # The tutorial's schedule, every 4th infill maximised over the whole box: the runs that
    # end far above the best known sit in another basin (spin speed high, the spring angle
    # off its lower bound), which a box around the incumbent does not leave.
    "global4": {"trust_region": {"global_every": 4}},
    # Halve after 18 failures in a row: the box stays wider for longer. The runs that end 1-2 %
    # above the best known lie on a slope towards it, not in another minimum (the straight
    # line from one such run's best to the best known descends all the way), at 0.4 (unit
    # cube) from any point evaluated, where the GP predicts worse values: a box of side 0.025,
    # where the tutorial's schedule ends, cannot reach that far.
    "fail18": {"trust_region": {"failure_tolerance": 18}},
    # The paper's lower bound (A = 2) in the box: the runs near the best known still improve
    # in their last 20 evaluations, and LB, which did best on the 5-DV washer (results/study),
    # exploits the model's mean more directly than LogEI's improvement over the incumbent.
    "lb": {"acquisition": "lb"},
    # Twice the LHS (20 + 100): more starting points to find the best known's basin from.
    "init20": {"n_init": 20, "n_iter": 100},
    # init20 with Thompson sampling in the box, TuRBO's own acquisition: a posterior draw's
    # minimiser. The runs 1-2 % above the best known stop where their GP's mean rises although
    # the objective descends; a draw's minimiser lies wherever the posterior's spread lets a
    # draw descend, which reaches farther than LogEI's improvement over the incumbent.
    "init20_ts": {"n_init": 20, "n_iter": 100, "acquisition": "ts"},
    # A larger LHS still (30 + 90): init20 beat 10 points mostly by finding the best known's
    # basin (spring angle at its lower bound, low spin speed) more often.
    "init30": {"n_init": 30, "n_iter": 90},
    # Two more variants of init20 were run here and lost (the objective as the max of its six
    # 20 s window peaks, a GP each: 2.9048 mm median; a learned Kumaraswamy warp of each input:
    # 2.9071 mm; init20 2.9002 mm). Both options were then removed from wm_bo; their runs are
    # in the repository's history at commit 4c0f95a (results/tuning/init20_composite, _warp).
    # The two changes that each beat the tutorial's schedule at 10 + 110, together: the
    # 20-point LHS (init20) and the paper's LB in the box (lb).
    "init20_lb": {"n_init": 20, "n_iter": 100, "acquisition": "lb"},
    # init20 with the GP fitted to log f (bo.gp.log_outcome). The objective spans 2.9 to
    # 14 mm over a run's LHS, and one GP of f gives the spin speed a lengthscale of 1.2-1.4
    # (nearly flat) while along it, at two runs' best designs, the objective falls 0.5-4 % to
    # the bound; on log f the lengthscales shorten and, refitted on a study run's first 90
    # evaluations, the GP ranks the next 30 better (median Spearman 0.26 against 0.15 over
    # the 20 runs of wmbo_logei_tr and wmbo_logei_tr_2lhs in results/candidates and
    # results/study; one-off check).
    "init20_logy": {"n_init": 20, "n_iter": 100, "gp": {"log_outcome": True}},
    # init20 with the box never wider than its start (0.8). Of init20's runs in results/study
    # (wmbo_logei_tr_2lhs), the four that end 1.7-2.9 % above the best known still improve
    # fast at the end (seeds 2, 4, 9: 2.99 to 2.93, 3.03 to 2.94, 3.03 to 2.92 mm over the
    # last 30 evaluations); two of them had doubled their box to 1.6, which with the
    # lengthscale weights spans most of the unit cube, and searched there nearly globally
    # for 20-40 infills.
    "init20_lmax08": {"n_init": 20, "n_iter": 100, "trust_region": {"length_max": 0.8}},
    # init20 with a box half as wide at the start (0.4): the infills exploit the LHS's best
    # basin from the first one, the schedule as before.
    "init20_linit04": {"n_init": 20, "n_iter": 100, "trust_region": {"length_init": 0.4}},
    # init20 with the GP fitted to f clipped at Tukey's fence of the values so far
    # (GPOptions.winsorize, Ax's default): the 20-point LHS spans 2.9 to 14 mm, and its few
    # large values set the lengthscales (the spin speed's 1.2-1.4, nearly flat) where the
    # log (init20_logy) compressed every value, the clipping caps only the large ones.
    "init20_wins": {"n_init": 20, "n_iter": 100, "gp": {"winsorize": True}},
    # init20 with a Matérn-3/2 kernel (GPOptions.nu = 1.5) instead of the paper's 5/2: the
    # objective is the largest of three competing peaks (distribution, resonance passage, the
    # ramp's end), with kinks where the largest changes, which a twice-differentiable GP
    # rounds off; once differentiable paths need not.
    "init20_m32": {"n_init": 20, "n_iter": 100, "gp": {"nu": 1.5}},
    # init20 with BoTorch's dimension-scaled lengthscale prior (GPOptions.prior =
    # "dim_scaled", Hvarfner et al. 2024) instead of Gamma(3, 6): its lengthscales are longer
    # (median e^sqrt(2) * sqrt(9) = 12 in 9-D, against the Gamma's mean of 0.5), so a mean
    # fitted to a slope carries the slope on where Gamma's short lengthscales fall back to the
    # mean; the runs 1-2 % above the best known stop where their GP's mean rises although the
    # objective descends.
    "init20_dimprior": {"n_init": 20, "n_iter": 100, "gp": {"prior": "dim_scaled"}},
    # init20 with the acquisition maximised by BoTorch's multi-start L-BFGS-B (optimize_acqf,
    # 20 restarts from 1024 raw samples) instead of our GA: a gradient method converges onto
    # a smooth acquisition's maximum in the small boxes of the runs' last infills, where the
    # GA's population has to.
    "init20_lbfgsb": {"n_init": 20, "n_iter": 100, "optimizer": "lbfgsb"},
    # init20 with the GP's noise floor lowered from 1e-4 (a noise standard deviation of 1 % of
    # the observations' standard deviation, MATLAB's and BoTorch's floor) to 1e-6 (0.1 %) and
    # 1e-5 (0.3 %). The values a 9-DV run fits span 2.9 to 16-22 mm (standard deviation
    # 2.3-3.2 mm), so the default floor is a noise of about 0.027 mm, 1 % of the best known 2.86
    # mm: exactly the differences the 1 % target asks the GP to resolve, and the fitted noise
    # sits on the floor in the study's runs. The integrator's own error is about 0.1 % (RK4 at
    # 4 ms against 2 ms, docs/model.md), which 1e-6 matches.
    "init20_floor1e6": {"n_init": 20, "n_iter": 100, "gp": {"noise_floor": 1e-6}},
    "init20_floor1e5": {"n_init": 20, "n_iter": 100, "gp": {"noise_floor": 1e-5}},
    # init20 with every fit started from the prior modes (GPOptions.warm_start = False)
    # instead of the previous fit's hyperparameters: a warm start keeps the successive models
    # in one mode of the likelihood, which may be the one whose mean rises along the runs'
    # descent to the best known design.
    "init20_cold": {"n_init": 20, "n_iter": 100, "gp": {"warm_start": False}},
    # init20 with the box doubled after 2 improving infills in a row, not 3: a run that is
    # descending a slope towards the best known design gets the room to follow it sooner.
    "init20_succ2": {"n_init": 20, "n_iter": 100, "trust_region": {"success_tolerance": 2}},
    # init20 with EI instead of LogEI in the box: the paper's acquisition, whose flat regions
    # LogEI was chosen to avoid, may concentrate the infills closer to the incumbent.
    "init20_ei": {"n_init": 20, "n_iter": 100, "acquisition": "ei"},
    # init20 with batch qLogEI, 2 points per infill in the box (the "batch q"): the
    # same 120 evaluations in half the batches, so in about half the wall time with 2 workers
    # where the simulations dominate it (here the batch acquisition costs more than the
    # 0.34 s simulations: run serially, these runs take twice init20's time).
    "init20_q2": {"n_init": 20, "n_iter": 100, "acquisition": "qlogei", "q": 2},
}
"""Variant name to the ``[bo]`` fields it changes in ``BASE`` (whose ``trust_region = true`` a
variant's ``trust_region`` table replaces)."""
BASE = {"n_init": 10, "n_iter": 110}
"""The recommended config's budget split when this tuning ran (the study's ``wmbo_logei_tr``);
the recommended config now has ``init20``'s 20 + 100, the winner here."""


def run_one(task: tuple[str, int, Path]) -> dict[str, Any]:
    """Run (or resume, or reuse) one variant at one seed; its final best."""
    variant, seed, out = task
    base = load_config(CONFIG)
    bo = dataclasses.replace(base.bo, **{**BASE, **VARIANTS[variant]})
    config = dataclasses.replace(base, bo=bo, seed=seed, name=f"tune_{variant}_seed{seed}")
    folder = out / variant / f"seed_{seed}"
    summary = folder / "summary.json"
    if not (summary.exists() and json.loads(summary.read_text()).get("complete")):
        run_optimization(
            config,
            folder,
            resume=(folder / "history.csv").exists(),
            evaluator=SerialEvaluator(),
            progress=False,
        )
    h = read_history(folder / "history.csv")
    h = h[h["phase"] != "standard"]  # the budget's evaluations (iteration 1 on)
    return {
        "variant": variant,
        "seed": seed,
        "iteration": h["iteration"].tolist(),
        "objective_mm": h["objective_mm"].tolist(),  # NaN where a simulation failed
        "n_failed": int((h["status"] != "ok").sum()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/tuning"))
    parser.add_argument("--seeds", type=int, nargs=2, default=(100, 108), metavar=("FIRST", "END"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    args = parser.parse_args()
    best_known = json.loads(BEST_KNOWN.read_text())["washer_9dv"]["value"]
    target = 1.01 * best_known
    tasks = [(v, s, args.out) for v in args.variants for s in range(*args.seeds)]
    ctx = multiprocessing.get_context("spawn")
    # One torch thread per run, as the study's workers: two runs of two threads each on two
    # cores spend most of a run's small tensor operations waiting for each other.
    with ctx.Pool(args.jobs, initializer=torch.set_num_threads, initargs=(1,)) as pool:
        done = pool.map(run_one, tasks, chunksize=1)
    rows = []
    for r in done:
        values = pd.Series(r["objective_mm"], index=r["iteration"]).cummin().ffill()
        hit = values[values <= target]
        rows.append(
            {
                "variant": r["variant"],
                "seed": r["seed"],
                "final_best_mm": float(values.iloc[-1]),
                "evals_to_1pct": int(hit.index[0]) if len(hit) else None,
                "n_failed": r["n_failed"],
            }
        )
    table = pd.DataFrame(rows)
    table["evals_to_1pct"] = table["evals_to_1pct"].astype("Int64")  # empty: never within 1 %
    table.to_csv(args.out / "tuning.csv", index=False)
    lines = [
        "python results/tuning/tune_trust_region.py " + " ".join(sys.argv[1:]),
        f"code: {code_version()}",
        f"{CONFIG.relative_to(REPO)} with {json.dumps(BASE)}, seeds {args.seeds[0]}-"
        f"{args.seeds[1] - 1}; best known {best_known:.4f} mm, 1 % target {target:.4f} mm",
        f"  {'variant':<16} {'fields':<52} {'median':>8} {'gap %':>6} {'within 1 %':>10}",
    ]
    for variant in args.variants:
        mine = table[table["variant"] == variant]
        med = statistics.median(mine["final_best_mm"])
        within = int((mine["final_best_mm"] <= target).sum())
        fields = json.dumps(VARIANTS[variant]) if VARIANTS[variant] else "(defaults)"
        lines.append(
            f"  {variant:<16} {fields:<52} {med:>8.4f} {100 * (med / best_known - 1):>6.2f} "
            f"{within:>6}/{len(mine)}"
        )
    text = "\n".join(lines) + "\n"
    (args.out / "tuning.txt").write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
