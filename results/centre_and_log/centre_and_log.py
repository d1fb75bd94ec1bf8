"""What of Ax's lead on Levy-9 comes from its first point, the box centre, and what from the model?

``results/study`` had Ax's default ahead of every wm-bo method of the paper's kind on Levy-9 (median
regret 0.54 against ``wmbo_lb``'s 1.57; the centred trust region this script led to,
``wmbo_logei_tr_centre_wins``, now has 0.103 there), and ``results/centre_check`` shows that moving
Levy's optimum away from the centre (``levy9s``) takes most of that lead away. This script asks the
same of wm-bo's side: the paper's LB (A = 2) at the study's budget, with and without the box centre
as its first point (the rest of the seeded LHS after it, as ``minimize``'s ``X_init`` does), and
with and without the GP fitted to log f (``GPOptions.log_outcome``) or to f clipped at Tukey's fence
(``GPOptions.winsorize``, as Ax's default does): Levy's values run from about 0.1 near its optimum
to 300 at the box's corners, and a GP of f spends its lengthscales on the walls. On the study's test
functions (``wm_bo.experiment.problems.TEST_FUNCTIONS``, their budgets) and on seeds the study does
not use (``--seeds``, default 100-109), so that no choice is made on the seeds that judge it; log f
only where f > 0 (not on Hartmann-6). Writes ``--out`` (one table: median and quartiles of the final
regret per function and variant, then every run's). The last variants ask whether one wm-bo method
can lead on every test function: LogEI after the small LHS (which finds Hartmann-6's global minimum
where LB after the study's LHS stops in its second-best one), with the centre first and the clipping
or log f that take Levy-9. A one-off experiment, not a study method.

    .venv/bin/python results/centre_and_log/centre_and_log.py \
        --out results/centre_and_log/centre_and_log.txt --jobs 2 \
        --variants lb lb_centre lb_logy lb_logy_centre
    .venv/bin/python results/centre_and_log/centre_and_log.py \
        --out results/centre_and_log/centre_and_wins.txt --jobs 2 \
        --variants lb_wins lb_wins_centre

    .venv/bin/python results/centre_and_log/centre_and_log.py \
        --out results/centre_and_log/one_method.txt --jobs 2 \
        --variants logei_small_centre logei_small_wins_centre logei_small_logy_centre \
        lb_small_wins_centre
    .venv/bin/python results/centre_and_log/centre_and_log.py \
        --out results/centre_and_log/one_method_tr.txt --jobs 2 \
        --variants logei_tr_centre logei_tr_wins_centre

About 10, 7, 18 and 10 min on 2 cores (140, 80, 150 and 80 runs; Levy's 80 evaluations
~15 s each).
"""

from __future__ import annotations

import argparse
import multiprocessing
import statistics
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from wm_bo.bo import minimize
from wm_bo.experiment.baselines import small_init_size
from wm_bo.experiment.paper import code_version
from wm_bo.experiment.problems import TEST_FUNCTIONS

FUNCTIONS = ("levy9", "levy9s", "hartmann6", "branin")


@dataclass(frozen=True)
class Variant:
    """One variant: where it starts, its GP, its acquisition and its initial design's size.

    Attributes:
        centre: The box centre as the first point (Ax's default's first point).
        gp: ``GPOptions`` fields.
        acquisition: ``"lb"`` (A = 2, the paper's) or ``"logei"``.
        small: An LHS of ``small_init_size(d)`` = max(5, d + 1) points instead of the
            study's, the rest of the same budget as infills (the study's
            ``wmbo_logei_small``).
        trust_region: The acquisition maximised in a TuRBO-1 trust region (the study's
            ``wmbo_logei_tr``, with ``small``).

    """

    centre: bool = False
    gp: dict[str, bool] = field(default_factory=dict, hash=False)
    acquisition: str = "lb"
    small: bool = False
    trust_region: bool = False


