"""Compare a rerun of study runs with the committed ones: same histories, and their wall times.

A study is a pure function of its seeds, so a rerun of any of its pieces must write the same
``history.csv`` rows as the committed study, value for value (the timing columns aside). This
script checks that for every run of the rerun folder, and sets each run's wall time beside the
committed one's, which tells a slow host (or a busy one) from a slow method.

    .venv/bin/wm-bo study configs/studies/study.toml --out /tmp/rerun --seeds 0 --jobs 2
    .venv/bin/python experiments/compare_study_rerun.py /tmp/rerun results/study

Exit status 1 if any history differs.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

from wm_bo.experiment.records import HistoryRow
from wm_bo.experiment.store import read_history, read_json


def compare(rerun: Path, committed: Path) -> pd.DataFrame:
    """One row per run of ``rerun``: whether its history equals the committed one, wall times."""
    rows = []
    for summary in sorted((rerun / "runs").glob("*/*/seed_*/summary.json")):
        folder = summary.parent
        relative = folder.relative_to(rerun / "runs")
        if not (committed / "runs" / relative / "summary.json").exists():
            # A run the committed study does not have (another method or seed): not compared.
            rows.append(
                {"run": str(relative), "same_history": False, "rerun_s": float("nan"),
                 "committed_s": float("nan")}
            )  # fmt: skip
            continue
        new, old = (
            read_history(folder / "history.csv"),
            read_history(committed / "runs" / relative / "history.csv"),
        )
        timing = set(HistoryRow.TIMING_COLUMNS)
        columns = [c for c in new.columns if c not in timing]
        same = list(new.columns) == list(old.columns) and new[columns].equals(old[columns])
        new_s = float(read_json(summary)["timings"]["wall_time_s"])
        old_s = float(
            read_json(committed / "runs" / relative / "summary.json")["timings"]["wall_time_s"]
        )
        rows.append(
            {"run": str(relative), "same_history": same, "rerun_s": new_s, "committed_s": old_s}
        )
    out = pd.DataFrame(rows)
    out["ratio"] = out["rerun_s"] / out["committed_s"]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rerun", type=Path, help="the rerun's study folder")
    parser.add_argument("committed", type=Path, help="the committed study folder")
    args = parser.parse_args()
    table = compare(args.rerun, args.committed)
    if table.empty:
        print(f"error: {args.rerun}/runs holds no finished run", file=sys.stderr)
        sys.exit(2)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    missing = int(table["committed_s"].isna().sum())
    if missing:
        print(f"\n{missing} run(s) of the rerun are not in {args.committed} (rows with NaN)")
    same = int(table["same_history"].sum())
    print(
        f"\n{same} of {len(table)} histories equal the committed ones (timing columns aside); "
        f"wall time of the runs: {table['rerun_s'].sum():.0f} s against "
        f"{table['committed_s'].sum():.0f} s committed (median ratio {table['ratio'].median():.3f})"
    )
    sys.exit(0 if same == len(table) else 1)


if __name__ == "__main__":
    main()
