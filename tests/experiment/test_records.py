"""Typed records of a run folder read and write the files exactly as they are on disk."""

import dataclasses
import json
import math
import re
from pathlib import Path

import pytest
import torch

from wm_bo.bo import EvaluationRecord
from wm_bo.design_space import DV_BY_NAME
from wm_bo.errors import MissingFileError
from wm_bo.experiment.records import (
    BestPoint,
    HistoryRow,
    RecordError,
    RunSummary,
    SimulationSummary,
    StandardPoint,
    best_of,
)
from wm_bo.experiment.runner import history_columns
from wm_bo.experiment.store import CRC_COLUMN, RunStore, json_ready, read_history

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / "results"
# Every committed run summary (case studies, the follow-up, the variants' optimisations).
RUN_SUMMARIES = sorted(
    p for p in RESULTS.glob("**/summary.json") if (p.parent / "history.csv").exists()
)


def _first_seed_of_each_kind(paths):
    """Of runs that differ only in their seed, the first: they share columns and writer."""
    kinds: dict[str, Path] = {}
    for p in paths:
        kinds.setdefault(re.sub(r"seed_?\d+", "seed", str(p.parent)), p)
    return list(kinds.values())


# Writing a history back row by row costs 40 ms (every row is fsync'ed as a run does),
# so the byte-for-byte check takes one seed of each kind of run, not all 600 histories.
HISTORIES = _first_seed_of_each_kind(sorted(RESULTS.glob("**/history.csv")))
CASE1 = RESULTS / "paper" / "case1_5dv_ei"


def _ids(paths):
    return [str(p.parent.relative_to(RESULTS)) for p in paths]


def test_the_committed_results_are_there():
    assert CASE1 / "summary.json" in RUN_SUMMARIES and len(RUN_SUMMARIES) >= 5
    assert (RESULTS / "paper" / "standard" / "summary.json").exists()


@pytest.mark.parametrize("path", RUN_SUMMARIES, ids=_ids(RUN_SUMMARIES))
def test_a_committed_summary_reads_and_writes_back_to_the_same_bytes(path, tmp_path):
    summary = RunSummary.from_json(path)
    raw = json.loads(path.read_text())
    assert summary.extra == {} and summary.best is not None
    # A study's baseline runs simulate no standard design; optimize's runs do.
    assert (summary.standard is None) == (raw["standard"] is None)
    assert json_ready(summary.to_dict()) == json.loads(path.read_text())  # NaN written as null
    summary.write(tmp_path / "summary.json")
    assert (tmp_path / "summary.json").read_bytes() == path.read_bytes()


def test_a_committed_summary_reads_as_typed_fields():
    summary = RunSummary.from_json(CASE1 / "summary.json")
    raw = json.loads((CASE1 / "summary.json").read_text())
    assert summary.name == "case1_5dv_ei" and summary.complete is True
    assert summary.n_evaluations == raw["n_evaluations"] and summary.n_failed == raw["n_failed"]
    best = summary.best
    assert isinstance(best, BestPoint) and best.phase == raw["best"]["phase"]
    assert best.iteration == raw["best"]["iteration"] and isinstance(best.iteration, int)
    assert best.infill_iteration == raw["best"]["infill_iteration"]
    assert best.objective_mm == raw["best"]["objective_mm"]  # the very float
    assert best.design == raw["best"]["design"] and best.metrics == raw["best"]["metrics"]
    assert isinstance(summary.standard, StandardPoint)
    assert summary.dvs == ("W", "K", "A", "MD", "C") and summary.fixed == {}
    assert summary.space.names == summary.dvs
    assert (summary.n_init, summary.n_iter) == (20, 50)
    assert summary.damping_unit is None  # the config left the model's default
    assert summary.wall_time_s == raw["timings"]["wall_time_s"]


