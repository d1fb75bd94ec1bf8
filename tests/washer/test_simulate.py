"""``simulate``'s failure detection and metrics, against independent numpy recomputations.

Every run is a real (short) MuJoCo simulation; the references are computed here from the
returned time series or from the rollout's own sensor data, never read back from ``metrics``.
"""

import dataclasses
import json
import math
import time

import mujoco
import numpy as np
import pandas as pd
import pytest
from mujoco import rollout

from wm_bo.design_space import make_design
from wm_bo.evaluators import ProcessEvaluator
from wm_bo.washer.geometry import DAMPER_NAMES, SPRING_NAMES
from wm_bo.washer.model import STATE_SPEC, SolverSettings, build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS as P
from wm_bo.washer.runtime import configure_mujoco
from wm_bo.washer.simulate import (
    COLLISION_CHECK_S,
    SimulationSettings,
    _run,
    control_sequence,
    element_forces,
    run_rollout,
    simulate,
    stage_timers,
)
from wm_bo.washer.spin import RPM_TO_RAD_S, speed_rpm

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


def test_mujoco_stage_timers_are_off_and_a_callback_would_turn_them_on():
    # What the model module's import leaves: MuJoCo counts its stages but times none.
    seconds, calls = stage_timers()
    assert seconds == 0.0 and calls > 0
    # The control: with a clock installed the same run times its stages, so the check above
    # tells "off" from "on".
    mujoco.set_mjcb_time(time.perf_counter)
    try:
        assert stage_timers()[0] > 0.0
    finally:
        # set_mjcb_time(None) puts the bindings' own clock back, which configure_mujoco
        # clears again.
        mujoco.set_mjcb_time(None)
        configure_mujoco()
    assert stage_timers()[0] == 0.0


def test_a_pool_worker_simulates_with_the_stage_timers_off():
    with ProcessEvaluator(workers=1) as pool:
        [(seconds, calls)] = list(pool.imap(stage_timers, [0.04]))
    assert seconds == 0.0 and calls > 0


def _collides_late():
    """Soft springs and little damping: the tub strikes the cabinet's side at about 26 s."""
    return make_design({"C": 0.1, "K": 0.65})


def test_stopping_at_a_collision_keeps_its_reason_and_changes_no_other_run():
    settings = SimulationSettings(duration=30.0)
    # A design that collides: the same first failure and time whether the run stops there or
    # runs to its end; stopped, its time series ends within a piece of the collision.
    stopped = simulate(_collides_late(), settings=settings)
    ran_on = simulate(_collides_late(), settings=settings, stop_at_collision=False)
    assert stopped.status == ran_on.status == "failed"
    assert stopped.reason == ran_on.reason and stopped.reason.startswith("collision: lateral")
    t_hit = float(stopped.reason.rsplit("t = ", 1)[1].rstrip(" s"))
    assert ran_on.timeseries["time_s"].iloc[-1] > settings.duration - 0.01  # the whole run
    assert 20.0 < t_hit < 28.0  # several pieces in, and pieces left to skip
    end = stopped.timeseries["time_s"].iloc[-1]
    assert t_hit <= end < t_hit + COLLISION_CHECK_S
    # Where it stopped, the sensor is past the side gap, as the reason says.
    assert stopped.timeseries["x_mm"].abs().max() > settings.max_lateral_mm
    # A design that does not collide: the same floats, stopped or not.
    a = simulate(make_design({"W": 1700.0}), settings=settings)
    b = simulate(make_design({"W": 1700.0}), settings=settings, stop_at_collision=False)
    assert a.status == "ok"
    assert a.objective_mm == b.objective_mm and a.metrics == b.metrics
    pd.testing.assert_frame_equal(a.timeseries, b.timeseries, check_exact=True)


def test_a_run_in_pieces_is_one_rollout_bit_for_bit():
    design = make_design({"W": 1700.0, "C": 1.5})
    solver = SolverSettings()
    settings = SimulationSettings(duration=7.0, solver=solver, output_interval=solver.timestep)
    assert settings.duration > 3 * COLLISION_CHECK_S  # several pieces, one of them partial
    wm = build_model(design, P, solver)
    sensordata, _ = run_rollout(wm, control_sequence(design, P, settings))
    disp = (sensordata[:, wm.sensor_slices["sensor_pos"]] - wm.sensor_start) * 1e3
    ts = simulate(design, settings=settings).timeseries
    np.testing.assert_array_equal(ts[["x_mm", "y_mm", "z_mm"]].to_numpy(), disp)


