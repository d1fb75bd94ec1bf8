"""The MuJoCo model of the washer, built by code with ``MjSpec`` from named parts.

World frame = the paper's frame (X lateral, Y up, Z rear to front) in SI units: metres, kg, N, s,
with gravity along -Y. Bodies:

- ``tub``: a free body holding the tub shell, motor and the three counterweights (jointless
  child bodies, each with its own mass and inertia), the six attachment sites and the sensor.
- ``drum``: on a hinge along the tilted axis through P_c, driven by a velocity servo that follows
  the spin profile; it holds the unbalance (a jointless child body at the drum wall).

Two springs (cabinet to tub top) and four dampers (floor to tub bottom) are spatial tendons, linear
in length and in lengthening speed. Spring rest lengths put the start pose at static equilibrium.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import mujoco
import numpy as np

from wm_bo.washer.geometry import (
    DAMPER_NAMES,
    SPRING_NAMES,
    SuspensionGeometry,
    axis_direction,
    suspension_geometry,
    tub_point,
)
from wm_bo.washer.mass import MassPart, composite, mass_parts
from wm_bo.washer.parameters import KGF, WasherParameters

MM = 1e-3  # m per mm

INTEGRATORS: dict[str, int] = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
}


@dataclass(frozen=True)
class SolverSettings:
    """Integrator settings of a simulation.

    The defaults are the cheapest setting that passed the convergence study
    (``experiments/convergence_study.py``, ``docs/model.md``).

    Attributes:
        timestep: Integration step (s).
        integrator: One of :data:`INTEGRATORS`.

    """

    timestep: float = 2e-3
    integrator: str = "rk4"

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise ValueError(
                f"integrator {self.integrator!r} is not known; allowed: {', '.join(INTEGRATORS)}"
            )
        if not (0.0 < self.timestep <= 0.01):
            raise ValueError(f"timestep={self.timestep!r} s is out of range; allowed (0, 0.01]")


@dataclass(frozen=True)
class WasherModel:
    """A compiled washer model and what the simulation needs to read it back.

    Attributes:
        model: The compiled ``mujoco.MjModel``.
        spec: The ``MjSpec`` the model was built with.
        mjcf: The MJCF text ``model`` was compiled from (what ``wm-bo export`` writes).
        design: The nine-DV design it was built for.
        geometry: Attachment points (mm, paper frame).
        parts: Mass parts of the suspended assembly.
        spring_stiffness: N/m, per spring.
        spring_rest_length: m, per spring (right, left).
        damper_coefficient: N*s/m, per damper.
        sensor_start: Start position of the front-top sensor (m).
        sensor_slices: Name to slice of ``sensordata``.

    """

    model: mujoco.MjModel
    spec: mujoco.MjSpec
    mjcf: str
    design: dict[str, float]
    geometry: SuspensionGeometry
    parts: list[MassPart]
    spring_stiffness: float
    spring_rest_length: np.ndarray
    damper_coefficient: float
    sensor_start: np.ndarray
    sensor_slices: dict[str, slice] = field(default_factory=dict)


def _add_part_body(parent: mujoco.MjsBody, part: MassPart, origin_mm: np.ndarray) -> None:
    """A jointless child body carrying one part's mass and inertia, plus a massless visual."""
    body = parent.add_body(name=part.name, pos=(part.com - origin_mm) * MM)
    body.explicitinertial = True
    body.mass = part.mass
    body.ipos = [0.0, 0.0, 0.0]
    i = part.inertia
    # MuJoCo needs a positive definite inertia for a body with mass; a massless rear
    # counterweight (MD at its lower bound) gets the compiler's tiny floor.
    body.fullinertia = [i[0, 0], i[1, 1], i[2, 2], i[0, 1], i[0, 2], i[1, 2]]
    if part.mass <= 0.0:
        body.mass = 1e-9
        body.fullinertia = [1e-12, 1e-12, 1e-12, 0.0, 0.0, 0.0]


def _visual(body: mujoco.MjsBody, **kw: object) -> None:
    g = body.add_geom(**kw)
    g.contype = 0
    g.conaffinity = 0
    g.mass = 0.0
    g.density = 0.0
    g.group = 1


