"""Compare a rerun of study runs with the committed ones: same histories, and their wall times.

A study is a pure function of its seeds, so a rerun of any of its pieces must write the same
``history.csv`` rows as the committed study, value for value (the timing columns aside).
:func:`compare` checks that for every finished run of the rerun folder and sets each run's
wall time beside the committed one's, which tells a slow host (or a busy one) from a slow
method::

    wm-bo study configs/studies/study.toml --out /tmp/rerun --seeds 0 --jobs 2
    wm-bo study-compare /tmp/rerun results/study

The command's exit status is 1 if any history differs (or a run is not in the committed
study).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from wm_bo.errors import MissingFileError
from wm_bo.experiment.objective_names import renamed_columns, unit_of_columns
from wm_bo.experiment.records import HistoryRow
from wm_bo.experiment.store import read_history, read_json

COLUMNS = ["run", "same_history", "rerun_s", "committed_s", "ratio"]
"""The columns of :func:`compare`'s table."""


def _same_history(new: Path, old: Path) -> bool:
    """Whether two ``history.csv`` files hold the same rows, timing columns aside.

    The objective's columns are compared by value whatever unit names them: a committed
    study written when every problem's were ``objective_mm``
    (:mod:`wm_bo.experiment.objective_names`) is the same run as a rerun that names them
    for the problem's unit.
    """
    a, b = read_history(new), read_history(old)
    unit, committed_unit = unit_of_columns(a.columns), unit_of_columns(b.columns)
    if unit is not None and committed_unit is not None:
        b.columns = pd.Index(renamed_columns(b.columns, committed_unit, unit))
    timing = set(HistoryRow.TIMING_COLUMNS)
    columns = [c for c in a.columns if c not in timing]
    return list(a.columns) == list(b.columns) and a[columns].equals(b[columns])


def _wall_time_s(summary: Path) -> float:
    return float(read_json(summary)["timings"]["wall_time_s"])


def compare(rerun: Path, committed: Path) -> pd.DataFrame:
    """One row per finished run of ``rerun``: whether its history equals the committed one.

    Args:
        rerun: The rerun's study folder.
        committed: The committed study folder.

    Returns:
        Columns ``run`` (``<problem>/<method>/seed_<n>``), ``same_history``, ``rerun_s`` and
        ``committed_s`` (the runs' wall times, s) and ``ratio``; a run the committed study
        does not have (another method or seed) has ``same_history`` False and NaN times.

    """
    rows = []
    for summary in sorted((Path(rerun) / "runs").glob("*/*/seed_*/summary.json")):
        folder = summary.parent
        relative = folder.relative_to(Path(rerun) / "runs")
        old = Path(committed) / "runs" / relative
        if not (old / "summary.json").exists():
            nan = float("nan")
            rows.append((str(relative), False, nan, nan))
            continue
        same = _same_history(folder / "history.csv", old / "history.csv")
        times = _wall_time_s(summary), _wall_time_s(old / "summary.json")
        rows.append((str(relative), same, *times))
    out = pd.DataFrame(rows, columns=COLUMNS[:-1])
    out["same_history"] = out["same_history"].astype(bool)
    out["ratio"] = out["rerun_s"] / out["committed_s"]
    return out


def comparison_text(rerun: Path, committed: Path) -> tuple[str, bool]:
    """The comparison as text (the table, then a summary), and whether every history is equal.

    Raises:
        MissingFileError: ``rerun`` holds no finished run, or ``committed`` no ``runs/``.

    """
    if not (Path(committed) / "runs").is_dir():
        raise MissingFileError(f"COMMITTED: {committed} holds no runs/; allowed: a study folder")
    table = compare(rerun, committed)
    if table.empty:
        raise MissingFileError(
            f"RERUN: {rerun}/runs holds no finished run; allowed: a study folder with runs"
        )
    lines = [table.to_string(index=False, float_format=lambda v: f"{v:.3f}")]
    missing = int(table["committed_s"].isna().sum())
    if missing:
        lines.append(f"\n{missing} run(s) of the rerun are not in {committed} (rows with NaN)")
    same = int(table["same_history"].sum())
    lines.append(
        f"\n{same} of {len(table)} histories equal the committed ones (timing columns aside); "
        f"wall time of the runs: {table['rerun_s'].sum():.0f} s against "
        f"{table['committed_s'].sum():.0f} s committed (median ratio {table['ratio'].median():.3f})"
    )
    return "\n".join(lines) + "\n", same == len(table)
