"""MuJoCo's steady response against the independent linear model, 60-800 rpm, three designs.

The table behind the model card's check of the peak's mechanism: MuJoCo's synchronous X
amplitude of the front-top sensor, the linear model's with both forcings and with each alone
(centrifugal m e Omega^2; the weight m g lifted once per revolution), the error and the
tolerance the test applies (3 % of the two forcings' responses added, over their sum).

    .venv/bin/python results/steady_response/steady_response.py \
        > results/steady_response/steady_response.txt
"""

from __future__ import annotations

import numpy as np

from wm_bo.design_space import nominal_design
from wm_bo.washer.linear import unbalance_response
from wm_bo.washer.parameters import DEFAULT_PARAMETERS as P
from wm_bo.washer.steady import CORNER, STIFF, steady_amplitudes_mm

DESIGNS = {"nominal": nominal_design(), "corner": CORNER, "stiff": STIFF}


def main() -> None:
    print("design   rpm | MuJoCo X mm | linear X mm | centrifugal only | gravity only | "
          "error % X / Y / Z      | tolerance % X / Y / Z")  # fmt: skip
    worst, worst_at = 0.0, ""
    for name, design in DESIGNS.items():
        for speed in (60.0, 100.0, 125.0, 150.0, 200.0, 800.0):
            # As the test measures it: MuJoCo's amplitude over the linear model's, on each axis.
            got = steady_amplitudes_mm(design, P, speed)
            total = np.abs(unbalance_response(design, P, speed_rpm=speed))
            c = np.abs(unbalance_response(design, P, speed_rpm=speed, forcing=("centrifugal",)))
            g = np.abs(unbalance_response(design, P, speed_rpm=speed, forcing=("gravity",)))
            err = 100 * (got / total - 1)
            tol = 3.0 * (c + g) / total
            ratio = np.abs(err) / tol
            if ratio.max() > worst:
                worst, worst_at = (
                    float(ratio.max()),
                    f"{name} {speed:.0f} rpm {'XYZ'[ratio.argmax()]}",
                )
            errs = " / ".join(f"{e:+5.2f}" for e in err)
            tols = " / ".join(f"{t:4.2f}" for t in tol)
            print(f"{name:8s} {speed:4.0f} | {got[0]:11.3f} | {total[0]:11.3f} | {c[0]:16.3f} | "
                  f"{g[0]:12.3f} | {errs} | {tols}")  # fmt: skip
    print(f"largest |error| / tolerance over the 54 amplitudes: {worst:.3f} ({worst_at})")


if __name__ == "__main__":
    main()
