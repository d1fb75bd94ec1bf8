"""MuJoCo's steady response at a constant drum speed, for checks against the linear model.

The servo target ramps to the speed in 4 s and holds it; the synchronous component (plus an
offset and a drift) of the front-top sensor's motion is fitted over the last ``tail_s``, when the
start transient has decayed.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from wm_bo.design_space import make_design
from wm_bo.washer.model import build_model
from wm_bo.washer.parameters import WasherParameters
from wm_bo.washer.simulate import run_rollout
from wm_bo.washer.spin import RPM_TO_RAD_S

# Two designs far from the nominal one, for the checks against the linear model: every DV at a
# bound or near it, the heavy soft corner and a stiff, lightly damped one.
CORNER = make_design(
    {"W": 1700, "K": 0.65, "A": 18.0, "MD": 9.37e-6, "C": 1.5, "FA": 65.5, "RA": 84.4,
     "DFR": 70.25, "DRR": 94.95}
)  # fmt: skip
STIFF = make_design(
    {"W": 800, "K": 1.75, "A": 5.0, "MD": 4.07e-6, "C": 0.2, "FA": 71.5, "RA": 77.9,
     "DFR": 90.0, "DRR": 75.0}
)  # fmt: skip


def steady_amplitudes_mm(
    design: Mapping[str, float],
    params: WasherParameters,
    speed_rpm: float,
    duration_s: float = 40.0,
    tail_s: float = 10.0,
) -> np.ndarray:
    """Synchronous X, Y, Z amplitudes (mm) of the front-top sensor at ``speed_rpm``, shape ``3``.

    The speed need not lie inside W's bounds (the check runs from 60 rpm). With the defaults
    the slowest mode of the tested designs has decayed by e^-8 or more when the fit starts
    (80 s runs change no amplitude by more than 0.05 %).
    """
    wm = build_model(design, params)
    dt = wm.model.opt.timestep
    t = np.arange(int(round(duration_s / dt))) * dt
    omega = speed_rpm * RPM_TO_RAD_S
    sensordata, _ = run_rollout(wm, (np.clip(t / 4.0, 0.0, 1.0) * omega)[:, None])
    disp = (sensordata[:, wm.sensor_slices["sensor_pos"]] - wm.sensor_start) * 1e3
    keep = t >= duration_s - tail_s
    tk = t[keep]
    basis = np.column_stack([np.cos(omega * tk), np.sin(omega * tk), np.ones_like(tk), tk])
    coef, *_ = np.linalg.lstsq(basis, disp[keep], rcond=None)
    return np.hypot(coef[0], coef[1])
