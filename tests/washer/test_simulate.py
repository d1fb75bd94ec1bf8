"""``simulate``'s failure detection and metrics, against independent numpy recomputations.

Every run is a real (short) MuJoCo simulation; the references are computed here from the
returned time series or from the rollout's own sensor data, never read back from ``metrics``.
"""

import dataclasses
import math

import mujoco
import numpy as np
import pytest

from wm_bo.design_space import make_design
from wm_bo.washer.geometry import DAMPER_NAMES, SPRING_NAMES
from wm_bo.washer.model import SolverSettings, build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS as P
from wm_bo.washer.simulate import (
    SimulationSettings,
    control_sequence,
    element_forces,
    run_rollout,
    simulate,
)

# An undamped design spun to the top speed: it moves far enough in 3 s to trip a tightened
# threshold, and with C = 0 a coarse explicit Euler step makes it blow up.
DESIGN = {"W": 1700.0, "C": 0.0}


@pytest.mark.parametrize(
    ("settings", "prefix"),
    [
        # The sensor moves by ~2 mm laterally in 3 s: far beyond a 1 um gap, while every other
        # threshold is at its default and is not reached (the control run below is "ok").
        (SimulationSettings(duration=3.0, max_lateral_mm=1e-3), "collision: lateral"),
        # The servo tracks its target to ~0.2 %, never to 1e-9.
        (SimulationSettings(duration=3.0, speed_tolerance=1e-9), "servo:"),
        # Explicit Euler at 10 ms on an undamped model: MuJoCo flags a bad acceleration.
        (
            SimulationSettings(duration=20.0, solver=SolverSettings(0.01, "euler")),
            "diverged:",
        ),
    ],
    ids=["lateral", "servo", "diverged"],
)
def test_each_failure_branch_fails_the_run_with_its_reason(settings, prefix):
    result = simulate(DESIGN, settings=settings)
    assert result.status == "failed"
    assert result.reason.startswith(prefix), result.reason
    assert math.isnan(result.objective_mm)
    assert result.metrics == {}
    assert result.to_dict()["objective_mm"] is None


def test_the_same_run_with_default_thresholds_is_ok():
    # The control for the failures above: the same design and duration pass, so each failure
    # there is the tightened threshold's doing.
    result = simulate(DESIGN, settings=SimulationSettings(duration=3.0))
    assert result.status == "ok" and result.reason == ""
    assert result.objective_mm == result.metrics["max_abs_x_mm"] > 0.0


def _norms(v):
    return np.linalg.norm(v, axis=1)


