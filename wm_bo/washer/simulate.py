"""One spin-up simulation of a design: run, failure detection, metrics.

The whole run is one ``mujoco.rollout`` call over the precomputed servo targets, so a Python
evaluation costs little more than the bare rollout (``experiments/bench_simulation.py``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pandas as pd
from mujoco import rollout

from wm_bo.design_space import make_design
from wm_bo.washer.geometry import DAMPER_NAMES, SPRING_NAMES
from wm_bo.washer.model import SolverSettings, WasherModel, build_model
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.spin import RPM_TO_RAD_S, speed_rpm

STATE_SPEC = mujoco.mjtState.mjSTATE_FULLPHYSICS

# MuJoCo's default handler prints each warning and appends it to MUJOCO_LOG.TXT in the working
# directory. Warnings are still counted in MjData.warning, and a run with any is reported as
# failed with the warning's name, so the text adds nothing but noise under progress bars.
mujoco.set_mju_user_warning(lambda _message: None)

X_PEAK_WINDOWS = 6
"""The run is cut into this many equal time windows (20 s each of a 120 s run), and
``metrics`` holds the largest |X| in each (``max_abs_x_mm_window_<k>``). The objective is the
largest of them; its peak moves between windows (the resonance passage early in the ramp, the
ramp's end, the steady spin), which puts kinks in the objective where two window peaks are
equal. A model of each window's peak is smooth there (``bo.composite``, ``docs/bo.md``)."""


SERVO_SPEED_FLOOR_RAD_S = 10.0 * RPM_TO_RAD_S
"""The servo check's error is relative to the final target speed, or to this (10 rpm) when
the target is slower: the servo lags a ramp by a fixed time, so at the start of a run (a
0.3 s run ends at 2.8 rpm) the lag is a large fraction of a tiny speed without the drum being
lost."""


@dataclass(frozen=True)
class SimulationSettings:
    """How a design is simulated.

    Attributes:
        duration: Simulated time (s); the paper's runs are 120 s.
        solver: Integrator and timestep.
        max_displacement_mm: A sensor displacement beyond this (mm) in any direction fails the
            run: the tub of a real machine would have struck its cabinet's top, and the model,
            which has no contact with the cabinet, is no longer a model of the machine
            (``docs/model.md``, "Simulation, outputs and failures").
        max_lateral_mm: The same for the lateral (X) displacement: the gap between the tub's
            side and the cabinet's wall is narrower than the one above it.
        speed_tolerance: Largest allowed relative error of the drum speed against the profile
            at the end of the run (relative to at least :data:`SERVO_SPEED_FLOOR_RAD_S`);
            beyond it the servo lost the drum and the run fails.
        output_interval: Sampling interval (s) of the returned time series; metrics always use
            every step.

    """

    duration: float = 120.0
    solver: SolverSettings = field(default_factory=SolverSettings)
    max_displacement_mm: float = 50.0
    max_lateral_mm: float = 23.0
    speed_tolerance: float = 0.02
    output_interval: float = 0.01

    def __post_init__(self) -> None:
        if not (0.0 < self.duration <= 3600.0):
            raise ValueError(f"duration={self.duration!r} s is out of range; allowed (0, 3600]")
        if self.output_interval < self.solver.timestep:
            raise ValueError("output_interval must be at least the solver timestep")
        if self.nstep < 1:
            raise ValueError(
                f"duration={self.duration!r} s is shorter than half a timestep "
                f"({self.solver.timestep:g} s); allowed: at least one step"
            )

    @property
    def nstep(self) -> int:
        """Number of integration steps."""
        return int(round(self.duration / self.solver.timestep))


@dataclass
class SimulationResult:
    """Outcome of one simulation.

    Attributes:
        status: ``"ok"`` or ``"failed"``.
        reason: Why it failed (empty when ok).
        design: The nine-DV design.
        metrics: Scalar results (mm, N, s); see :func:`simulate`.
        objective_mm: The paper's objective, max |dX| of the front-top sensor (mm); NaN on
            failure.
        timeseries: ``time_s, speed_rpm, x_mm, y_mm, z_mm`` (sensor displacement from its start)
            at ``output_interval``; ``None`` if not requested.
        wall_time_s: Wall-clock time of the simulation (s).

    """

    status: str
    reason: str
    design: dict[str, float]
    metrics: dict[str, float]
    objective_mm: float
    timeseries: pd.DataFrame | None
    wall_time_s: float

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (without the time series)."""
        return {
            "status": self.status,
            "reason": self.reason,
            "design": self.design,
            "metrics": self.metrics,
            "objective_mm": None if not np.isfinite(self.objective_mm) else self.objective_mm,
            "wall_time_s": self.wall_time_s,
        }


def control_sequence(
    design: Mapping[str, float], params: WasherParameters, settings: SimulationSettings
) -> np.ndarray:
    """Servo targets (rad/s) for every step, shape ``nstep x 1``: step k runs from t = k dt."""
    t = np.arange(settings.nstep) * settings.solver.timestep
    return (speed_rpm(t, design["W"], params) * RPM_TO_RAD_S)[:, None]


def initial_state(wm: WasherModel) -> np.ndarray:
    """The model's start state (static equilibrium, drum at rest), shape ``nstate``."""
    data = mujoco.MjData(wm.model)
    state = np.empty(mujoco.mj_stateSize(wm.model, STATE_SPEC))
    mujoco.mj_getState(wm.model, data, state, STATE_SPEC)
    return state


def run_rollout(
    wm: WasherModel, control: np.ndarray, data: mujoco.MjData | None = None
) -> tuple[np.ndarray, mujoco.MjData]:
    """Roll the model out from its start state; returns ``sensordata`` (``nstep x nsensor``)."""
    data = data or mujoco.MjData(wm.model)
    _, sensordata = rollout.rollout(wm.model, data, initial_state(wm)[None], control[None])
    return sensordata[0], data


def _failure(
    sensordata: np.ndarray,
    data: mujoco.MjData,
    disp_mm: np.ndarray,
    speed: np.ndarray,
    target: np.ndarray,
    settings: SimulationSettings,
) -> str:
    """The reason a run failed, or ``""``."""
    bad = ~np.isfinite(sensordata).all(axis=1)
    if bad.any():
        return (
            f"diverged: non-finite state at t = {np.argmax(bad) * settings.solver.timestep:.3f} s"
        )
    warned = [mujoco.mjtWarning(i).name for i, w in enumerate(data.warning) if w.number > 0]
    if warned:
        return f"diverged: MuJoCo warned {', '.join(warned)}"
    peak = np.abs(disp_mm).max()
    if peak > settings.max_displacement_mm:
        return (
            f"collision: sensor displacement {peak:.0f} mm exceeds the "
            f"{settings.max_displacement_mm:g} mm the tub has before it strikes the cabinet"
        )
    lateral = np.abs(disp_mm[:, 0]).max()
    if lateral > settings.max_lateral_mm:
        return (
            f"collision: lateral sensor displacement {lateral:.0f} mm exceeds the "
            f"{settings.max_lateral_mm:g} mm gap between the tub and the cabinet's side"
        )
    err = abs(speed[-1] - target[-1]) / max(abs(target[-1]), SERVO_SPEED_FLOOR_RAD_S)
    if err > settings.speed_tolerance:
        return f"servo: final drum speed off its target by {100 * err:.1f} %"
    return ""


def _row_norm(v: np.ndarray) -> np.ndarray:
    """Euclidean norm of each row of an ``n x 3`` array (2-3x faster than ``linalg.norm``)."""
    return np.sqrt(np.einsum("ij,ij->i", v, v))


def element_forces(wm: WasherModel, sensordata: np.ndarray) -> dict[str, np.ndarray]:
    """Force vectors (N) that each spring and damper puts on its fixed end, ``nstep x 3`` each.

    A spring in tension (its stiffness, and its parasitic damping of the lengthening speed)
    pulls its cabinet end towards the tub; a damper being lengthened pulls its floor end
    towards the tub. Forces follow from the recorded lengths, lengthening speeds
    and moving-end positions, with the constants the model was built with. A damper's Coulomb
    friction is taken at its full value F sign(v) whenever the damper moves: exact while it
    slides, an upper bound in the brief sticking spells.
    """
    sl = wm.sensor_slices
    out: dict[str, np.ndarray] = {}
    for s, name in enumerate(SPRING_NAMES):
        tub_end = sensordata[:, sl[f"spring_{name}_tub_pos"]]
        length = sensordata[:, sl[f"spring_{name}_length"]]
        unit = (tub_end - wm.geometry.spring_cabinet[s] * 1e-3) / length
        tension = wm.spring_stiffness * (length - wm.spring_rest_length[s])
        if wm.spring_damping:
            tension = tension + wm.spring_damping * sensordata[:, sl[f"spring_{name}_speed"]]
        out[f"spring_{name}"] = tension * unit
    for d, name in enumerate(DAMPER_NAMES):
        tub_end = sensordata[:, sl[f"damper_{name}_tub_pos"]]
        unit = tub_end - wm.geometry.damper_floor[d] * 1e-3
        unit /= _row_norm(unit)[:, None]
        speed = sensordata[:, sl[f"damper_{name}_speed"]]
        force = wm.damper_coefficient * speed + wm.damper_friction * np.sign(speed)
        out[f"damper_{name}"] = force * unit
    return out


def _metrics(wm: WasherModel, sensordata: np.ndarray, disp_mm: np.ndarray) -> dict[str, float]:
    forces = element_forces(wm, sensordata)
    peak = np.abs(disp_mm).max(axis=0)
    metrics = {"max_abs_x_mm": peak[0], "max_abs_y_mm": peak[1], "max_abs_z_mm": peak[2]}
    metrics["max_abs_disp_mm"] = float(_row_norm(disp_mm).max())
    for name, f in forces.items():
        metrics[f"peak_{name}_force_N"] = float(_row_norm(f).max())
    cabinet = np.sum([forces[f"spring_{n}"] for n in SPRING_NAMES], axis=0)
    floor = np.sum([forces[f"damper_{n}"] for n in DAMPER_NAMES], axis=0)
    # The static part of the cabinet load is the machine's weight; what shakes the cabinet is
    # the dynamic part.
    metrics["peak_cabinet_dynamic_force_N"] = float(_row_norm(cabinet - cabinet[0]).max())
    metrics["peak_floor_force_N"] = float(_row_norm(floor).max())
    x = disp_mm[:, 0]
    # Window k holds steps [k n / K, (k + 1) n / K): every step in exactly one window, so the
    # largest window peak is max_abs_x_mm exactly. A window with no step (a run of fewer than
    # K steps) has peak 0, the neutral value of a max of magnitudes.
    edges = np.linspace(0, len(x), X_PEAK_WINDOWS + 1).round().astype(int)
    for k in range(X_PEAK_WINDOWS):
        window = np.abs(x[edges[k] : edges[k + 1]])
        metrics[f"max_abs_x_mm_window_{k}"] = float(window.max()) if window.size else 0.0
    metrics["time_of_max_x_s"] = float(np.argmax(np.abs(x)) * wm.model.opt.timestep)
    # Quasi-steady amplitude: half the peak-to-peak X over the last 10 % of the run.
    tail = x[int(0.9 * len(x)) :]
    metrics["steady_x_amplitude_mm"] = float((tail.max() - tail.min()) / 2.0)
    metrics["total_mass_kg"] = float(sum(p.mass for p in wm.parts))
    metrics["front_damper_z_mm"] = wm.geometry.front_damper_z
    metrics["rear_damper_z_mm"] = wm.geometry.rear_damper_z
    return {k: float(v) for k, v in metrics.items()}


def simulate(
    design: Mapping[str, float] | None = None,
    params: WasherParameters = DEFAULT_PARAMETERS,
    settings: SimulationSettings | None = None,
    *,
    timeseries: bool = True,
) -> SimulationResult:
    """Simulate one spin-up run of a design.

    Args:
        design: DV name to value in Table 1 units; missing DVs are nominal. Checked against
            Table 1 (raises :class:`~wm_bo.design_space.DesignError`).
        params: Model constants.
        settings: Duration, integrator, failure thresholds.
        timeseries: Return the sampled time series as well.

    Returns:
        The result; ``metrics`` holds ``max_abs_x_mm``, ``max_abs_y_mm``, ``max_abs_z_mm``
        (the sensor's largest displacement from its start, mm), ``peak_<element>_force_N``
        (largest force magnitude of each spring on the cabinet and each damper on the floor),
        ``peak_cabinet_dynamic_force_N``, ``peak_floor_force_N``,
        ``max_abs_x_mm_window_<k>`` (the largest |X| in each of :data:`X_PEAK_WINDOWS` equal
        time windows; the largest of them is ``max_abs_x_mm``), ``time_of_max_x_s``,
        ``steady_x_amplitude_mm``, ``total_mass_kg`` and the dampers' floor-end Z (Table 3).
        A run that diverges is ``status="failed"`` with its reason and NaN objective.

    Raises:
        DesignError: for an invalid design or a suspension geometry with no real solution.

    """
    settings = settings or SimulationSettings()
    full = make_design(design)
    start = time.perf_counter()
    wm = build_model(full, params, settings.solver)
    control = control_sequence(full, params, settings)
    sensordata, data = run_rollout(wm, control)
    disp_mm = (sensordata[:, wm.sensor_slices["sensor_pos"]] - wm.sensor_start) * 1000.0
    speed = sensordata[:, wm.sensor_slices["drum_speed"]][:, 0]
    reason = _failure(sensordata, data, disp_mm, speed, control[:, 0], settings)
    if reason:
        metrics: dict[str, float] = {}
        objective = float("nan")
    else:
        metrics = _metrics(wm, sensordata, disp_mm)
        objective = metrics["max_abs_x_mm"]
    series = None
    if timeseries:
        every = max(1, int(round(settings.output_interval / settings.solver.timestep)))
        idx = np.arange(0, settings.nstep, every)
        series = pd.DataFrame(
            {
                "time_s": idx * settings.solver.timestep,
                "speed_rpm": speed[idx] / RPM_TO_RAD_S,
                "x_mm": disp_mm[idx, 0],
                "y_mm": disp_mm[idx, 1],
                "z_mm": disp_mm[idx, 2],
            }
        )
    return SimulationResult(
        status="failed" if reason else "ok",
        reason=reason,
        design=full,
        metrics=metrics,
        objective_mm=objective,
        timeseries=series,
        wall_time_s=time.perf_counter() - start,
    )