def test_the_damping_unit_is_read_from_an_optimize_run_and_from_a_study_run():
    summary = RunSummary.from_json(CASE1 / "summary.json")
    kgf = {"damping_unit": "kgf.s/mm"}
    run = dataclasses.replace(summary, config={**summary.config, "model": kgf})
    assert run.damping_unit == "kgf.s/mm"
    # A study's baseline run: its problem's run config holds the model overrides.
    study = dataclasses.replace(
        summary, config={"dvs": ["W"], "problem": {"washer": {"model": kgf}}, "seed": 0}
    )
    assert study.damping_unit == "kgf.s/mm"
    test_function = dataclasses.replace(summary, config={"dvs": ["x1"], "problem": {"id": "b"}})
    assert test_function.damping_unit is None


def test_the_committed_simulation_summary_reads_and_writes_back(tmp_path):
    path = RESULTS / "paper" / "standard" / "summary.json"
    result = SimulationSummary.from_json(path)
    assert result.status == "ok" and result.objective_mm > 0 and result.extra == {}
    assert result.settings["duration_s"] == 120.0
    result.write(tmp_path / "summary.json")
    assert (tmp_path / "summary.json").read_bytes() == path.read_bytes()


@pytest.mark.parametrize("path", HISTORIES, ids=_ids(HISTORIES))
def test_committed_history_rows_write_back_to_the_same_bytes(path, tmp_path):
    summary = RunSummary.from_json(path.parent / "summary.json")
    rows = HistoryRow.from_frame(read_history(path), summary.dvs)
    assert len(rows) == summary.n_evaluations
    # A washer run's columns follow its design space; a study's test-function run has its own
    # (x1, x2, ...), which its header gives.
    header = path.read_text().split("\n", 1)[0].split(",")
    washer = all(n in DV_BY_NAME for n in summary.dvs)
    columns = history_columns(summary.space) if washer else header
    # Committed before the CRC column existed, or after: written back in its own format.
    crc = header[-1].strip() == CRC_COLUMN
    store = RunStore(tmp_path, columns[:-1] if crc and not washer else columns, crc=crc)
    store.start({})
    for row in rows:
        assert list(row.to_record()) == store.columns
        store.append(row.to_record())
    assert store.history_path.read_bytes() == path.read_bytes()
    assert best_of(rows).iteration == summary.best.iteration


def test_a_history_row_round_trips_bit_exactly(tmp_path):
    names = ("K", "C")
    row = HistoryRow(
        iteration=1,  # a history's rows are checked: a study's run without a standard row
        infill_iteration=1,
        phase="infill",
        design={"K": 0.1 + 0.2, "C": 1 / 3},
        objective_mm=math.nan,  # failed: no objective
        best_so_far_mm=9.3749e-06,
        status="failed",
        reason="diverged, at  t = 3 s",  # written on one line, spaces collapsed
        sim_time_s=1.25,
        unit={"K": 2 / 3, "C": 1e-300},
        acquisition="ei",
        acq_value=-0.0,
        gp_outputscale=1.5,
        gp_noise=1e-6,
        gp_lengthscales={"K": 0.7},  # no C: NaN in the file
    )
    store = RunStore(tmp_path, HistoryRow.columns(names), first=1)
    store.start({})
    store.append(row.to_record())
    (back,) = HistoryRow.from_frame(store.load(), names)
    assert back.design == row.design and back.unit == row.unit
    assert math.isnan(back.objective_mm) and back.best_so_far_mm == row.best_so_far_mm
    assert math.copysign(1.0, back.acq_value) == -1.0
    assert back.reason == "diverged, at t = 3 s"
    assert back.gp_lengthscales["K"] == 0.7 and math.isnan(back.gp_lengthscales["C"])
    assert back.lengthscales is not None and math.isnan(back.lengthscales[1])
    store.append(back.to_record())
    first, second = store.history_path.read_text().splitlines()[1:]
    assert first == second


