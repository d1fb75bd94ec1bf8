"""Suspension attachment points from the design variables (the paper's Eqs 2-4 and 6-15).

Pure functions in the paper's frame: X lateral (positive to the right seen from the front), Y up,
Z from the rear to the front; lengths in mm, angles in degrees. The tub axis passes through the
shaft mass centre P_c and rises by the tilt angle theta towards the front.

The printed closed forms have typos (Eq 9's t1, Eq 15's w2 and s), so nothing here copies them:
every point is the intersection of a line, fixed by the defining equations, with the tilted
cylinder of Eq 13, and the tests check each point against those equations.

- Springs (Eqs 2-4): the tub end j lies on the radius-R_s cylinder in the plane Z = Z_mc; the
  spring makes the angle alpha with the vertical (Eq 2a) from its fixed cabinet end i. The right
  spring's cabinet end is outboard of its tub end (X_j = X_i - (Y_i - Y_j) tan alpha, the
  paper's "-" sign); the left spring mirrors it (the "+" sign). Of the two intersections the upper
  one is the tub's top (Eq 2b's "+" root).
- Dampers (Eqs 6-15): damper A (front right) runs from its floor end m to its tub end n on the
  radius-R_d cylinder. Its front angle beta_1 is Eq 6, tan beta_1 = (Y_n - Y_m) / (X_m - X_n)
  (Eq 8), and its side angle gamma_1 is the inclination of the plane of dampers A and B seen from
  the side, tan gamma_1 = (Y_n - Y_m) / (Z_n - Z_m) (Eq 10 with the plane's direction set by the
  angle). The floor end slides along Z (DV_DFR moves marker m's Z): with the tub end at its
  nominal place (Y_n0, Z_n0), the side angle gamma puts the floor end at
  Z_m = Z_n0 - (Y_n0 - Y_m) cot gamma. The tub end is then the lower intersection (Eq 14's "-"
  root) of the line from m at (beta, gamma) with the cylinder; at nominal beta it is the nominal
  tub end for every gamma, and its recomputed angles equal the DVs for every design. The rear
  dampers C (right) and D (left) follow with beta_2, gamma_2; B and D mirror A and C. That is
  the default lean, an A-frame (``params.damper_lean = "a_frame"``); ``"v"`` reads Eq 8 for a
  damper A on the machine's own right and leans the dampers the other way
  (:func:`damper_ends`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from wm_bo.design_space import DV_BY_NAME, DesignError
from wm_bo.washer.parameters import WasherParameters

DAMPER_NAMES: tuple[str, ...] = ("A", "B", "C", "D")  # front right, front left, rear right, left
SPRING_NAMES: tuple[str, ...] = ("right", "left")


class GeometryError(DesignError):
    """A design whose suspension has no real geometric solution."""


def axis_direction(params: WasherParameters) -> np.ndarray:
    """Unit vector of the tub axis, rear to front, rising by the tilt: ``(0, sin t, cos t)``."""
    t = np.deg2rad(params.tilt_deg)
    return np.array([0.0, np.sin(t), np.cos(t)])


def up_direction(params: WasherParameters) -> np.ndarray:
    """Unit vector perpendicular to the axis in the vertical plane, pointing up."""
    t = np.deg2rad(params.tilt_deg)
    return np.array([0.0, np.cos(t), -np.sin(t)])


def tub_point(
    params: WasherParameters, axial: float, radial: float, lateral: float = 0.0
) -> np.ndarray:
    """Global point (mm) ``axial`` along the axis from P_c, ``radial`` up, ``lateral`` in X."""
    return (
        np.asarray(params.shaft_centre)
        + axial * axis_direction(params)
        + radial * up_direction(params)
        + lateral * np.array([1.0, 0.0, 0.0])
    )


def cylinder_residual(params: WasherParameters, point: np.ndarray, radius: float) -> float:
    """Left side minus right side of Eq 13 for ``point``: zero on the radius-``radius`` cylinder.

    Written exactly as Eq 13: ``X''^2 + Y''^2 - R^2`` with ``E'' = T (E - P_c)`` (Eq 12).
    """
    t = np.deg2rad(params.tilt_deg)
    x0, y0, z0 = params.shaft_centre
    x, y, z = point
    ypp = (np.cos(t) * y - np.sin(t) * z) - (np.cos(t) * y0 - np.sin(t) * z0)
    return (x - x0) ** 2 + ypp**2 - radius**2


def intersect_cylinder(
    params: WasherParameters,
    origin: np.ndarray,
    direction: np.ndarray,
    radius: float,
    *,
    first: bool,
    what: str,
) -> np.ndarray:
    """Intersection of the line ``origin + s * direction`` with the tilted cylinder.

    Args:
        params: Model constants (axis through P_c, tilt).
        origin: A point of the line, shape ``3`` (mm), outside the cylinder.
        direction: Direction of the line, shape ``3``; need not be unit.
        radius: Cylinder radius (mm).
        first: ``True`` for the intersection nearest ``origin`` along ``direction`` (the entry
            point), ``False`` for the farthest.
        what: Name of the part, for the error message.

    Returns:
        The intersection point, shape ``3`` (mm).

    Raises:
        GeometryError: if the line misses or only touches the cylinder (no transversal crossing).

    """
    a = axis_direction(params)
    d = direction / np.linalg.norm(direction)
    w = origin - np.asarray(params.shaft_centre)
    # Components perpendicular to the axis: |w_p + s d_p|^2 = R^2.
    w_p = w - (w @ a) * a
    d_p = d - (d @ a) * a
    qa, qb, qc = d_p @ d_p, 2.0 * (w_p @ d_p), w_p @ w_p - radius**2
    disc = qb * qb - 4.0 * qa * qc
    # A tangent line (disc -> 0) would put the attachment at a grazing contact that moves
    # infinitely fast with the DV, so it is refused with a margin, not only when disc < 0.
    if qa <= 0.0 or disc <= 1e-9 * (qb * qb + 1.0):
        raise GeometryError(
            f"{what}: no real solution, the line misses or is tangent to the tub cylinder "
            f"R = {radius:g} mm"
        )
    roots = ((-qb - np.sqrt(disc)) / (2 * qa), (-qb + np.sqrt(disc)) / (2 * qa))
    s = roots[0] if first else roots[1]
    if s <= 0.0:
        raise GeometryError(f"{what}: the attachment point lies behind its fixed end")
    return origin + s * d


@dataclass(frozen=True)
class SuspensionGeometry:
    """Attachment points of the two springs and four dampers (mm, paper frame).

    Attributes:
        spring_cabinet: Cabinet ends i, ``2 x 3`` (right, left).
        spring_tub: Tub ends j, ``2 x 3`` (right, left).
        damper_floor: Floor ends m, p, f, r of dampers A, B, C, D, ``4 x 3``.
        damper_tub: Tub ends n, q, g, h of dampers A, B, C, D, ``4 x 3``.

    """

    spring_cabinet: np.ndarray
    spring_tub: np.ndarray
    damper_floor: np.ndarray
    damper_tub: np.ndarray

    @property
    def front_damper_z(self) -> float:
        """Z of the front dampers' floor ends (mm), Table 3's "DFR"."""
        return float(self.damper_floor[0, 2])

    @property
    def rear_damper_z(self) -> float:
        """Z of the rear dampers' floor ends (mm), Table 3's "DRR"."""
        return float(self.damper_floor[2, 2])


def _mirror(p: np.ndarray) -> np.ndarray:
    return p * np.array([-1.0, 1.0, 1.0])


def spring_tub_end(params: WasherParameters, alpha_deg: float) -> np.ndarray:
    """The right spring's tub end j (mm) for spring angle ``alpha_deg`` (Eqs 2-4)."""
    xi, yi = params.spring_cabinet
    cabinet = np.array([xi, yi, params.z_mc])
    alpha = np.deg2rad(alpha_deg)
    # Down from the cabinet end and inwards: X_j = X_i - (Y_i - Y_j) tan(alpha).
    direction = np.array([-np.sin(alpha), -np.cos(alpha), 0.0])
    return intersect_cylinder(
        params, cabinet, direction, params.spring_radius, first=True, what="spring angle A"
    )


