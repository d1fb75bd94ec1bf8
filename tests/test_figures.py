"""The run figures draw what the history holds: every sample, the best so far, the point that
found the best, on the histories a user meets (a study's baselines without a standard row, an
initial design alone, a run whose every evaluation failed, a failed standard)."""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.figure import Figure

import wm_bo.figures as figures
from wm_bo.design_space import DV_BY_NAME, DesignSpace

REPO = Path(__file__).resolve().parents[1]


def history(phases, values, names=("W", "K")):
    """A ``history.csv`` frame: one row per phase, with its objective (NaN: failed)."""
    values = np.asarray(values, dtype=float)
    infill = np.cumsum([p == "infill" for p in phases]) * [p == "infill" for p in phases]
    start = 0 if phases[0] == "standard" else 1
    rng = np.random.default_rng(0)
    frame = pd.DataFrame(
        {
            "iteration": np.arange(start, start + len(phases)),
            "infill_iteration": infill,
            "phase": phases,
            "objective_mm": values,
            "best_so_far_mm": np.fmin.accumulate(values),
        }
    )
    for name in names:
        dv = DV_BY_NAME[name]
        frame[name] = rng.uniform(dv.lower, dv.upper, len(phases))
    return frame


@pytest.fixture
def drawn(monkeypatch):
    """The figures each plot function saved, kept instead of written only as PNG."""
    saved = []
    real = figures.save_figure

    def keep(fig: Figure, path, title=""):
        saved.append(fig)
        return real(fig, path, title)

    monkeypatch.setattr(figures, "save_figure", keep)
    return saved


def lines(fig):
    ax = fig.axes[0]
    return {line.get_label(): line for line in ax.get_lines()}


def test_a_baseline_without_a_standard_row_shows_every_sample(drawn, tmp_path):
    h = history(["infill"] * 5, [5.0, 3.0, 4.0, 2.0, 2.5])
    figures.plot_convergence({"random": h}, tmp_path / "c.png")
    got = lines(drawn[0])
    np.testing.assert_array_equal(got["sample"].get_xdata(), [1, 2, 3, 4, 5])
    (marker,) = [k for k in got if k.startswith("2.0000 mm")]
    assert marker == "2.0000 mm at iteration 4"
    assert drawn[0].axes[0].get_xlabel() == "evaluation"


def test_the_marker_names_an_initial_point_and_an_exact_iteration(drawn, tmp_path):
    phases = ["standard", "initial", "initial", "infill", "infill"]
    found_in_lhs = history(phases, [6.0, 5.0, 2.0, 3.0, 2.5])
    # Within np.isclose's 1e-5 of the best, one iteration earlier: not the best.
    near_tie = history(phases, [6.0, 5.0, 4.0, 2.889657, 2.889637])
    figures.plot_convergence({"a": found_in_lhs, "b": near_tie}, tmp_path / "c.png")
    labels = [[ln.get_label() for ln in ax.get_lines()] for ax in drawn[0].axes]
    assert "2.0000 mm at initial point (evaluation 2)" in labels[0]
    assert "2.8896 mm at iteration 2 (evaluation 4)" in labels[1]
    assert drawn[0].axes[0].get_xlabel() == "evaluation (0 = standard)"


def test_the_best_so_far_falls_at_the_lhs_point_that_was_lower_in_a_shaded_lhs_span(
    drawn, tmp_path
):
    # The standard at 6, an LHS point at 2 (evaluation 2), infills above it.
    h = history(
        ["standard", "initial", "initial", "initial", "infill", "infill"], [6, 5, 2, 4, 3, 2.5]
    )
    figures.plot_convergence({"run": h}, tmp_path / "c.png")
    got = lines(drawn[0])
    step = got["best so far"]
    np.testing.assert_array_equal(step.get_xdata(), [0, 1, 2, 3, 4, 5])
    np.testing.assert_array_equal(step.get_ydata(), [6, 5, 2, 2, 2, 2])
    np.testing.assert_array_equal(got["sample"].get_xdata(), [1, 2, 3, 4, 5])
    marker = got["2.0000 mm at initial point (evaluation 2)"]
    assert (marker.get_xdata()[0], marker.get_ydata()[0]) == (2, 2.0)
    (span,) = [p for p in drawn[0].axes[0].patches if p.get_label() == "initial design"]
    assert (span.get_x(), span.get_x() + span.get_width()) == (0.5, 3.5)  # evaluations 1-3
    legend = [t.get_text() for t in drawn[0].axes[0].get_legend().get_texts()]
    assert "initial design" in legend


def test_a_test_functions_convergence_names_its_values_f_without_a_unit(drawn, tmp_path):
    h = history(["initial", "initial", "infill"], [3.0, 1.5, 2.0], names=())
    figures.plot_convergence({"branin": h}, tmp_path / "c.png", objective="f(x)", unit="")
    assert drawn[0].axes[0].get_ylabel() == "f(x)"
    assert "1.5000 at initial point (evaluation 2)" in lines(drawn[0])


def test_a_run_with_no_success_and_an_initial_design_alone_are_drawn(drawn, tmp_path):
    failed = history(["standard", "initial", "infill"], [np.nan] * 3)
    lhs = history(["initial"] * 4, [3.0, 1.0, 2.0, 4.0])
    figures.plot_convergence({"failed": failed, "lhs": lhs}, tmp_path / "c.png")
    ax_failed, ax_lhs = drawn[0].axes
    assert "no successful evaluation" in [t.get_text() for t in ax_failed.texts]
    assert "best so far" not in [ln.get_label() for ln in ax_failed.get_lines()]
    assert ax_lhs.get_xlabel() == "evaluation"
    step = {ln.get_label(): ln for ln in ax_lhs.get_lines()}["best so far"]
    np.testing.assert_array_equal(step.get_ydata(), [3.0, 1.0, 1.0, 1.0])
    figures.plot_dv_traces(lhs, DesignSpace.from_names(["W", "K"]), tmp_path / "d.png")
    assert drawn[1].axes[0].get_xlabel() == "evaluation"
    np.testing.assert_array_equal(drawn[1].axes[0].get_lines()[0].get_xdata(), [1, 2, 3, 4])


