"""The replayed states are those of the run ``simulate`` reports, bit for bit."""

import numpy as np
import pytest

from wm_bo.washer.parameters import DEFAULT_PARAMETERS
from wm_bo.washer.replay import replay, sensor_displacement_mm
from wm_bo.washer.simulate import SimulationSettings, simulate


@pytest.mark.parametrize(
    ("design", "duration", "split"),
    [(None, 3.0, False), ({"W": 800.0, "K": 0.65, "C": 0.0}, 4.5, False), (None, 3.0, True)],
    ids=["standard", "soft-undamped", "split-step"],
)
def test_the_replayed_positions_give_simulates_displacements_bit_for_bit(design, duration, split):
    # 4.5 s spans three rollout pieces of COLLISION_CHECK_S, the last one short; the split
    # step's two phases are sampled each at its own step's times.
    extra = {"split_step": True, "coarse_until_s": 1.5} if split else {}
    settings = SimulationSettings(duration=duration, **extra)
    result = simulate(design, DEFAULT_PARAMETERS, settings)
    run = replay(design, DEFAULT_PARAMETERS, settings)
    series = result.timeseries
    assert run.reason == result.reason == ""
    np.testing.assert_array_equal(run.time_s, series["time_s"].to_numpy())
    assert run.qpos.shape == (len(series), run.model.model.nq)
    disp = sensor_displacement_mm(run.model, run.qpos)
    np.testing.assert_array_equal(disp, series[["x_mm", "y_mm", "z_mm"]].to_numpy())
    assert np.abs(disp[:, 0]).max() > 0.1  # the tub moved: the comparison is not of zeros


@pytest.mark.parametrize("stop", [True, False], ids=["stopped", "to-the-end"])
def test_a_run_that_strikes_the_cabinet_ends_where_simulates_series_ends(stop):
    settings = SimulationSettings(duration=4.0, max_lateral_mm=0.05)
    result = simulate(None, DEFAULT_PARAMETERS, settings, stop_at_collision=stop)
    run = replay(None, DEFAULT_PARAMETERS, settings, stop_at_collision=stop)
    assert result.status == "failed"
    assert run.reason == result.reason and run.reason.startswith("collision")
    assert len(run.time_s) == len(result.timeseries)
    full = len(simulate(None, DEFAULT_PARAMETERS, settings, stop_at_collision=False).timeseries)
    assert (len(run.time_s) < full) == stop
    disp = sensor_displacement_mm(run.model, run.qpos)
    np.testing.assert_array_equal(disp[:, 0], result.timeseries["x_mm"].to_numpy())
