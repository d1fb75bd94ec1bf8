"""Study throughput: runs per hour at ``--jobs 1`` and ``--jobs 2``, measured side by side.

Goal (issue "Studies"): parallel runs keep both cores busy, so that ``--jobs 2`` gives close
to twice the runs per hour of ``--jobs 1`` on a 2-core machine. One BO run's infill phase is
sequential (a GP fit, an acquisition optimisation, one simulation), which is why a study runs
whole runs in parallel rather than the simulations inside one run.

The same small study (the 5-DV washer at the paper's 120 s runs, a 10 + 10 budget; wm-bo's EI,
random search and our GA on the simulator; 2 seeds: 6 runs) is run from scratch into a fresh
folder at ``--jobs 1`` and at ``--jobs 2``, alternating, ``--repeats`` times. Printed: the median
wall time and runs per hour of each, and their ratio.

    .venv/bin/python experiments/bench_study.py [--repeats 3] [--out results/bench]

About 2 min per repeat on 2 cores. Writes ``study.txt`` under ``--out`` when given.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from wm_bo.experiment.study import run_study, study_from_dict

STUDY = {
    "name": "bench_study",
    "seeds": [0, 1],
    "problems": {
        "washer_5dv": {"n_init": 10, "n_iter": 10, "methods": ["wmbo_ei", "random", "ga_direct"]}
    },
}


def timed(jobs: int) -> tuple[float, int]:
    """Wall time (s) and run count of the study from scratch at ``jobs``."""
    study = study_from_dict(STUDY)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        summary = run_study(study, Path(tmp) / "out", jobs=jobs, progress=False)
        wall = time.perf_counter() - start
    if summary["errors"]:
        raise RuntimeError(f"runs failed: {summary['errors']}")
    return wall, summary["done"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    walls: dict[int, list[float]] = {1: [], 2: []}
    runs = 0
    for _ in range(args.repeats):
        for jobs in (1, 2):
            wall, runs = timed(jobs)
            walls[jobs].append(wall)
    med = {j: statistics.median(w) for j, w in walls.items()}
    per_hour = {j: runs * 3600.0 / med[j] for j in med}
    lines = [
        f"study: {runs} runs (washer_5dv, 10 + 10, 120 s runs; wmbo_ei, random, ga_direct; "
        f"2 seeds), {args.repeats} repeats, medians",
        *(
            f"--jobs {j}: {med[j]:.1f} s per study ({', '.join(f'{w:.1f}' for w in walls[j])}), "
            f"{per_hour[j]:.0f} runs/hour"
            for j in (1, 2)
        ),
        f"ratio --jobs 2 / --jobs 1: {per_hour[2] / per_hour[1]:.2f} (2 cores: at most 2)",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "study.txt").write_text(text + "\n")


if __name__ == "__main__":
    main()
