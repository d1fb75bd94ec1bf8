"""The evaluation cache's effect on a study's wall time, measured side by side, per seed.

At one seed, nine of the 9-DV washer's runs start from the same 50-point LHS (wm-bo's five
acquisitions, the direct GA, both Optuna samplers and plain BoTorch), two of the 5-DV ones
from the same 20-point LHS, and every wm-bo washer run first simulates the standard design.
With the cache (``wm_bo.evaluation_cache``, ``wm-bo study``'s default) each of those designs
is simulated once; ``--no-cache`` simulates them in every run. The histories must be the same
either way, value for value (timing columns aside); this script checks that too, and against
a committed study folder when given one.

Each seed of ``configs/studies/study.toml`` (the runs issue 11 asks for and the wm-bo methods
its goals are judged by, 42 per seed; ``configs/studies/core.toml`` before 6db5052, the same
runs) is run from scratch both ways at ``--jobs 2``, the order
alternating by seed (cache first at even positions), so that a drift of the host does not
favour one. Printed: per seed the two wall times and their ratio, the median ratio, and each
way's median wall time per seed times the study's 10 seeds.

    .venv/bin/python experiments/bench_study_cache.py --seeds 0 1 --committed results/study \
        --out results/bench/study_cache

About 25 min per seed on 2 cores (both ways). Writes ``study_cache.txt`` and
``study_cache.csv`` (the table, a row per seed) under ``--out``; the run folders go to a
temporary folder.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd

from wm_bo.experiment.paper import code_version
from wm_bo.experiment.study import CACHE, available_methods, load_study, run_study
from wm_bo.experiment.study_compare import compare

STUDY = Path(__file__).resolve().parents[1] / "configs" / "studies" / "study.toml"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--study", type=Path, default=STUDY)
    parser.add_argument("--committed", type=Path, default=None, help="a study folder to match")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    study, notes = available_methods(load_study(args.study))
    for note in notes:
        print(note, file=sys.stderr)
    rows = []
    lines = []
    with tempfile.TemporaryDirectory() as tmp:
        for position, seed in enumerate(args.seeds):
            piece = dataclasses.replace(study, seeds=(seed,))
            walls = {}
            folders = {}
            for cache in (True, False) if position % 2 == 0 else (False, True):
                out = Path(tmp) / f"seed{seed}_{'cache' if cache else 'each'}"
                start = time.perf_counter()
                summary = run_study(piece, out, jobs=args.jobs, progress=False, cache=cache)
                walls[cache] = time.perf_counter() - start
                if summary["errors"]:
                    raise RuntimeError(f"runs failed: {summary['errors']}")
                folders[cache] = out
                print(f"seed {seed}, cache {cache}: {walls[cache]:.0f} s", flush=True)
            same = compare(folders[True], folders[False])
            kept = len(list((folders[True] / CACHE).glob("*/*.json")))
            row = {
                "seed": seed,
                "first": "cache" if position % 2 == 0 else "no cache",
                "cache_s": walls[True],
                "no_cache_s": walls[False],
                "ratio": walls[True] / walls[False],
                "runs": len(same),
                "same_both_ways": int(same["same_history"].sum()),
                "kept_designs": kept,
            }
            if args.committed is not None:
                row["same_as_committed"] = int(
                    compare(folders[True], args.committed)["same_history"].sum()
                )
            rows.append(row)
    table = pd.DataFrame(rows)
    ratio = statistics.median(table["ratio"])
    n = len(study.seeds)
    lines += [
        f"experiments/bench_study_cache.py --seeds {' '.join(map(str, args.seeds))} "
        f"--jobs {args.jobs} (study {args.study.name}, {table['runs'].iloc[0]} runs per seed)",
        f"code: {code_version()}",
        "",
        table.to_string(index=False, float_format=lambda v: f"{v:.3f}"),
        "",
        f"median wall time per seed: cache {statistics.median(table['cache_s']):.0f} s, "
        f"no cache {statistics.median(table['no_cache_s']):.0f} s; median ratio {ratio:.3f}",
        f"times the study's {n} seeds: cache {n * statistics.median(table['cache_s']) / 3600:.2f}"
        f" h, no cache {n * statistics.median(table['no_cache_s']) / 3600:.2f} h at --jobs "
        f"{args.jobs}",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "study_cache.txt").write_text(text + "\n")
        table.to_csv(args.out / "study_cache.csv", index=False)
    if (table["same_both_ways"] < table["runs"]).any():
        sys.exit(1)


if __name__ == "__main__":
    main()