def build_model(
    design: Mapping[str, float],
    params: WasherParameters,
    solver: SolverSettings | None = None,
    *,
    lock_drum: bool = False,
) -> WasherModel:
    """Build and compile the washer model for a full nine-DV design.

    Args:
        design: DV name to value (Table 1 units), all nine DVs.
        params: Model constants.
        solver: Integrator settings.
        lock_drum: Fix the drum to the tub (no hinge, no servo): the suspended assembly is one
            rigid body with 6 DOF, as in the linear model the tests compare against.

    Raises:
        GeometryError: if the suspension geometry has no real solution.

    """
    solver = solver or SolverSettings()
    design = dict(design)
    geo = suspension_geometry(design, params)
    parts = mass_parts(design["MD"], params)
    mass_total, com_mm, _ = composite(parts)

    spec = mujoco.MjSpec()
    spec.modelname = "wm_bo_washer"
    spec.compiler.inertiafromgeom = mujoco.mjtInertiaFromGeom.mjINERTIAFROMGEOM_FALSE
    # The part bodies carry no joints: fusing them into the tub and drum halves the body count
    # (and ~12 % of the step cost) without changing the dynamics.
    spec.compiler.fusestatic = True
    spec.option.timestep = solver.timestep
    spec.option.integrator = INTEGRATORS[solver.integrator]
    spec.option.gravity = [0.0, -params.gravity, 0.0]
    # No contacts in the model; an unstable step must show as NaN, not be silently reset.
    spec.option.disableflags |= (
        mujoco.mjtDisableBit.mjDSBL_CONTACT | mujoco.mjtDisableBit.mjDSBL_AUTORESET
    )
    spec.stat.extent = 1.5
    spec.stat.center = [0.0, 0.05, 0.33]

    world = spec.worldbody
    origin = np.asarray(params.shaft_centre)
    tub = world.add_body(name="tub", pos=origin * MM)
    tub.add_freejoint(name="tub_free")
    tub.explicitinertial = True
    tub.mass = 1e-9  # the tub's mass lives in its part bodies
    tub.fullinertia = [1e-12, 1e-12, 1e-12, 0.0, 0.0, 0.0]
    for part in parts:
        if part.body == "tub":
            _add_part_body(tub, part, origin)
    a = axis_direction(params)
    tilt_quat = np.zeros(4)
    mujoco.mju_euler2Quat(tilt_quat, [-np.deg2rad(params.tilt_deg), 0, 0], "xyz")
    r_tub = params.tub_size[0] * MM
    _visual(
        tub,
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[r_tub, 0.26, 0],
        pos=(tub_point(params, 270.0, 0.0) - origin) * MM,
        quat=tilt_quat,
        rgba=[0.7, 0.7, 0.75, 0.35],
    )

    drum = tub.add_body(name="drum", pos=[0.0, 0.0, 0.0])
    drum.explicitinertial = True
    drum.mass = 1e-9
    drum.fullinertia = [1e-12, 1e-12, 1e-12, 0.0, 0.0, 0.0]
    if not lock_drum:
        drum.add_joint(name="drum_hinge", type=mujoco.mjtJoint.mjJNT_HINGE, axis=a, pos=[0, 0, 0])
    for part in parts:
        if part.body == "drum":
            _add_part_body(drum, part, origin)
    _visual(
        drum,
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[params.drum_size[0] * MM, params.drum_size[1] / 2 * MM, 0],
        pos=(tub_point(params, params.drum_axial, 0.0) - origin) * MM,
        quat=tilt_quat,
        rgba=[0.5, 0.55, 0.6, 0.5],
    )
    unb = next(p for p in parts if p.name == "unbalance")
    _visual(
        drum,
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[params.unbalance_size * MM, 0, 0],
        pos=(unb.com - origin) * MM,
        rgba=[0.9, 0.2, 0.2, 1],
    )

    # Attachment sites: fixed ends on the world, moving ends on the tub.
    k = design["K"] * KGF * 1000.0  # kgf/mm -> N/m
    c = design["C"] * params.damping_factor
    # Static equilibrium: the springs lie in the plane Z = Z_mc through the mass centre, so
    # equal tensions T with 2 T cos(alpha) = M g balance gravity with no moment.
    lengths = np.linalg.norm(geo.spring_cabinet - geo.spring_tub, axis=1) * MM
    vertical = (geo.spring_cabinet[:, 1] - geo.spring_tub[:, 1]) * MM / lengths
    tension = mass_total * params.gravity / (2.0 * vertical)
    rest = lengths - tension / k
    for s, name in enumerate(SPRING_NAMES):
        world.add_site(name=f"spring_{name}_cabinet", pos=geo.spring_cabinet[s] * MM)
        tub.add_site(name=f"spring_{name}_tub", pos=(geo.spring_tub[s] - origin) * MM)
        t = spec.add_tendon(name=f"spring_{name}")
        t.stiffness = [k, 0.0, 0.0]
        t.damping = [params.spring_damping, 0.0, 0.0]
        t.springlength = [rest[s], rest[s]]
        t.wrap_site(f"spring_{name}_cabinet")
        t.wrap_site(f"spring_{name}_tub")
        t.width = 0.012
        t.rgba = [0.2, 0.6, 0.2, 1]
    for d, name in enumerate(DAMPER_NAMES):
        world.add_site(name=f"damper_{name}_floor", pos=geo.damper_floor[d] * MM)
        tub.add_site(name=f"damper_{name}_tub", pos=(geo.damper_tub[d] - origin) * MM)
        t = spec.add_tendon(name=f"damper_{name}")
        t.damping = [c, 0.0, 0.0]
        t.wrap_site(f"damper_{name}_floor")
        t.wrap_site(f"damper_{name}_tub")
        t.width = 0.01
        t.rgba = [0.2, 0.3, 0.8, 1]
    sensor_mm = tub_point(params, params.sensor_axial, params.sensor_radial)
    tub.add_site(name="front_top_sensor", pos=(sensor_mm - origin) * MM, size=[0.012, 0, 0])

    slices: dict[str, slice] = {}

    def sensor(name: str, stype: int, objtype: int, objname: str, dim: int) -> None:
        start = sum(sl.stop - sl.start for sl in slices.values())
        spec.add_sensor(name=name, type=stype, objtype=objtype, objname=objname)
        slices[name] = slice(start, start + dim)

    sensor(
        "sensor_pos",
        mujoco.mjtSensor.mjSENS_FRAMEPOS,
        mujoco.mjtObj.mjOBJ_SITE,
        "front_top_sensor",
        3,
    )
    for name in SPRING_NAMES:
        sensor(
            f"spring_{name}_length",
            mujoco.mjtSensor.mjSENS_TENDONPOS,
            mujoco.mjtObj.mjOBJ_TENDON,
            f"spring_{name}",
            1,
        )
    for name in DAMPER_NAMES:
        sensor(
            f"damper_{name}_speed",
            mujoco.mjtSensor.mjSENS_TENDONVEL,
            mujoco.mjtObj.mjOBJ_TENDON,
            f"damper_{name}",
            1,
        )
    # Moving ends of every element, for the directions of the forces on cabinet and floor.
    for name in [f"spring_{n}" for n in SPRING_NAMES] + [f"damper_{n}" for n in DAMPER_NAMES]:
        sensor(
            f"{name}_tub_pos",
            mujoco.mjtSensor.mjSENS_FRAMEPOS,
            mujoco.mjtObj.mjOBJ_SITE,
            f"{name}_tub",
            3,
        )
    if not lock_drum:
        act = spec.add_actuator(
            name="drum_servo", target="drum_hinge", trntype=mujoco.mjtTrn.mjTRN_JOINT
        )
        act.set_to_velocity(kv=params.servo_gain)
        sensor(
            "drum_speed",
            mujoco.mjtSensor.mjSENS_JOINTVEL,
            mujoco.mjtObj.mjOBJ_JOINT,
            "drum_hinge",
            1,
        )

    spec.compile()
    # Simulate the MJCF text itself, not the spec: ``to_xml`` prints numbers to about six
    # significant digits, so compiling the text is what makes ``wm-bo export`` write exactly
    # the model every evaluation runs. The rounding is ~1e-6 relative (a spring rest length
    # moves < 1 um, a static force error of ~0.01 N against ~580 N of weight), far below what
    # the convergence study resolves; the equilibrium test runs on this model.
    mjcf = spec.to_xml()
    model = mujoco.MjModel.from_xml_string(mjcf)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    sensor_start = data.site("front_top_sensor").xpos.copy()
    return WasherModel(
        model=model,
        spec=spec,
        mjcf=mjcf,
        design=design,
        geometry=geo,
        parts=parts,
        spring_stiffness=k,
        spring_rest_length=rest,
        damper_coefficient=c,
        sensor_start=sensor_start,
        sensor_slices=slices,
    )
