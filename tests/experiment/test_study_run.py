"""One study run: every method writes an ordinary run folder, resumes exactly, shares the LHS."""

import dataclasses
import shutil

import numpy as np
import pytest
import torch

from wm_bo.experiment.baselines import initial_design
from wm_bo.experiment.methods import METHODS
from wm_bo.experiment.problems import builtin_problem, function_problem
from wm_bo.experiment.runner import history_columns, standard_point
from wm_bo.experiment.store import RunMismatchError, read_history, read_json
from wm_bo.experiment.study_run import is_complete, run_columns, run_one, wmbo_config
from wm_bo.parent_watch import ParentGuard

BRANIN = builtin_problem("branin").with_budget(4, 5)
NO_GUARD = ParentGuard(None)
TIMING = ("sim_time_s", "fit_time_s", "acq_time_s")


def available(ids):
    return [
        pytest.param(m, marks=pytest.mark.skipif(bool(METHODS[m].missing()), reason="no peer"))
        for m in ids
    ]


@pytest.fixture(autouse=True)
def one_thread():
    # As in a study worker: a resumed run replays the first one's floating point exactly.
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def _truncate(run, rows):
    """A run killed after ``rows`` evaluations, the next one cut off mid-line."""
    (run / "summary.json").unlink()
    lines = (run / "history.csv").read_text().splitlines(True)
    (run / "history.csv").write_text("".join(lines[: rows + 1]) + lines[rows + 1][:15])


# Every method that runs on a test function: not those that take a run config's own settings.
ON_FUNCTIONS = [m for m in METHODS if not METHODS[m].own_settings]


@pytest.mark.parametrize("method", available(ON_FUNCTIONS))
def test_each_method_resumes_to_the_uninterrupted_history(tmp_path, method):
    full = tmp_path / "full"
    assert run_one(BRANIN, METHODS[method], 3, full, NO_GUARD) == "done"
    h = read_history(full / "history.csv")
    assert list(h.columns)[:5] == ["iteration", "infill_iteration", "phase", "x1", "x2"]
    assert len(h) == BRANIN.budget and (h["status"] == "ok").all()
    assert list(h["iteration"]) == list(range(1, BRANIN.budget + 1))
    # A test function's values have no unit: its columns and key carry none.
    assert "objective_mm" not in h and "best_so_far_mm" not in h
    assert (np.diff(h["best_so_far"]) <= 0).all()
    assert h["best_so_far"].iloc[-1] == h["objective"].min()
    summary = read_json(full / "summary.json")
    assert summary["complete"] and summary["best"]["objective"] == h["objective"].min()
    assert "objective_mm" not in summary["best"] and "unit" not in summary["config"]
    resumed = tmp_path / "resumed"
    shutil.copytree(full, resumed)
    _truncate(resumed, 6)
    assert run_one(BRANIN, METHODS[method], 3, resumed, NO_GUARD) == "done"
    r = read_history(resumed / "history.csv")
    cols = [c for c in h.columns if c not in TIMING]
    assert r[cols].equals(h[cols])
    assert run_one(BRANIN, METHODS[method], 3, resumed, NO_GUARD) == "reused"


@pytest.mark.parametrize("method", available(["wmbo_ei", "botorch_qlognei", "optuna_gp"]))
def test_methods_with_a_starting_design_start_from_the_seeds_lhs(tmp_path, method):
    run_one(BRANIN, METHODS[method], 5, tmp_path, NO_GUARD)
    h = read_history(tmp_path / "history.csv")
    initial = h.loc[h["phase"] == "initial", ["u_x1", "u_x2"]].to_numpy()
    assert np.array_equal(initial, initial_design(BRANIN.n_init, 2, 5))
    assert not np.array_equal(initial, initial_design(BRANIN.n_init, 2, 6))