VARIANTS: dict[str, Variant] = {
    "lb": Variant(),
    "lb_centre": Variant(centre=True),
    "lb_logy": Variant(gp={"log_outcome": True}),
    "lb_logy_centre": Variant(centre=True, gp={"log_outcome": True}),
    # The clipping Ax's default does (GPOptions.winsorize: Tukey's fence), any sign of f.
    "lb_wins": Variant(gp={"winsorize": True}),
    "lb_wins_centre": Variant(centre=True, gp={"winsorize": True}),
    # One method for every test function? The small LHS and LogEI that find Hartmann-6's
    # global minimum (the study's wmbo_logei_small), with the centre and the clipping or log
    # that take Levy-9 (log f only where f > 0).
    "logei_small": Variant(acquisition="logei", small=True),
    "logei_small_centre": Variant(centre=True, acquisition="logei", small=True),
    "logei_small_wins_centre": Variant(
        centre=True, gp={"winsorize": True}, acquisition="logei", small=True
    ),
    "logei_small_logy_centre": Variant(
        centre=True, gp={"log_outcome": True}, acquisition="logei", small=True
    ),
    "lb_small_wins_centre": Variant(centre=True, gp={"winsorize": True}, small=True),
    # The same in the trust region (wmbo_logei_tr, results/candidates, then wm-bo's best on
    # Branin and Hartmann-6), whose box starts around the centre's basin.
    "logei_tr_centre": Variant(centre=True, acquisition="logei", small=True, trust_region=True),
    "logei_tr_wins_centre": Variant(
        centre=True, gp={"winsorize": True}, acquisition="logei", small=True, trust_region=True
    ),
}
POSITIVE = frozenset({"levy9", "levy9s", "branin"})
"""The functions > 0 over their box: log f exists (Hartmann-6 is negative, its optimum -3.32)."""


def variants_of(function: str, chosen: list[str]) -> list[str]:
    """The ``chosen`` variants that apply to ``function``: a GP of log f only where f > 0."""
    return [
        v for v in chosen if function in POSITIVE or not VARIANTS[v].gp.get("log_outcome", False)
    ]


def run_one(task: tuple[str, str, int]) -> tuple[str, str, int, float]:
    """One run's final regret: best value found minus the function's optimum."""
    function, variant, seed = task
    factory, n_init, n_iter = TEST_FUNCTIONS[function]
    fn = factory()
    lower, upper = fn.bounds[0].double(), fn.bounds[1].double()
    d = lower.numel()
    spec = VARIANTS[variant]
    if spec.small:
        n_init, n_iter = small_init_size(d), n_init + n_iter - small_init_size(d)

    def f(U: torch.Tensor) -> torch.Tensor:
        return fn(lower + U * (upper - lower)).double()

    result = minimize(
        f,
        torch.stack([torch.zeros(d), torch.ones(d)]).double(),
        n_init=n_init,
        n_iter=n_iter,
        acquisition=spec.acquisition,
        acquisition_options={"A": 2.0} if spec.acquisition == "lb" else {},
        seed=seed,
        initial_design="centre" if spec.centre else "lhs",
        gp=spec.gp or {},
        trust_region=spec.trust_region,
    )
    best = float(torch.nan_to_num(result.y, nan=float("inf")).min())
    return function, variant, seed, best - float(fn.optimal_value)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--seeds", type=int, nargs=2, default=(100, 110), metavar=("FIRST", "END"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS))
    args = parser.parse_args()
    if args.seeds[1] <= args.seeds[0]:
        parser.error(f"--seeds {args.seeds[0]} {args.seeds[1]}: allowed FIRST < END")
    tasks = [
        (f, v, s)
        for f in FUNCTIONS
        for v in variants_of(f, args.variants)
        for s in range(*args.seeds)
    ]
    start = time.perf_counter()
    # One torch thread per run: two runs of two threads each on two cores wait on each other.
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(args.jobs, initializer=torch.set_num_threads, initargs=(1,)) as pool:
        done = pool.map(run_one, tasks, chunksize=1)
    lines = [
        "python results/centre_and_log/centre_and_log.py " + " ".join(sys.argv[1:]),
        f"code: {code_version()}; {len(tasks)} runs in {(time.perf_counter() - start) / 60:.1f} "
        f"min; seeds {args.seeds[0]}-{args.seeds[1] - 1}; LB (A = 2) unless named, at the "
        "study's budgets",
        f"  {'function':<10} {'variant':<24} {'median regret':>13} {'quartiles':>20}",
    ]
    for function in FUNCTIONS:
        for variant in variants_of(function, args.variants):
            r = [x for f, v, _, x in done if f == function and v == variant]
            q1, q3 = np.quantile(r, [0.25, 0.75])
            lines.append(
                f"  {function:<10} {variant:<24} {statistics.median(r):>13.4g} "
                f"{f'[{q1:.3g}, {q3:.3g}]':>20}"
            )
    lines.append("every run (function, variant, seed, regret):")
    lines += [f"  {f} {v} {s} {x:.6g}" for f, v, s, x in done]
    text = "\n".join(lines) + "\n"
    args.out.write_text(text)
    print(text, end="")


if __name__ == "__main__":
    main()
