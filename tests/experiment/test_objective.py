import math

import numpy as np
import pytest

from wm_bo.design_space import DesignSpace
from wm_bo.evaluators import DaskEvaluator, ProcessEvaluator, SerialEvaluator, make_evaluator
from wm_bo.objective import WasherObjective, evaluate_design
from wm_bo.washer.simulate import SimulationSettings

SHORT = SimulationSettings(duration=2.0)
SPACE = DesignSpace.from_names(["K", "C"])
U = np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.25]])


def test_objective_maps_unit_points_to_designs():
    objective = WasherObjective(SPACE, settings=SHORT)
    designs = objective.designs(U)
    assert designs[0]["K"] == 0.65 and designs[1]["C"] == 1.5
    assert designs[2]["W"] == 1300.0  # not varied: nominal
    values = objective(U)
    assert values.shape == (3,) and np.isfinite(values).all()


def test_process_pool_gives_the_serial_values():
    serial = WasherObjective(SPACE, settings=SHORT, evaluator=SerialEvaluator())(U)
    with ProcessEvaluator(workers=2) as pool:
        parallel = WasherObjective(SPACE, settings=SHORT, evaluator=pool)(U)
    assert np.isfinite(serial).all()  # NaN == NaN here would let failures pass as equal
    np.testing.assert_array_equal(serial, parallel)


def test_failed_run_is_nan_with_reason():
    ev = evaluate_design(
        {"C": 0.0}, settings=SimulationSettings(duration=1.0, max_displacement_mm=1e-3)
    )
    assert ev.status == "failed" and "mm" in ev.reason
    assert math.isnan(ev.objective_mm)


def test_make_evaluator_rejects_unknown_kinds():
    assert isinstance(make_evaluator("serial"), SerialEvaluator)
    with pytest.raises(ValueError, match="allowed: serial, process, dask"):
        make_evaluator("mpi")
    with pytest.raises(ValueError, match="workers"):
        ProcessEvaluator(-1)


def test_dask_is_optional():
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        with pytest.raises(ImportError, match=r"pip install 'wm-bo\[dask\]'"):
            DaskEvaluator()
    else:
        with DaskEvaluator(workers=1) as ev:
            assert list(ev.imap(abs, [-1, 2])) == [1, 2]


def test_window_peaks_cover_the_run_and_their_max_is_the_objective():
    # Sampled at every step, the time series is what the metrics see: each window's peak is
    # the largest |X| of its sixth of the samples, computed here from the series itself.
    from wm_bo.washer.simulate import X_PEAK_WINDOWS, simulate

    settings = SimulationSettings(duration=3.0, output_interval=0.004)
    result = simulate({"W": 900.0}, settings=settings)
    assert result.status == "ok" and result.timeseries is not None
    x = np.abs(result.timeseries["x_mm"].to_numpy())
    assert len(x) == settings.nstep  # one sample per step
    peaks = [result.metrics[f"max_abs_x_mm_window_{k}"] for k in range(X_PEAK_WINDOWS)]
    for k, chunk in enumerate(np.array_split(x, X_PEAK_WINDOWS)):
        assert peaks[k] == chunk.max()
    assert max(peaks) == result.objective_mm  # exactly: every step lies in one window
    assert len(set(peaks)) == X_PEAK_WINDOWS  # the windows differ: a real split