def test_a_row_without_gp_or_acquisition_columns_takes_the_initial_defaults():
    record = {
        "iteration": 1,
        "infill_iteration": 0,
        "phase": "initial",
        "x1": 0.5,
        "objective_mm": 2.0,
        "best_so_far_mm": 2.0,
        "status": "ok",
        "sim_time_s": 0.0,
        "u_x1": 0.5,
    }
    row = HistoryRow.from_record(record, ["x1"])
    assert row.acquisition == "" and row.reason == "" and row.fit_time_s == 0.0
    assert math.isnan(row.acq_value) and row.lengthscales is None
    assert row.names == ("x1",)


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"phase": "warmup"}, ["phase", "'warmup'", "standard, initial, infill"]),
        ({"iteration": 1.5}, ["iteration", "integer"]),
        ({"objective_mm": "lots"}, ["objective_mm", "number"]),
        ({"u_x1": None}, ["u_x1", "missing"]),
    ],
)
def test_a_bad_history_row_names_its_column(change, words):
    record = {
        "iteration": 1,
        "infill_iteration": 0,
        "phase": "initial",
        "x1": 0.5,
        "objective_mm": 2.0,
        "best_so_far_mm": 2.0,
        "status": "ok",
        "sim_time_s": 0.0,
        "u_x1": 0.5,
        **change,
    }
    record = {k: v for k, v in record.items() if v is not None}
    with pytest.raises(RecordError) as err:
        HistoryRow.from_record(record, ["x1"])
    for word in words:
        assert word in str(err.value), err.value


def test_an_infill_record_fills_the_gp_and_acquisition_columns():
    row = HistoryRow(
        iteration=5,
        infill_iteration=1,
        phase="infill",
        design={"a": 1.0, "b": 2.0},
        objective_mm=3.0,
        best_so_far_mm=3.0,
        status="ok",
        reason="",
        sim_time_s=0.5,
        unit={"a": 0.1, "b": 0.2},
    )
    record = EvaluationRecord(
        index=4,
        iteration=1,
        phase="infill",
        x=torch.tensor([0.1, 0.2], dtype=torch.float64),
        y=3.0,
        best_so_far=3.0,
        acquisition="ei",
        acq_value=0.25,
        lengthscales=(0.3, 0.4),
        outputscale=1.2,
        noise=1e-4,
        fit_time_s=0.01,
        acq_time_s=0.02,
    )
    filled = row.with_infill(record).to_record()
    assert filled["acquisition"] == "ei" and filled["acq_value"] == 0.25
    assert (filled["fit_time_s"], filled["acq_time_s"]) == (0.01, 0.02)
    assert (filled["gp_outputscale"], filled["gp_noise"]) == (1.2, 1e-4)
    assert (filled["gp_lengthscale_a"], filled["gp_lengthscale_b"]) == (0.3, 0.4)
    assert row.to_record()["acquisition"] == ""  # rows are values: the original is unchanged


def _rows(values):
    return [
        HistoryRow(i, 0, "initial", {"x": 0.0}, v, v, "ok", "", 0.0, {"x": 0.0})
        for i, v in enumerate(values)
    ]


def test_best_of_is_the_first_lowest_finite_row():
    assert best_of(_rows([3.0, math.nan, 1.0, 2.0, 1.0])).iteration == 2
    assert best_of(_rows([math.nan, math.nan])) is None
    assert best_of([]) is None


# --- summaries that are not the committed ones ------------------------------------------------


def _study_summary():
    """A study run's summary on a test function: no standard, a config without bo."""
    return {
        "name": "branin_random_seed3",
        "complete": False,
        "seed": 3,
        "n_evaluations": 0,
        "n_failed": 0,
        "best": None,
        "standard": None,
        "config": {"dvs": ["x1", "x2"], "fixed": {}, "problem": {}, "method": {}, "seed": 3},
        "versions": {"python": "3.11.7"},
        "timings": {"wall_time_s": 0.5},
    }


def test_a_summary_without_best_or_standard_round_trips(tmp_path):
    raw = _study_summary()
    summary = RunSummary.from_dict(raw)
    assert summary.best is None and summary.standard is None
    assert summary.dvs == ("x1", "x2") and summary.wall_time_s == 0.5
    with pytest.raises(RecordError, match="bo"):
        _ = summary.n_init  # a study's test-function run has no bo settings
    summary.write(tmp_path / "summary.json")
    assert json.loads((tmp_path / "summary.json").read_text()) == raw
    assert list(json.loads((tmp_path / "summary.json").read_text())) == list(raw)