def test_a_run_stopped_after_the_ramp_is_the_full_runs_prefix_bit_for_bit():
    # A 3 s ramp (no distribution phase) in a 6 s run: stopped 0.5 s after the ramp's end, the
    # run is the first 3.5 s of the full one, step for step, so every peak it keeps is the
    # full run's peak over that span; the steady amplitude, which needs the hold, is left out.
    params = dataclasses.replace(P, distribution_phase=False, ramp_end_s=3.0)
    design = make_design({"W": 1700.0, "C": 1.5})
    full_settings = SimulationSettings(duration=6.0, output_interval=0.004)
    stop_settings = dataclasses.replace(full_settings, stop_after_ramp=True)
    assert stop_settings.steps(1700.0, params) == 875  # 3.5 s of 4 ms steps
    full = simulate(design, params, full_settings)
    stopped = simulate(design, params, stop_settings)
    assert full.status == stopped.status == "ok"
    n = len(stopped.timeseries)
    assert n == 875 and math.isclose(stopped.timeseries["time_s"].iloc[-1], 3.496)
    pd.testing.assert_frame_equal(stopped.timeseries, full.timeseries.iloc[:n], check_exact=True)
    assert stopped.objective_mm == full.timeseries["x_mm"].iloc[:n].abs().max()
    assert "steady_x_amplitude_mm" not in stopped.metrics
    assert "steady_x_amplitude_mm" in full.metrics
    # A run whose ramp ends after its duration is not shortened.
    late = dataclasses.replace(params, ramp_end_s=5.9)
    assert stop_settings.steps(1700.0, late) == full_settings.nstep
    with pytest.raises(ValueError, match="hold_after_ramp_s"):
        SimulationSettings(hold_after_ramp_s=0.0)


def test_the_split_step_is_off_by_default_and_its_settings_change_nothing_while_off():
    plain = SimulationSettings(duration=3.0)
    assert not plain.split_step
    assert plain.phases() == ((750, 0.004),) and plain.nstep == 750
    # Coarse settings without split_step: the same run, float for float.
    idle = dataclasses.replace(plain, coarse_timestep_s=0.008, coarse_until_s=1.0)
    a, b = simulate(DESIGN, settings=plain), simulate(DESIGN, settings=idle)
    assert a.objective_mm == b.objective_mm and a.metrics == b.metrics
    pd.testing.assert_frame_equal(a.timeseries, b.timeseries, check_exact=True)
    np.testing.assert_array_equal(plain.step_times(750), np.arange(750) * 0.004)


def _rollout_sensors(design, solver, control, state=None):
    """Sensor data of one rollout of ``control`` at ``solver``'s step, from ``state``."""
    wm = build_model(design, P, solver)
    data = mujoco.MjData(wm.model)
    start = wm.initial_state if state is None else state
    out = np.empty((1, len(control), wm.model.nsensordata))
    rollout.rollout(
        [wm.model], [data], start[None].copy(), control[None], nstep=len(control), sensordata=out
    )
    end = np.empty(mujoco.mj_stateSize(wm.model, STATE_SPEC))
    mujoco.mj_getState(wm.model, data, end, STATE_SPEC)
    return out[0], end


def test_a_split_run_is_a_coarse_run_then_a_fine_one_from_its_state_bit_for_bit():
    # 3 s of 6 ms steps (500: the switch is inside the second 2 s piece, which ends there),
    # then 3 s of 4 ms steps from the state the coarse run ended in.
    design = make_design({"W": 1700.0, "C": 1.5})
    settings = SimulationSettings(
        duration=6.0, split_step=True, coarse_until_s=3.0, output_interval=0.012
    )
    assert settings.phases() == ((500, 0.006), (750, 0.004)) and settings.nstep == 1250
    times = settings.step_times(settings.nstep)
    np.testing.assert_array_equal(times[:500], np.arange(500) * 0.006)
    np.testing.assert_array_equal(times[500:], 500 * 0.006 + np.arange(750) * 0.004)
    control = control_sequence(design, P, settings)
    np.testing.assert_array_equal(control[:, 0], speed_rpm(times, 1700.0, P) * RPM_TO_RAD_S)
    wm = build_model(design, P, settings.solver)
    sensordata, disp, reason = _run(wm, control, settings)
    assert reason == "" and wm.model.opt.timestep == 0.004  # the model's own step again
    coarse, state = _rollout_sensors(design, SolverSettings(0.006), control[:500])
    fine, _ = _rollout_sensors(design, SolverSettings(), control[500:], state)
    np.testing.assert_array_equal(sensordata[:500], coarse)
    np.testing.assert_array_equal(sensordata[500:], fine)
    # The prefix is simulate()'s run at the coarse step over the same 3 s, too.
    split = simulate(design, settings=settings)
    alone = simulate(
        design,
        settings=SimulationSettings(
            duration=3.0, solver=SolverSettings(0.006), output_interval=0.012
        ),
    )
    n = len(alone.timeseries)
    assert n == 250  # every second 6 ms step
    pd.testing.assert_frame_equal(split.timeseries.iloc[:n], alone.timeseries, check_exact=True)
    # Every time is its own step's: the samples 12 ms apart, then 12 ms (3 steps of 4 ms).
    ts = split.timeseries["time_s"].to_numpy()
    np.testing.assert_array_equal(ts, np.concatenate([times[:500:2], times[500::3]]))
    np.testing.assert_allclose(np.diff(ts), 0.012, rtol=1e-9)


