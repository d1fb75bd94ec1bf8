"""Damped modes of the linear model at each DV's bounds: the physics behind the Fig 9 trends.

For every DV at its lower bound, nominal and upper bound (the rest nominal), the damped modes of
the independent linear 6-DOF model (``wm_bo/washer/linear.py``) as (frequency in rpm, damping
ratio), and the steady unbalance response's X amplitude at the sensor for W = 800, 1300 and
1700 rpm. The model card's sweep comparison quotes these numbers.

    .venv/bin/python experiments/sweep_modes.py > results/sweep_modes.txt
"""

from __future__ import annotations

import numpy as np

from wm_bo.design_space import DV_BY_NAME, nominal_design
from wm_bo.washer.linear import linear_model, unbalance_response
from wm_bo.washer.parameters import DEFAULT_PARAMETERS


def damped_modes(design: dict[str, float]) -> list[tuple[float, float]]:
    """(natural frequency in rpm, damping ratio) of each mode, ascending."""
    lin = linear_model(design, DEFAULT_PARAMETERS)
    m_inv = np.linalg.inv(lin.mass)
    a = np.zeros((12, 12))
    a[:6, 6:] = np.eye(6)
    a[6:, :6] = -m_inv @ lin.stiffness
    a[6:, 6:] = -m_inv @ lin.damping
    eig = np.linalg.eigvals(a)
    eig = eig[eig.imag >= 0]  # one of each conjugate pair; overdamped modes are real
    return sorted((abs(s) / (2 * np.pi) * 60.0, -s.real / abs(s)) for s in eig)


def main() -> None:
    for name, dv in DV_BY_NAME.items():
        if name == "W":
            continue
        for value in (dv.lower, dv.nominal, dv.upper):
            modes = damped_modes({**nominal_design(), name: value})
            text = ", ".join(f"{f:.0f} rpm/{z:.2f}" for f, z in modes if z < 0.999)
            print(f"{name} = {value:<10.4g} modes (rpm/zeta, overdamped left out): {text}")
    for w in (800.0, 1300.0, 1700.0):
        amp = abs(unbalance_response({**nominal_design(), "W": w}, DEFAULT_PARAMETERS)[0])
        print(f"W = {w:.0f} rpm: steady X amplitude at the sensor {amp:.3f} mm")


if __name__ == "__main__":
    main()