def test_unknown_keys_are_kept_after_the_known_ones(tmp_path):
    raw = _study_summary()
    raw["best"] = {
        "iteration": 1,
        "infill_iteration": 0,
        "phase": "initial",
        "objective_mm": 0.4,
        "design": {"x1": 0.1, "x2": 0.2},
        "rank": 1,
    }
    raw["notes"] = ["from a newer wm-bo"]
    summary = RunSummary.from_dict(raw)
    assert summary.extra == {"notes": ["from a newer wm-bo"]}
    assert summary.best.extra == {"rank": 1} and summary.best.metrics is None
    summary.write(tmp_path / "summary.json")
    back = json.loads((tmp_path / "summary.json").read_text())
    assert back == raw and list(back) == list(raw) and list(back["best"]) == list(raw["best"])


def test_absent_optional_keys_read_as_none_or_empty():
    raw = _study_summary()
    for key in ("best", "standard", "versions", "timings"):
        raw.pop(key)
    summary = RunSummary.from_dict(raw)
    assert summary.best is None and summary.standard is None
    assert summary.versions == {} and summary.timings == {} and math.isnan(summary.wall_time_s)


def test_a_failed_standard_is_null_on_disk_and_nan_in_memory(tmp_path):
    raw = {**_study_summary(), "standard": {"objective_mm": None}}
    summary = RunSummary.from_dict(raw)
    assert math.isnan(summary.standard.objective_mm)
    assert summary.standard.design is None and summary.standard.metrics is None
    summary.write(tmp_path / "summary.json")
    assert json.loads((tmp_path / "summary.json").read_text())["standard"] == {"objective_mm": None}


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"name": None}, ["name", "missing"]),
        ({"complete": "yes"}, ["complete", "'yes'", "true or false"]),
        ({"seed": 1.0}, ["seed", "integer"]),
        ({"best": {"iteration": 1}}, ["best", "infill_iteration", "missing"]),
        ({"best": [1, 2]}, ["[1, 2]", "table"]),
        ({"timings": {"wall_time_s": "1 s"}}, ["timings.wall_time_s", "number"]),
    ],
)
def test_a_bad_summary_names_the_file_and_key(tmp_path, change, words):
    raw = {**_study_summary(), **change}
    raw = {k: v for k, v in raw.items() if not (k == "name" and v is None)}
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(raw))
    with pytest.raises(RecordError) as err:
        RunSummary.from_json(path)
    message = str(err.value)
    assert str(path) in message and "\n" not in message
    for word in words:
        assert word in message, message


def test_a_missing_or_unreadable_summary(tmp_path):
    with pytest.raises(MissingFileError, match="does not exist"):
        RunSummary.from_json(tmp_path / "summary.json")
    assert RunSummary.is_complete(tmp_path / "summary.json") is False
    (tmp_path / "summary.json").write_text('{"name": ')
    with pytest.raises(RecordError, match="not a readable JSON file"):
        RunSummary.from_json(tmp_path / "summary.json")
    (tmp_path / "summary.json").write_text("[1, 2]")
    with pytest.raises(RecordError, match="table"):
        RunSummary.from_json(tmp_path / "summary.json")


@pytest.mark.parametrize(
    ("study_file", "folder"),
    [
        ("study.toml", "study"),
        ("candidates.toml", "candidates"),
        ("centre_check.toml", "centre_check"),
        ("long_budget.toml", "long_budget"),
        ("best_known.toml", "best_known"),
    ],
)
def test_every_committed_study_run_is_complete_under_the_current_code(study_file, folder):
    # A run counts as done only if its stored settings equal what this code would write for
    # it: a setting added without care would make a resumed study redo every run.
    from wm_bo.experiment.methods import METHODS
    from wm_bo.experiment.study import load_study, run_dir
    from wm_bo.experiment.study_run import is_complete

    study = load_study(REPO / "configs" / "studies" / study_file)
    tasks = study.tasks()
    assert len(tasks) >= 8 and len(tasks) == len(list((RESULTS / folder).glob("runs/*/*/seed_*")))
    for task in tasks:
        where = run_dir(RESULTS / folder, task)
        assert is_complete(where, task.problem, METHODS[task.method], task.seed), task.key
