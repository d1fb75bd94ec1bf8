"""A study rerun on another machine, against the committed study's seed-to-seed spread.

Across machines a seed does not fix a run bit for bit (``docs/reliability.md``), so a rerun is
checked statistically: for each problem and method, is the rerun's final best within the range
of the committed study's ten seeds, and how far is it from the committed value of its own
seed, in units of the committed interquartile range?

    .venv/bin/python results/determinism/spread_check.py RERUN_DIR results/study \
        [--out results/determinism/spread_check.txt]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import pandas as pd


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rerun", type=Path)
    parser.add_argument("committed", type=Path)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
    new = pd.read_csv(args.rerun / "runs.csv")
    old = pd.read_csv(args.committed / "runs.csv")
    rows = []
    for (problem, method), runs in new.groupby(["problem", "method"], sort=False):
        ref = old[(old.problem == problem) & (old.method == method)]
        for _, run in runs.iterrows():
            same = ref[ref.seed == run.seed].final_best
            q1, q3 = ref.final_best.quantile([0.25, 0.75])
            iqr = q3 - q1
            rows.append(
                {
                    "problem": problem,
                    "method": method,
                    "seed": int(run.seed),
                    "rerun": run.final_best,
                    "committed": float(same.iloc[0]) if len(same) else float("nan"),
                    "committed_min": ref.final_best.min(),
                    "committed_median": ref.final_best.median(),
                    "committed_max": ref.final_best.max(),
                    "within_range": ref.final_best.min() <= run.final_best <= ref.final_best.max(),
                    "same_bits": bool(len(same)) and float(same.iloc[0]) == run.final_best,
                    "off_in_iqr": (run.final_best - float(same.iloc[0])) / iqr if iqr else 0.0,
                }
            )
    table = pd.DataFrame(rows)
    lines = [
        f"$ .venv/bin/python results/determinism/spread_check.py {args.rerun} {args.committed}",
        "",
        table.to_string(index=False, float_format=lambda v: f"{v:.4g}"),
        "",
        f"{int(table.within_range.sum())} of {len(table)} reruns within the committed range of "
        f"their method's seeds; {int(table.same_bits.sum())} equal to the committed run bit for "
        f"bit; median |rerun - committed| = {table.off_in_iqr.abs().median():.2f} IQR",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)


if __name__ == "__main__":
    main()
