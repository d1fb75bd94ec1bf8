"""The states of one simulated run, to look at: the joint positions ``simulate`` steps through.

:func:`~wm_bo.washer.simulate.simulate` keeps only the recorded sensors; a picture of the
tub's motion needs the positions of its joints. :func:`replay` rolls the same model out through
``simulate``'s own rollout (:func:`~wm_bo.washer.simulate.run_states`: the same servo targets,
integrator steps, pieces and checks), asked to write each step's state too, so its positions
are those of the run ``simulate`` reports, bit for bit
(``tests/washer/test_replay.py``): the sensor position computed from them with
``mj_kinematics`` is ``simulate``'s displacement time series.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import mujoco
import numpy as np

from wm_bo.design_space import make_design
from wm_bo.washer.model import WasherModel, build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.simulate import (
    SimulationSettings,
    control_sequence,
    run_states,
    sample_points,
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
    states, reason = run_states(wm, control, settings, stop_at_collision)
    idx, time_s = sample_points(settings, len(states))
    # The state vector is [time, qpos, qvel, ...] (mjSTATE_FULLPHYSICS's order).
    first = mujoco.mj_stateSize(wm.model, mujoco.mjtState.mjSTATE_TIME)
    qpos = states[idx, first : first + wm.model.nq].copy()
    return Replay(model=wm, time_s=time_s, qpos=qpos, reason=reason)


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
