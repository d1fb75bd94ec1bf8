"""Cut-off copies of committed study runs resume under the current code to their committed end.

One run per problem kind and method kind: a test function and the washer, a peer and wm-bo.
A peer's run and the washer's simulations are the same floats on any machine, so those resume
to the committed history exactly, every column but the timings. A wm-bo run's GP fits differ
in their last digits from one CPU to another (``docs/reliability.md``), so there the rows
before the cut must be kept as they are and the initial design must come back exactly; the
loop's own tests show that a resume on one machine is exact.
"""

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from wm_bo.experiment.methods import METHODS
from wm_bo.experiment.runner import run_optimization
from wm_bo.experiment.store import read_history
from wm_bo.experiment.study import load_study, run_dir
from wm_bo.experiment.study_run import ParentGuard, run_one, wmbo_config

REPO = Path(__file__).resolve().parents[2]
STUDY = load_study(REPO / "configs" / "studies" / "study.toml")
TIMING = ["sim_time_s", "fit_time_s", "acq_time_s"]


def _task(problem: str, method: str):
    return next(
        t for t in STUDY.tasks() if t.problem.id == problem and t.method == method and t.seed == 0
    )


def _cut_copy(task, tmp_path: Path, keep: int, in_mm: bool = False) -> tuple[Path, pd.DataFrame]:
    """A copy of the committed run with its first ``keep`` rows and no summary.

    ``in_mm``: with the objective's columns named as wm-bo named every problem's before they
    followed its unit (``objective_mm``, ``best_so_far_mm``), as a user's older folder is.
    """
    source = run_dir(REPO / "results" / "study", task)
    copy = tmp_path / "run"
    shutil.copytree(source, copy)
    (copy / "summary.json").unlink()
    lines = (copy / "history.csv").read_text().splitlines(True)
    if in_mm:
        lines[0] = lines[0].replace(",objective,best_so_far,", ",objective_mm,best_so_far_mm,")
        assert "objective_mm" in lines[0]
    (copy / "history.csv").write_text("".join(lines[: keep + 1]))
    return copy, read_history(source / "history.csv")


def _untimed(frame: pd.DataFrame) -> pd.DataFrame:
    """Every column but the timings, a failure's reason as its kind: the committed washer runs
    were made before a collision stopped the run, and their reasons quote the peak reached
    where the current text says when the gap was passed (``docs/model.md``)."""
    out = frame.drop(columns=[c for c in TIMING if c in frame.columns])
    return out.assign(reason=out["reason"].str.split(" sensor").str[0])


@pytest.mark.parametrize(
    ("problem", "keep", "in_mm"),
    [("branin", 10, False), ("branin", 10, True), ("washer_5dv", 48, False)],
    ids=["branin", "branin-written-in-mm", "washer_5dv"],
)
def test_a_peers_cut_off_run_resumes_to_its_committed_history(tmp_path, problem, keep, in_mm):
    task = _task(problem, "random")
    copy, committed = _cut_copy(task, tmp_path, keep, in_mm)
    assert run_one(task.problem, METHODS["random"], 0, copy, ParentGuard(None)) == "done"
    pd.testing.assert_frame_equal(_untimed(read_history(copy / "history.csv")), _untimed(committed))


def test_a_wmbo_test_function_run_resumes_from_its_rows_without_proposing_them_again(tmp_path):
    task = _task("branin", "wmbo_ei")
    keep = 12  # in the infill phase: the rows before are given, not replayed
    copy, committed = _cut_copy(task, tmp_path, keep)
    assert run_one(task.problem, METHODS["wmbo_ei"], 0, copy, ParentGuard(None)) == "done"
    resumed = read_history(copy / "history.csv")
    assert len(resumed) == len(committed) == task.problem.budget
    pd.testing.assert_frame_equal(_untimed(resumed.iloc[:keep]), _untimed(committed.iloc[:keep]))
    infill = resumed.iloc[keep:]
    assert (infill["phase"] == "infill").all() and (infill["acquisition"] == "ei").all()
    assert np.isfinite(infill["objective"]).all() and infill["gp_noise"].notna().all()
    assert list(resumed["iteration"]) == list(range(1, len(resumed) + 1))


def test_a_wmbo_washer_run_cut_in_its_initial_design_makes_the_same_design(tmp_path):
    task = _task("washer_5dv", "wmbo_ei")
    n_initial = 1 + task.problem.n_init  # the standard design first, as optimize runs it
    copy, committed = _cut_copy(task, tmp_path, n_initial - 2)
    config = wmbo_config(task.problem, METHODS["wmbo_ei"], 0)
    run_optimization(config, copy, resume=True, progress=False, stop_after=n_initial)
    resumed = read_history(copy / "history.csv")
    assert len(resumed) == n_initial
    pd.testing.assert_frame_equal(
        _untimed(resumed), _untimed(committed.iloc[:n_initial]), check_dtype=False
    )