def test_a_split_runs_metrics_read_each_step_at_its_own_time():
    design = make_design({"W": 1700.0, "C": 1.5})
    settings = SimulationSettings(duration=6.0, split_step=True, coarse_until_s=3.0)
    result = simulate(design, settings=settings)
    assert result.status == "ok"
    wm = build_model(design, P, settings.solver)
    _, disp, _ = _run(wm, control_sequence(design, P, settings), settings)
    times = settings.step_times(settings.nstep)
    x = np.abs(disp[:, 0])
    assert result.objective_mm == x.max()
    assert result.metrics["time_of_max_x_s"] == times[np.argmax(x)]
    # Six windows of 1 s each (167 coarse steps in the first: not a sixth of the steps).
    nearest = [0] + [int(np.argmin(np.abs(times - b))) for b in range(1, 6)] + [len(x)]
    assert nearest[:3] == [0, 167, 333]
    for k in range(6):
        peak = x[nearest[k] : nearest[k + 1]].max()
        assert result.metrics[f"max_abs_x_mm_window_{k}"] == peak
    # The steady amplitude over the last 0.6 s, 150 steps of 4 ms.
    tail = disp[times >= 5.4 - 1e-9, 0]
    assert len(tail) == 150
    assert result.metrics["steady_x_amplitude_mm"] == (tail.max() - tail.min()) / 2.0


def test_a_split_run_stopped_after_the_ramp_or_at_a_collision_counts_its_own_steps():
    params = dataclasses.replace(P, distribution_phase=False, ramp_end_s=3.0)
    full = SimulationSettings(duration=6.0, split_step=True, coarse_until_s=2.0)
    # 2.0 s is 333.3 steps of 6 ms: the switch at 333 (1.998 s); 3.5 s is 376 steps later.
    assert full.phases() == ((333, 0.006), (1000, 0.004))
    stop = dataclasses.replace(full, stop_after_ramp=True)
    assert stop.steps(1700.0, params) == 333 + 376
    early = dataclasses.replace(stop, hold_after_ramp_s=0.5, coarse_until_s=5.0)
    assert early.steps(1700.0, params) == 584  # 3.5 s of 6 ms steps, all before the switch
    design = make_design({"W": 1700.0, "C": 1.5})
    a, b = simulate(design, params, full), simulate(design, params, stop)
    assert len(control_sequence(design, params, stop)) == 709
    assert math.isclose(stop.step_times(709)[-1], 1.998 + 375 * 0.004)  # the last before 3.5 s
    n = len(b.timeseries)
    pd.testing.assert_frame_equal(b.timeseries, a.timeseries.iloc[:n], check_exact=True)
    # A collision's time is that of its step: a side gap the undamped design first passes
    # after the switch, at a 4 ms step of the second phase.
    wm = build_model(make_design(DESIGN), P, full.solver)
    _, disp, _ = _run(wm, control_sequence(make_design(DESIGN), P, full), full)
    x, times = np.abs(disp[:, 0]), full.step_times(full.nstep)
    gap = float(x[times < 2.5].max())
    first = int(np.argmax(x > gap))
    assert times[first] > 2.5
    hit = simulate(DESIGN, settings=dataclasses.replace(full, max_lateral_mm=gap))
    assert hit.reason.endswith(f"at t = {times[first]:.2f} s"), hit.reason


@pytest.mark.parametrize(
    ("changes", "words"),
    [
        ({"coarse_timestep_s": 0.003}, "coarse_timestep_s=0.003 s is out of range"),
        ({"coarse_timestep_s": 0.02}, "coarse_timestep_s=0.02 s is out of range"),
        ({"coarse_until_s": 120.0}, "coarse_until_s=120.0 s is out of range"),
        ({"coarse_until_s": 0.001}, "coarse_until_s=0.001 s is out of range"),
        ({"output_interval": 0.005}, "output_interval must be at least coarse_timestep_s"),
    ],
)
def test_a_split_that_is_not_coarse_then_fine_is_refused(changes, words):
    with pytest.raises(ValueError, match=words):
        SimulationSettings(split_step=True, **changes)
    SimulationSettings(**changes)  # the same values with the split off: not read


def test_a_split_simulation_summary_names_its_steps_and_a_plain_rerun_is_refused(tmp_path):
    from wm_bo.experiment.single import simulate_to_dir
    from wm_bo.experiment.store import RunMismatchError

    split = SimulationSettings(duration=1.0, split_step=True, coarse_until_s=0.5)
    simulate_to_dir(None, tmp_path, settings=split)
    stored = json.loads((tmp_path / "summary.json").read_text())["settings"]
    assert (stored["coarse_timestep_s"], stored["coarse_until_s"]) == (0.006, 0.5)
    simulate_to_dir(None, tmp_path, settings=split)  # a rerun
    with pytest.raises(RunMismatchError, match="coarse_timestep_s"):
        simulate_to_dir(None, tmp_path, settings=SimulationSettings(duration=1.0))
    plain = tmp_path / "plain"
    simulate_to_dir(None, plain, settings=SimulationSettings(duration=1.0))
    assert "coarse_timestep_s" not in json.loads((plain / "summary.json").read_text())["settings"]