def test_the_centred_method_starts_at_the_box_centre_then_the_seeds_lhs(tmp_path):
    method = METHODS["wmbo_lb_centre_wins"]
    run_one(BRANIN, method, 5, tmp_path, NO_GUARD)
    h = read_history(tmp_path / "history.csv")
    initial = h.loc[h["phase"] == "initial", ["u_x1", "u_x2"]].to_numpy()
    lhs = initial_design(BRANIN.n_init, 2, 5)
    assert np.array_equal(initial[0], [0.5, 0.5]) and np.array_equal(initial[1:], lhs[1:])
    assert h.loc[0, ["x1", "x2"]].tolist() == [2.5, 7.5]  # Branin's box [-5, 10] x [0, 15]
    assert method.fingerprint()["settings"]["initial_design"] == "centre"
    assert method.fingerprint()["settings"]["gp"] == {"winsorize": True}
    assert "initial_design" not in METHODS["wmbo_lb"].fingerprint()["settings"]
    # On a washer problem too: the standard design, then the centre and the LHS's rest.
    washer = builtin_problem("washer_5dv").with_budget(2, 2).with_duration(1.0)
    assert wmbo_config(washer, method, 0).bo.initial_design == "centre"


def test_the_centred_trust_region_method_starts_at_the_centre_then_its_small_lhs(tmp_path):
    method = METHODS["wmbo_logei_tr_centre_wins"]
    run_one(BRANIN, method, 5, tmp_path, NO_GUARD)
    h = read_history(tmp_path / "history.csv")
    initial = h.loc[h["phase"] == "initial", ["u_x1", "u_x2"]].to_numpy()
    small = initial_design(5, 2, 5)  # max(5, d + 1) points, not the problem's 4
    assert np.array_equal(initial[0], [0.5, 0.5]) and np.array_equal(initial[1:], small[1:])
    assert len(h) == BRANIN.budget
    fingerprint = method.fingerprint()
    assert fingerprint["settings"]["trust_region"] is True and fingerprint["small_init"] is True
    assert fingerprint["settings"]["initial_design"] == "centre"
    assert fingerprint["settings"]["gp"] == {"winsorize": True}


def test_wmbo_on_the_washer_is_an_optimize_run(tmp_path):
    problem = builtin_problem("washer_5dv").with_budget(3, 1).with_duration(3.0)
    run_one(problem, METHODS["wmbo_lb"], 1, tmp_path, NO_GUARD)
    h = read_history(tmp_path / "history.csv")
    summary = read_json(tmp_path / "summary.json")
    assert summary["config"]["bo"]["acquisition"] == "lb"
    assert summary["config"]["bo"]["acquisition_options"] == {"A": 2.0}
    assert summary["seed"] == 1 and summary["config"]["simulation"]["duration"] == 3.0
    assert list(h["phase"]) == ["standard", "initial", "initial", "initial", "infill"]
    assert {"objective_mm", "best_so_far_mm"} <= set(h.columns)
    assert summary["best"]["objective_mm"] == h["objective_mm"].min()
    space = problem.config.space
    u0 = h.loc[0, [f"u_{n}" for n in space.names]].to_numpy(dtype=float)
    assert np.allclose(u0, standard_point(space))
    initial = h.loc[h["phase"] == "initial", [f"u_{n}" for n in space.names]].to_numpy()
    assert np.array_equal(initial, initial_design(3, 5, 1))  # the LHS every method shares


def test_a_small_init_method_keeps_the_budget_and_draws_its_own_lhs(tmp_path):
    method = METHODS["wmbo_logei_small"]
    run_one(BRANIN, method, 2, tmp_path, NO_GUARD)
    h = read_history(tmp_path / "history.csv")
    assert len(h) == BRANIN.budget == 9
    initial = h.loc[h["phase"] == "initial", ["u_x1", "u_x2"]].to_numpy()
    assert np.array_equal(initial, initial_design(5, 2, 2))  # max(5, d + 1), not BRANIN's 4
    assert (h["phase"] == "infill").sum() == 4
    washer = wmbo_config(builtin_problem("washer_9dv"), method, 0)
    assert (washer.bo.n_init, washer.bo.n_iter, washer.bo.acquisition) == (10, 110, "logei")
    five = wmbo_config(builtin_problem("washer_5dv"), method, 0)
    assert (five.bo.n_init, five.bo.n_iter) == (6, 64)
    paper = wmbo_config(builtin_problem("washer_9dv"), METHODS["wmbo_logei"], 0)
    assert (paper.bo.n_init, paper.bo.n_iter) == (50, 70)
    double = METHODS["wmbo_logei_tr_2lhs"]
    twice = wmbo_config(builtin_problem("washer_9dv"), double, 0)
    assert (twice.bo.n_init, twice.bo.n_iter, twice.bo.trust_region) == (20, 100, True)
    # A standard design that trains the GP is one of the budget's evaluations.
    problem = builtin_problem("washer_5dv")
    config = dataclasses.replace(problem.config, include_standard=True)
    with_standard = dataclasses.replace(problem, config=config)
    own = wmbo_config(with_standard, METHODS["wmbo_ei"], 0)
    assert 1 + own.bo.n_init + own.bo.n_iter == problem.budget == 70
    # The factor is part of the run's fingerprint, and absent where it is 1 (older runs).
    assert double.fingerprint()["small_init_factor"] == 2
    assert "small_init_factor" not in METHODS["wmbo_logei_tr"].fingerprint()


