"""Reproduce the paper with the library functions the CLI uses (a starting point for your own).

Without ``--only`` it runs what ``wm-bo reproduce --out DIR`` runs, through the same
:func:`wm_bo.experiment.paper.reproduce`: the standard design and the Fig 9 sweep, the four
case studies (``configs/case*.toml``), a follow-up on the damper angles
(:func:`~wm_bo.experiment.paper.followup_config`), then the figures, Tables 2 and 3 and
``REPORT.md``. With ``--only`` it runs the named case studies one by one with
:func:`~wm_bo.experiment.runner.run_optimization` and
:func:`~wm_bo.experiment.run_figures.figures_for_dir`: the pieces to recombine for your own
experiment. Everything is restartable: rerun the same command after an interruption and
finished parts are reused, an interrupted case study is resumed.

    .venv/bin/python experiments/reproduce_paper.py --out results/paper
    .venv/bin/python experiments/reproduce_paper.py --out runs/seed1 --seed 1 --only case1_5dv_ei
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from wm_bo.experiment.config import load_config
from wm_bo.experiment.paper import STUDIES, default_configs_dir, reproduce
from wm_bo.experiment.run_figures import figures_for_dir, iteration_text
from wm_bo.experiment.runner import run_optimization
from wm_bo.experiment.store import HISTORY

CASES = [case for runs in STUDIES.values() for case in runs.values()]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("results/paper"))
    parser.add_argument("--configs", type=Path, default=default_configs_dir())
    parser.add_argument("--workers", type=int, default=0, help="sweep processes (0: all cores)")
    parser.add_argument("--only", nargs="+", choices=CASES, help="run just these case studies")
    parser.add_argument("--seed", type=int, help="override the configs' seed (with --only)")
    args = parser.parse_args()
    start = time.perf_counter()
    if not args.only:
        if args.seed is not None:
            parser.error("--seed needs --only (the paper's report compares the configs' seeds)")
        print(f"wrote {reproduce(args.out, configs_dir=args.configs, workers=args.workers)}")
    else:
        for case in args.only:
            config = load_config(args.configs / f"{case}.toml").with_seed(args.seed)
            run_dir = args.out / case
            summary = run_optimization(config, run_dir, resume=(run_dir / HISTORY).exists())
            figures_for_dir(run_dir)
            best = summary.best
            if best is None:
                print(f"{case}: every evaluation failed")
                continue
            print(f"{case}: best max |X| {best.objective_mm:.4f} mm at {iteration_text(best)}")
    print(f"wall time {(time.perf_counter() - start) / 60:.1f} min")


if __name__ == "__main__":
    main()
