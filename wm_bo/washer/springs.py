"""Spring constants shared by the MuJoCo model and the independent linear model.

One place computes the stiffness and the rest lengths, so the two models cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from wm_bo.washer.geometry import SuspensionGeometry
from wm_bo.washer.parameters import KGF, WasherParameters

MM = 1e-3  # m per mm


def spring_stiffness(design: Mapping[str, float]) -> float:
    """Stiffness of each spring (N/m) from DV K (kgf/mm, a physical unit: Table 1)."""
    return design["K"] * KGF * 1000.0


def spring_rest_lengths(
    geometry: SuspensionGeometry, total_mass: float, stiffness: float, params: WasherParameters
) -> np.ndarray:
    """Rest lengths (m) that put the start pose at static equilibrium, shape ``2``.

    The springs lie in the plane Z = Z_mc through the mass centre, so equal tensions T with
    2 T cos(alpha) = M g balance gravity with no moment.

    Args:
        geometry: Attachment points (mm).
        total_mass: Suspended mass (kg).
        stiffness: Spring stiffness (N/m).
        params: Model constants (gravity).

    """
    lengths = np.linalg.norm(geometry.spring_cabinet - geometry.spring_tub, axis=1) * MM
    vertical = (geometry.spring_cabinet[:, 1] - geometry.spring_tub[:, 1]) * MM / lengths
    tension = total_mass * params.gravity / (2.0 * vertical)
    return lengths - tension / stiffness