def _damper_direction(beta_deg: float, gamma_deg: float, lean: str) -> np.ndarray:
    """Direction of a right damper from its floor end up to the tub (per unit rise in Y).

    ``lean="a_frame"`` is Eq 8 for damper A on the +X side: X_n = X_m - (Y_n - Y_m) cot(beta),
    the tub end inboard of the floor end. ``"v"`` reads Eq 8 for a damper A on the machine's own
    right (-X): mirrored to +X, the tub end lies outboard of its floor end.
    """
    inward = -1.0 if lean == "a_frame" else 1.0
    return np.array(
        [inward / np.tan(np.deg2rad(beta_deg)), 1.0, 1.0 / np.tan(np.deg2rad(gamma_deg))]
    )


def damper_ends(
    params: WasherParameters,
    floor_xy: tuple[float, float],
    z_nominal: float,
    beta_deg: float,
    gamma_deg: float,
    beta_nominal: float,
    gamma_nominal: float,
    what: str,
) -> tuple[np.ndarray, np.ndarray]:
    """Floor and tub ends (mm) of a right damper (A or C) for its front and side angles.

    Args:
        params: Model constants.
        floor_xy: (X, Y) of the floor end (mm), fixed.
        z_nominal: Z of the floor end at the nominal side angle (mm).
        beta_deg: Front angle (deg), Eq 6/7.
        gamma_deg: Side angle (deg).
        beta_nominal: Nominal front angle (deg), Table 1.
        gamma_nominal: Nominal side angle (deg), Table 1.
        what: DV names for error messages.

    Returns:
        ``(floor_end, tub_end)``, each shape ``3``. Under ``params.damper_lean = "v"`` the floor
        end's X is mirrored about the nominal A-frame tub end's X, so the nominal tub end and
        damper length stay and only the lean reverses.

    """
    x_m, y_m = floor_xy
    n0 = intersect_cylinder(
        params,
        np.array([x_m, y_m, z_nominal]),
        _damper_direction(beta_nominal, gamma_nominal, "a_frame"),
        params.damper_radius,
        first=True,
        what=what,
    )
    if params.damper_lean == "v":
        # The same nominal tub end and damper length, leaning the other way: the floor end
        # mirrored about the tub end's X.
        x_m = 2.0 * n0[0] - x_m
    z_m = n0[2] - (n0[1] - y_m) / np.tan(np.deg2rad(gamma_deg))
    floor = np.array([x_m, y_m, z_m])
    tub = intersect_cylinder(
        params,
        floor,
        _damper_direction(beta_deg, gamma_deg, params.damper_lean),
        params.damper_radius,
        first=True,
        what=what,
    )
    return floor, tub