def test_a_baseline_on_the_washer_writes_the_same_columns(tmp_path):
    problem = builtin_problem("washer_5dv").with_budget(2, 2).with_duration(3.0)
    run_one(problem, METHODS["random"], 0, tmp_path, NO_GUARD)
    h = read_history(tmp_path / "history.csv")
    assert list(h.columns) == history_columns(problem.config.space)
    assert {"objective_mm", "best_so_far_mm"} <= set(h.columns)  # the washer's are in mm
    assert len(h) == 4 and (h["sim_time_s"] > 0).all()
    summary = read_json(tmp_path / "summary.json")
    assert summary["best"]["objective_mm"] == h["objective_mm"].min()
    assert set(summary["best"]["design"]) == {"W", "K", "A", "MD", "C", "FA", "RA", "DFR", "DRR"}


@pytest.mark.parametrize(
    ("unit", "objective", "note"),
    [("N", "objective_N", None), ("N·m", "objective", "N·m"), ("", "objective", None)],
)
def test_a_function_of_ones_own_names_its_columns_for_its_unit(tmp_path, unit, objective, note):
    problem = function_problem("mine", "botorch.test_functions:Branin", 4, 3, unit=unit)
    best_so_far = objective.replace("objective", "best_so_far")
    run_one(problem, METHODS["random"], 0, tmp_path / "full", NO_GUARD)
    h = read_history(tmp_path / "full" / "history.csv")
    assert list(h.columns) == run_columns(problem)
    assert list(h.columns)[5:7] == [objective, best_so_far] and "objective_mm" not in h
    summary = read_json(tmp_path / "full" / "summary.json")
    assert summary["best"][objective] == h[objective].min()
    assert summary["config"].get("unit") == note  # a unit the names cannot carry
    # A cut-off run resumes under the same names.
    shutil.copytree(tmp_path / "full", tmp_path / "cut")
    _truncate(tmp_path / "cut", 3)
    assert run_one(problem, METHODS["random"], 0, tmp_path / "cut", NO_GUARD) == "done"
    cols = [c for c in h.columns if c not in TIMING]
    assert read_history(tmp_path / "cut" / "history.csv")[cols].equals(h[cols])


def _in_mm(run):
    """The run folder as wm-bo wrote it when every problem's objective was in mm."""
    history = run / "history.csv"
    text = history.read_text()
    header, rest = text.split("\n", 1)
    header = header.replace(",objective,best_so_far,", ",objective_mm,best_so_far_mm,")
    history.write_text(f"{header}\n{rest}")
    if (run / "summary.json").exists():
        summary = (run / "summary.json").read_text()
        (run / "summary.json").write_text(summary.replace('"objective": ', '"objective_mm": '))


