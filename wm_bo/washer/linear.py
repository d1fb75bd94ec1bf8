"""An independent linear 6-DOF model of the suspended assembly, in numpy (no MuJoCo).

The assembly (tub, drum and every part, rigidly joined) is one rigid body on the two springs and
four dampers. Coordinates ``q = (u, phi)``: the displacement of the mass centre (m) and a small
rotation vector about it (rad), both in global axes. The stiffness matrix is the Hessian of the
springs' potential energy at the static equilibrium (so it contains the geometric stiffness of
the preloaded springs); gravity adds none, because it acts at the mass centre. The model gives
the natural frequencies and the steady response to the rotating unbalance (with the drum's
gyroscopic coupling), which the tests set against the MuJoCo model and which the model card uses
to place the suspension's resonances.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from wm_bo.washer.geometry import axis_direction, suspension_geometry, tub_point, up_direction
from wm_bo.washer.mass import composite, mass_parts
from wm_bo.washer.parameters import KGF, WasherParameters
from wm_bo.washer.spin import RPM_TO_RAD_S

MM = 1e-3


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _rotation(phi: np.ndarray) -> np.ndarray:
    """Rotation matrix of the rotation vector ``phi`` (Rodrigues)."""
    angle = np.linalg.norm(phi)
    if angle < 1e-15:
        return np.eye(3) + _skew(phi)
    k = _skew(phi / angle)
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * k @ k


@dataclass(frozen=True)
class LinearModel:
    """Matrices of ``M q'' + (C + G) q' + K q = F`` about the static equilibrium.

    Attributes:
        mass: ``6 x 6`` mass matrix (kg, kg*m^2).
        stiffness: ``6 x 6`` stiffness matrix (N/m, N*m/rad).
        damping: ``6 x 6`` damping matrix of the four dampers (N*s/m, ...).
        com: Mass centre (m).
        drum_polar_inertia: Moment of inertia of everything that spins, about the axis (kg*m^2).
        axis: Unit vector of the drum axis.

    """

    mass: np.ndarray
    stiffness: np.ndarray
    damping: np.ndarray
    com: np.ndarray
    drum_polar_inertia: float
    axis: np.ndarray

    def natural_frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequencies (Hz), ascending, shape ``6``."""
        eig = np.linalg.eigvals(np.linalg.solve(self.mass, self.stiffness))
        return np.sort(np.sqrt(np.abs(eig.real))) / (2.0 * np.pi)

    def gyroscopic(self, omega: float) -> np.ndarray:
        """Gyroscopic matrix ``G`` (``6 x 6``) for drum speed ``omega`` (rad/s about the axis).

        The drum's angular momentum ``J omega a`` turns with the tub, so the tub needs the torque
        ``J omega (w x a)``: on the left-hand side that is ``-J omega [a]x w``.
        """
        g = np.zeros((6, 6))
        g[3:, 3:] = -self.drum_polar_inertia * omega * _skew(self.axis)
        return g

    def point_response(
        self, force: np.ndarray, force_point: np.ndarray, omega: float, point: np.ndarray
    ) -> np.ndarray:
        """Complex displacement amplitude (m) of ``point`` under a harmonic force.

        Args:
            force: Complex force amplitude, shape ``3`` (N): the force is Re(F e^{i omega t}).
            force_point: Where it acts (m), shape ``3``.
            omega: Forcing frequency = drum speed (rad/s).
            point: The point whose displacement is returned (m), shape ``3``.

        Returns:
            Complex amplitude of the displacement, shape ``3``.

        """
        load = np.concatenate([force, np.cross(force_point - self.com, force)])
        dyn = (
            self.stiffness
            - omega**2 * self.mass
            + 1j * omega * (self.damping + self.gyroscopic(omega))
        )
        q = np.linalg.solve(dyn, load)
        return q[:3] + np.cross(q[3:], point - self.com)


def linear_model(design: Mapping[str, float], params: WasherParameters) -> LinearModel:
    """Build the linear model of a full nine-DV design from the model constants alone."""
    parts = mass_parts(design["MD"], params)
    mass, com_mm, inertia = composite(parts)
    com = com_mm * MM
    geo = suspension_geometry(design, params)
    cabinet, tub_end = geo.spring_cabinet * MM, geo.spring_tub * MM
    k = design["K"] * KGF * 1000.0
    lengths = np.linalg.norm(cabinet - tub_end, axis=1)
    cos_a = (cabinet[:, 1] - tub_end[:, 1]) / lengths
    rest = lengths - mass * params.gravity / (2.0 * cos_a) / k

    def spring_energy(q: np.ndarray) -> float:
        moved = com + q[:3] + (tub_end - com) @ _rotation(q[3:]).T
        stretch = np.linalg.norm(moved - cabinet, axis=1) - rest
        return 0.5 * k * float(stretch @ stretch)

    # Central second differences; the step balances truncation (h^2) against round-off.
    h = 1e-5
    stiff = np.zeros((6, 6))
    eye = np.eye(6)
    for i in range(6):
        for j in range(i, 6):
            e_i, e_j = eye[i] * h, eye[j] * h
            stiff[i, j] = stiff[j, i] = (
                spring_energy(e_i + e_j)
                - spring_energy(e_i - e_j)
                - spring_energy(-e_i + e_j)
                + spring_energy(-e_i - e_j)
            ) / (4.0 * h * h)

    mass_matrix = np.zeros((6, 6))
    mass_matrix[:3, :3] = mass * np.eye(3)
    mass_matrix[3:, 3:] = inertia

    c = design["C"] * params.damping_factor
    damp = np.zeros((6, 6))
    for floor, top in zip(geo.damper_floor * MM, geo.damper_tub * MM, strict=True):
        n = (top - floor) / np.linalg.norm(top - floor)
        row = np.concatenate([n, np.cross(top - com, n)])
        damp += c * np.outer(row, row)

    a = axis_direction(params)
    pc = np.asarray(params.shaft_centre) * MM
    polar = 0.0
    for p in parts:
        if p.body == "drum":
            r = p.com * MM - pc
            r_perp = r - (r @ a) * a
            polar += a @ p.inertia @ a + p.mass * (r_perp @ r_perp)
    return LinearModel(mass_matrix, stiff, damp, com, polar, a)


def unbalance_response(
    design: Mapping[str, float], params: WasherParameters, point_mm: np.ndarray | None = None
) -> np.ndarray:
    """Steady complex displacement amplitude (mm) of a point at constant drum speed W.

    The unbalance m at radius e turns with the drum at Omega = W; it pulls on the assembly with
    m e Omega^2, rotating, at its place on the axis. Starts at the bottom of the drum.

    Args:
        design: Full nine-DV design; W sets the speed.
        params: Model constants.
        point_mm: The point (mm); the front-top sensor by default.

    Returns:
        Complex amplitude, shape ``3`` (mm); ``abs(...)[0]`` is the X amplitude.

    """
    lin = linear_model(design, params)
    omega = design["W"] * RPM_TO_RAD_S
    e1 = -up_direction(params)  # the unbalance starts at the bottom
    e2 = np.cross(lin.axis, e1)
    force = params.unbalance_mass * params.unbalance_radius * MM * omega**2 * (e1 - 1j * e2)
    where = tub_point(params, params.drum_axial, 0.0) * MM
    if point_mm is None:
        point_mm = tub_point(params, params.sensor_axial, params.sensor_radial)
    return lin.point_response(force, where, omega, np.asarray(point_mm) * MM) / MM
