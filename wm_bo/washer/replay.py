"""The states of one simulated run, to look at: the joint positions ``simulate`` steps through.

:func:`~wm_bo.washer.simulate.simulate` keeps only the recorded sensors; a picture of the
tub's motion needs the positions of its joints. :func:`replay` rolls the same model out with
the same servo targets, integrator and pieces of :data:`~wm_bo.washer.simulate.COLLISION_CHECK_S`
as ``simulate`` does, on a ``mujoco.rollout`` that also writes each step's state, so its
positions are those of the run ``simulate`` reports, bit for bit
(``tests/washer/test_replay.py``): the sensor position computed from them with
``mj_kinematics`` is ``simulate``'s displacement time series.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np
from mujoco import rollout

from wm_bo.design_space import make_design
from wm_bo.washer.model import STATE_SPEC, WasherModel, build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.simulate import (
    COLLISION_CHECK_S,
    SimulationSettings,
    collision,
    control_sequence,
)


@dataclass(frozen=True)
class Replay:
    """The sampled joint positions of one run.

    Attributes:
        model: The model the run was simulated on (its ``data`` ends in the run's last state).
        time_s: Time of each sample (s): every ``output_interval``, as ``simulate``'s time
            series.
        qpos: The joint positions at those times, ``len(time_s) x nq``: the tub's free joint
            (position of its origin, m, and orientation quaternion), then the drum hinge
            (rad).
        reason: The run's first failure (it diverged, the tub struck the cabinet; the servo
            is not checked), or ``""``; the samples end where ``simulate``'s time series
            ends.

    """

    model: WasherModel
    time_s: np.ndarray
    qpos: np.ndarray
    reason: str


_ROLLOUT = rollout.Rollout(nthread=0)
"""Rolls out on the calling thread, as ``simulate`` does."""


def _diverged(wm: WasherModel, sensordata: np.ndarray, start_s: float) -> str:
    """Why a piece from ``start_s`` (s) on diverged, as ``simulate`` tells it, or ``""``."""
    if not np.isfinite(sensordata).all():
        return f"diverged: non-finite state after t = {start_s:.3f} s"
    if wm.data.warning.number.any():
        return "diverged: MuJoCo warned"
    return ""


def _states(
    wm: WasherModel, control: np.ndarray, settings: SimulationSettings, stop_at_collision: bool
) -> tuple[np.ndarray, str]:
    """The state before every step of the run, ``nstep x nstate``, and its first failure.

    Piece by piece as ``simulate`` rolls out: each piece starts from the full physics state
    the last one left in ``wm.data``. A rollout's state ``k`` is the state after step ``k``,
    its sensors those of the state before it, so row ``k`` here is the start state for
    ``k = 0`` and the rollout's state ``k - 1`` after.
    """
    n, dt = len(control), settings.solver.timestep
    piece = max(1, int(round(COLLISION_CHECK_S / dt)))
    nstate = len(wm.initial_state)
    states = np.empty((1, n + 1, nstate))
    states[0, 0] = wm.initial_state
    sensordata = np.empty((1, n, wm.model.nsensordata))
    pos = wm.sensor_slices["sensor_pos"]
    reason = ""
    for k0 in range(0, n, piece):
        k1 = min(n, k0 + piece)
        start = states[:, k0].copy()
        if k0:
            mujoco.mj_getState(wm.model, wm.data, start[0], STATE_SPEC)
        _ROLLOUT.rollout(
            [wm.model],
            [wm.data],
            start,
            control[None, k0:k1],
            skip_checks=True,
            nstep=k1 - k0,
            state=states[:, k0 + 1 : k1 + 1],
            sensordata=sensordata[:, k0:k1],
        )
        chunk = sensordata[0, k0:k1]
        disp_mm = (chunk[:, pos] - wm.sensor_start) * 1000.0
        diverged = _diverged(wm, chunk, k0 * dt)
        reason = reason or diverged or collision(disp_mm, settings, k0 * dt)
        if diverged or (reason and stop_at_collision):
            return states[0, :k1], reason
    return states[0, :n], reason


def replay(
    design: Mapping[str, float] | None = None,
    params: WasherParameters = DEFAULT_PARAMETERS,
    settings: SimulationSettings | None = None,
    *,
    stop_at_collision: bool = True,
) -> Replay:
    """Simulate a design as ``simulate`` does and return its joint positions over time.

    Args:
        design: DV name to value in Table 1 units; missing DVs are nominal.
        params: Model constants.
        settings: Duration, integrator, failure thresholds, ``output_interval`` (s) of the
            samples.
        stop_at_collision: End where ``simulate`` with the same flag ends its time series.

    Returns:
        The samples at the times of ``simulate``'s time series.

    Raises:
        DesignError: for an invalid design or a suspension geometry with no real solution.

    """
    settings = settings or SimulationSettings()
    full = make_design(design)
    wm = build_model(full, params, settings.solver)
    control = np.ascontiguousarray(control_sequence(full, params, settings))
    states, reason = _states(wm, control, settings, stop_at_collision)
    every = max(1, int(round(settings.output_interval / settings.solver.timestep)))
    idx = np.arange(0, len(states), every)
    # The state vector is [time, qpos, qvel, ...] (mjSTATE_FULLPHYSICS's order).
    first = mujoco.mj_stateSize(wm.model, mujoco.mjtState.mjSTATE_TIME)
    qpos = states[idx, first : first + wm.model.nq].copy()
    return Replay(model=wm, time_s=idx * settings.solver.timestep, qpos=qpos, reason=reason)


def sensor_displacement_mm(wm: WasherModel, qpos: np.ndarray) -> np.ndarray:
    """The front-top sensor's displacement from its start (mm) at each row of ``qpos``.

    Computed with ``mj_kinematics`` on a fresh ``MjData``, ``len(qpos) x 3``: what
    ``simulate``'s ``x_mm, y_mm, z_mm`` hold for the same positions.
    """
    data = mujoco.MjData(wm.model)
    site = data.site("front_top_sensor")
    out = np.empty((len(qpos), 3))
    for i, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(wm.model, data)
        out[i] = (site.xpos - wm.sensor_start) * 1000.0
    return out