def suspension_geometry(
    design: Mapping[str, float], params: WasherParameters
) -> SuspensionGeometry:
    """All attachment points for a full nine-DV design.

    Args:
        design: DV name to value (Table 1 units), all nine present.
        params: Model constants.

    Raises:
        GeometryError: if a spring or damper has no real solution.

    """
    j_right = spring_tub_end(params, design["A"])
    i_right = np.array([*params.spring_cabinet, params.z_mc])
    m, n = damper_ends(
        params,
        params.front_damper_floor,
        params.front_damper_z_nominal,
        design["FA"],
        design["DFR"],
        DV_BY_NAME["FA"].nominal,
        DV_BY_NAME["DFR"].nominal,
        "front dampers (FA, DFR)",
    )
    f, g = damper_ends(
        params,
        params.rear_damper_floor,
        params.rear_damper_z_nominal,
        design["RA"],
        design["DRR"],
        DV_BY_NAME["RA"].nominal,
        DV_BY_NAME["DRR"].nominal,
        "rear dampers (RA, DRR)",
    )
    return SuspensionGeometry(
        spring_cabinet=np.stack([i_right, _mirror(i_right)]),
        spring_tub=np.stack([j_right, _mirror(j_right)]),
        damper_floor=np.stack([m, _mirror(m), f, _mirror(f)]),
        damper_tub=np.stack([n, _mirror(n), g, _mirror(g)]),
    )


def spring_angle(cabinet: np.ndarray, tub: np.ndarray) -> float:
    """Spring angle alpha (deg) from its two ends: the inclination from the vertical (Eq 2a)."""
    return float(np.degrees(np.arctan2(abs(cabinet[0] - tub[0]), cabinet[1] - tub[1])))


def damper_front_angle(floor: np.ndarray, tub: np.ndarray) -> float:
    """Front angle beta (deg) of a damper from its ends (Eqs 6, 7)."""
    return float(np.degrees(np.arctan2(tub[1] - floor[1], abs(floor[0] - tub[0]))))


def damper_side_angle(floor: np.ndarray, tub: np.ndarray) -> float:
    """Side angle gamma (deg) of a damper from its ends, measured from +Z (0..180)."""
    return float(np.degrees(np.arctan2(tub[1] - floor[1], tub[2] - floor[2])))