def test_metrics_match_a_numpy_recomputation_from_the_run():
    # Damped (nominal C), so the floor forces carry the dampers' viscous part as well.
    design = make_design({"W": 1700.0})
    solver = SolverSettings()
    # Sampled at every step, the time series holds everything the displacement metrics see.
    settings = SimulationSettings(duration=4.0, solver=solver, output_interval=solver.timestep)
    result = simulate(design, settings=settings)
    assert result.status == "ok" and result.timeseries is not None
    m = result.metrics
    ts = result.timeseries
    assert len(ts) == settings.nstep  # one sample per step
    disp = ts[["x_mm", "y_mm", "z_mm"]].to_numpy()
    x = disp[:, 0]

    # The same floats as the library's, reduced in another order (np.linalg.norm against an
    # einsum): agreement to round-off, 1e-12 relative.
    tol = {"rtol": 1e-12, "atol": 0.0}
    np.testing.assert_allclose(m["max_abs_x_mm"], np.abs(x).max(), **tol)
    np.testing.assert_allclose(m["max_abs_y_mm"], np.abs(disp[:, 1]).max(), **tol)
    np.testing.assert_allclose(m["max_abs_z_mm"], np.abs(disp[:, 2]).max(), **tol)
    np.testing.assert_allclose(m["max_abs_disp_mm"], _norms(disp).max(), **tol)
    assert m["time_of_max_x_s"] == ts["time_s"].to_numpy()[np.argmax(np.abs(x))]
    tail = x[int(0.9 * len(x)) :]  # the last 10 % of the run
    np.testing.assert_allclose(m["steady_x_amplitude_mm"], np.ptp(tail) / 2.0, **tol)
    # The checks above only bite if the quantities they tell apart differ: Y against Z, the
    # largest displacement against the smallest (0 at the start pose).
    assert abs(m["max_abs_y_mm"] - m["max_abs_z_mm"]) > 0.1 * m["max_abs_z_mm"]
    assert _norms(disp).min() < 0.5 * m["max_abs_disp_mm"]

    # Forces: the same rollout again (MuJoCo is deterministic), through element_forces, which
    # tests/washer/test_physics.py checks against MuJoCo's own passive forces.
    wm = build_model(design, P, solver)
    sensordata, _ = run_rollout(wm, control_sequence(design, P, settings))
    forces = element_forces(wm, sensordata)
    # Sums of a few forces (1 N for a damper to 300 N for a spring) from the same sensor data:
    # 1e-9 relative is far above their round-off, far below any change of what is summed.
    ftol = {"rtol": 1e-9, "atol": 0.0}
    for name in [*(f"spring_{n}" for n in SPRING_NAMES), *(f"damper_{n}" for n in DAMPER_NAMES)]:
        np.testing.assert_allclose(m[f"peak_{name}_force_N"], _norms(forces[name]).max(), **ftol)
    cabinet = forces[f"spring_{SPRING_NAMES[0]}"] + forces[f"spring_{SPRING_NAMES[1]}"]
    assert len(SPRING_NAMES) == 2 and len(DAMPER_NAMES) == 4
    dynamic = cabinet - cabinet[0]  # the static part, the machine's weight, taken off
    np.testing.assert_allclose(m["peak_cabinet_dynamic_force_N"], _norms(dynamic).max(), **ftol)
    floor = sum(forces[f"damper_{n}"] for n in DAMPER_NAMES)
    np.testing.assert_allclose(m["peak_floor_force_N"], _norms(floor).max(), **ftol)
    # Again the checks need what they separate to differ: the weight dwarfs the dynamic load,
    # and the floor force is not constant.
    assert _norms(cabinet).max() > 2.0 * m["peak_cabinet_dynamic_force_N"]
    assert _norms(floor).min() < 0.5 * m["peak_floor_force_N"]


@pytest.mark.parametrize("duration", [0.05, 0.3])
def test_a_run_shorter_than_the_servos_lag_is_not_a_servo_failure(duration):
    # The shortest runs the CLI allows end at 0.4-2.8 rpm, where the servo's fixed lag is
    # 2-13 % of the speed (it failed the 2 % check); against the 10 rpm floor it is < 1 %.
    result = simulate(None, settings=SimulationSettings(duration=duration), timeseries=False)
    assert result.status == "ok", result.reason
    # The check still runs on such a run: the lag is not zero, so a 1e-9 tolerance fails it.
    strict = SimulationSettings(duration=duration, speed_tolerance=1e-9)
    assert simulate(None, settings=strict, timeseries=False).reason.startswith("servo:")


def test_skipping_the_constraint_stage_without_friction_changes_no_step():
    """Without damper friction the model has no constraint: its steps skip MuJoCo's constraint
    stage, and a rollout with the stage run anyway is the same bit for bit; with friction the
    stage stays on (friction is a constraint) and does act."""
    flag = int(mujoco.mjtDisableBit.mjDSBL_CONSTRAINT)
    design = make_design({"W": 1700.0})
    settings = SimulationSettings(duration=2.0)
    control = control_sequence(design, P, settings)
    wm = build_model(design, P, settings.solver)
    assert wm.model.opt.disableflags & flag
    assert 'constraint="disable"' in wm.mjcf  # the exported model is the one simulated
    skipped, _ = run_rollout(wm, control)
    wm.model.opt.disableflags &= ~flag
    kept, data = run_rollout(wm, control)
    assert data.nefc == 0  # nothing for the stage to solve
    np.testing.assert_array_equal(skipped, kept)

    rubbing = dataclasses.replace(P, damper_friction_n=100.0)
    wf = build_model(design, rubbing, settings.solver)
    assert not wf.model.opt.disableflags & flag
    with_friction, data = run_rollout(wf, control_sequence(design, rubbing, settings))
    assert data.nefc == len(DAMPER_NAMES)  # one friction row per damper
    assert np.abs(with_friction - kept).max() > 1e-6