def test_a_run_stopped_in_its_initial_design_shows_its_samples_by_evaluation(drawn, tmp_path):
    h = history(["standard", "initial", "initial"], [6.0, 5.0, 2.0])
    figures.plot_convergence({"killed": h}, tmp_path / "c.png")
    got = lines(drawn[0])
    np.testing.assert_array_equal(got["sample"].get_xdata(), [1, 2])
    np.testing.assert_array_equal(got["best so far"].get_ydata(), [6.0, 5.0, 2.0])
    marker = got["2.0000 mm at initial point (evaluation 2)"]
    assert (marker.get_xdata()[0], marker.get_ydata()[0]) == (2, 2.0)
    assert drawn[0].axes[0].get_xlabel() == "evaluation (0 = standard)"


def test_dv_traces_show_no_best_design_before_a_success_and_the_damping_unit(drawn, tmp_path):
    h = history(["standard", "initial", "infill", "infill"], [np.nan, 4.0, 3.0, 5.0], ("W", "C"))
    space = DesignSpace.from_names(["W", "C"])
    figures.plot_dv_traces(h, space, tmp_path / "d.png", damping_unit="kgf.s/mm")
    w_axis, c_axis = drawn[0].axes[:2]
    best = {ln.get_label(): ln for ln in w_axis.get_lines()}["best design"].get_ydata()
    assert np.isnan(best[0])  # the failed standard is no best design
    np.testing.assert_array_equal(best[1:], [h["W"].iloc[2], h["W"].iloc[2]])
    assert c_axis.get_ylabel() == "C (kgf.s/mm)"
    figures.plot_dv_traces(h, space, tmp_path / "e.png")
    assert drawn[1].axes[1].get_ylabel() == "C (N.s/mm)"


def texts(fig):
    """Every text of a figure: its titles, its axes' titles and labels, its free texts."""
    out = [t.get_text() for t in fig.texts]
    if fig._suptitle is not None:
        out.append(fig._suptitle.get_text())
    for ax in fig.axes:
        out += [ax.get_title(), ax.get_xlabel(), ax.get_ylabel()]
    return out


def test_response_prints_the_summarys_maxima_the_spin_speed_and_the_design(drawn, tmp_path):
    from wm_bo.experiment.records import SimulationSummary
    from wm_bo.experiment.run_figures import figures_for_dir
    from wm_bo.experiment.single import simulate_to_dir
    from wm_bo.washer.simulate import SimulationSettings

    simulate_to_dir({"K": 0.8, "C": 1.0}, tmp_path, settings=SimulationSettings(duration=3.0))
    summary = SimulationSummary.from_json(tmp_path / "summary.json")
    series = pd.read_csv(tmp_path / "timeseries.csv")
    # The series keeps every other step: its own peak is not the objective's.
    assert np.abs(series["x_mm"]).max() != summary.objective_mm
    figures_for_dir(tmp_path)
    (fig,) = drawn
    text = texts(fig)
    objective = f"{summary.objective_mm:.4f} mm"
    assert f"Response: max |X| = {objective}" in text
    assert any(t.endswith(f"max |X| = {objective}") for t in (ax.get_title() for ax in fig.axes))
    for c in "yz":
        peak = f"max |{c.upper()}| = {summary.metrics[f'max_abs_{c}_mm']:.4f} mm"
        assert any(peak in t for t in text), (peak, text)
    assert not any(t.startswith("ok") for t in text)
    speed = fig.axes[0]
    assert speed.get_ylabel() == "drum speed (rpm)"
    np.testing.assert_array_equal(speed.get_lines()[0].get_ydata(), series["speed_rpm"])
    assert any("K = 0.8 kgf/mm" in t and "C = 1 " in t for t in text), text


def test_a_failed_sweep_point_is_an_x_on_the_level_axis_named_with_its_reason(drawn, tmp_path):
    # The paper's committed sweep: C = 0 collides.
    sweep = pd.read_csv(REPO / "results" / "paper" / "sweep" / "sweep.csv")
    (failed,) = sweep[sweep["status"] == "failed"].itertuples()
    assert (failed.dv, failed.level) == ("C", 0.0) and failed.reason.startswith("collision:")
    sweep.loc[sweep["dv"] == "K", ["objective_mm", "status", "reason"]] = [np.nan, "failed", ""]
    figures.plot_sweep(sweep, tmp_path / "s.png")
    got = lines(drawn[0])
    c_mark = got["C = level 0: failed (collision)"]
    assert c_mark.get_marker() == "x"
    np.testing.assert_array_equal(c_mark.get_xdata(), [0.0])
    assert c_mark.get_color() == got["C"].get_color()
    k_mark = got["K = level 0, 0.25, 0.5, 0.75, 1: failed (no reason recorded)"]
    assert len(k_mark.get_xdata()) == 5
    legend = [t.get_text() for t in drawn[0].axes[0].get_legend().get_texts()]
    assert "C = level 0: failed (collision)" in legend
    assert figures.failure_kind("timeout: 60 s") == "timeout"