def test_a_test_function_run_written_in_mm_is_reused_or_resumed_under_the_new_names(tmp_path):
    full = tmp_path / "full"
    run_one(BRANIN, METHODS["random"], 0, full, NO_GUARD)
    h = read_history(full / "history.csv")
    for name, cut in (("reused", None), ("done", 4)):
        old = tmp_path / name
        shutil.copytree(full, old)
        if cut is not None:
            _truncate(old, cut)
        _in_mm(old)
        files = {p.name: p.read_bytes() for p in old.iterdir()}
        assert "objective_mm" in read_history(old / "history.csv")
        # The study's look at it writes nothing (a run of a killed study may still append
        # to it): the run, under the folder's lock, renames and then reuses or resumes it.
        assert not is_complete(old, BRANIN, METHODS["random"], 0)
        assert {p.name: p.read_bytes() for p in old.iterdir()} == files
        assert run_one(BRANIN, METHODS["random"], 0, old, NO_GUARD) == name
        again = read_history(old / "history.csv")
        cols = [c for c in h.columns if c not in TIMING]
        assert list(again.columns) == list(h.columns) and again[cols].equals(h[cols])
        assert read_json(old / "summary.json")["best"]["objective"] == h["objective"].min()


def test_a_folder_of_another_run_is_refused(tmp_path):
    run_one(BRANIN, METHODS["random"], 0, tmp_path, NO_GUARD)
    with pytest.raises(RunMismatchError, match="other settings"):
        run_one(BRANIN, METHODS["random"], 1, tmp_path, NO_GUARD)
    with pytest.raises(RunMismatchError, match="other settings"):
        run_one(BRANIN.with_budget(4, 6), METHODS["random"], 0, tmp_path, NO_GUARD)


def test_shifted_functions_move_the_optimum_off_the_centre():
    # Ax's first point is the box centre: Ackley's optimum, but not the shifted Ackley's.
    for name, at_centre in (("ackley5", True), ("ackley5s", False), ("levy9s", False)):
        p = builtin_problem(name)
        value = next(iter(p.objective()(np.full((1, p.dim), 0.5)))).objective_mm
        assert (value - p.optimum < 1e-9) == at_centre, name
        assert p.optimum == 0.0


def test_the_recommended_config_is_the_studys_trust_region_method():
    # `wm-bo optimize configs/recommended_9dv.toml` is the study's wmbo_logei_tr_2lhs run of
    # seed 0 on washer_9dv, setting for setting (so results/study/ is the evidence for it).
    from pathlib import Path

    from wm_bo.experiment.config import load_config

    path = Path(__file__).parents[2] / "configs" / "recommended_9dv.toml"
    config = load_config(path)
    study = wmbo_config(builtin_problem("washer_9dv"), METHODS["wmbo_logei_tr_2lhs"], 0)
    assert config.result_fields() == study.result_fields()
    assert config.bo.trust_region and (config.bo.n_init, config.bo.n_iter) == (20, 100)


def test_plain_botorch_goes_on_while_every_evaluation_so_far_failed():
    from wm_bo.experiment.baselines import BudgetExhausted, run_botorch_qlognei

    class FailingFirst:
        """An evaluate whose first 5 points fail (NaN), then a bowl; budget 8."""

        budget = 8

        def __init__(self):
            self.points = []

        def __call__(self, U, phase):
            if len(self.points) >= self.budget:
                raise BudgetExhausted
            U = U[: self.budget - len(self.points)]
            self.points.extend(U)
            n = len(self.points)
            values = ((U - 0.3) ** 2).sum(-1)
            return np.where(np.arange(n - len(U), n) < 5, np.nan, values)

    evaluate = FailingFirst()
    with pytest.raises(BudgetExhausted):
        run_botorch_qlognei(evaluate, 2, 4, seed=0)
    assert len(evaluate.points) == 8  # the whole budget, not a crash at the first GP
    again = FailingFirst()
    with pytest.raises(BudgetExhausted):
        run_botorch_qlognei(again, 2, 4, seed=0)
    np.testing.assert_array_equal(np.array(again.points), np.array(evaluate.points))  # seeded


def test_peers_are_told_a_failure_as_the_worst_value_seen():
    from wm_bo.experiment.baselines import _Worst

    worst = _Worst()
    assert np.isnan(worst(np.nan))  # before any success: a failed trial
    assert worst(3.0) == 3.0 and worst(1.0) == 1.0
    assert worst(np.nan) == 3.0 and worst(5.0) == 5.0 and worst(np.nan) == 5.0
