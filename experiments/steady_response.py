"""MuJoCo's steady response against the independent linear model, 60-800 rpm, three designs.

The table behind the model card's check of the peak's mechanism: MuJoCo's synchronous X
amplitude of the front-top sensor, the linear model's with both forcings and with each alone
(centrifugal m e Omega^2; the weight m g lifted once per revolution), the error and the
tolerance the test applies (3 % of the two forcings' responses added, over their sum).

    .venv/bin/python experiments/steady_response.py > results/steady_response.txt
"""

from __future__ import annotations

from wm_bo.design_space import nominal_design
from wm_bo.washer.linear import unbalance_response
from wm_bo.washer.parameters import DEFAULT_PARAMETERS as P
from wm_bo.washer.steady import CORNER, STIFF, steady_amplitudes_mm

DESIGNS = {"nominal": nominal_design(), "corner": CORNER, "stiff": STIFF}


def main() -> None:
    print("design   rpm | MuJoCo X mm | linear X mm | centrifugal only | gravity only | "
          "error % | tolerance %")  # fmt: skip
    worst = 0.0
    for name, design in DESIGNS.items():
        for speed in (60.0, 100.0, 125.0, 150.0, 200.0, 800.0):
            got = steady_amplitudes_mm(design, P, speed)[0]
            total = abs(unbalance_response(design, P, speed_rpm=speed)[0])
            c = abs(unbalance_response(design, P, speed_rpm=speed, forcing=("centrifugal",))[0])
            g = abs(unbalance_response(design, P, speed_rpm=speed, forcing=("gravity",))[0])
            err = 100 * (total / got - 1)
            tol = 3.0 * (c + g) / total
            worst = max(worst, abs(err) / tol)
            print(f"{name:8s} {speed:4.0f} | {got:11.3f} | {total:11.3f} | {c:16.3f} | "
                  f"{g:12.3f} | {err:+7.2f} | {tol:5.2f}")  # fmt: skip
    print(f"largest |error| / tolerance: {worst:.2f}")


if __name__ == "__main__":
    main()
