"""The committed 9-DV trust-region runs, as the checks of their last per cent read them.

Shared by ``descent_valley.py``, ``saas_check.py``, ``rotation_check.py`` and
``cma_finish.py`` (a module, not a script): which runs, their evaluations, and the best known
design they are measured against.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import torch

from wm_bo.bo.surrogate import GPOptions, fit_gp
from wm_bo.design_space import DesignSpace

REPO = Path(__file__).resolve().parents[2]
RUNS = [
    *(f"results/study/runs/washer_9dv/wmbo_logei_tr_2lhs/seed_{s}" for s in range(10)),
    *(f"results/candidates/runs/washer_9dv/wmbo_logei_tr/seed_{s}" for s in range(10)),
]
"""The committed trust-region runs on the 9-DV washer, 120 evaluations each: the recommended
method (``results/study``) and the same after a 10-point LHS (``results/candidates``)."""


def run_points(folder: Path, names: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A run's successful evaluations within its budget, as its GP saw them.

    The runs' GPs were fitted to neither the standard design (``include_standard = false``)
    nor, as values, their failed simulations (imputed as the worst value so far, which the
    checks leave out).

    Args:
        folder: The run folder (``history.csv``).
        names: The design variables, in the order of the columns wanted.

    Returns:
        ``n x d`` unit-cube points, ``n`` values (mm) and ``n`` iterations (1 to 120).

    """
    h = pd.read_csv(folder / "history.csv")
    h = h[(h["status"] == "ok") & (h["phase"] != "standard")]
    X = h[[f"u_{n}" for n in names]].to_numpy(dtype=float)
    return X, h["objective_mm"].to_numpy(dtype=float), h["iteration"].to_numpy()


def best_known_9dv(space: DesignSpace) -> tuple[float, np.ndarray]:
    """The 9-DV washer's best known value (mm) and design (``d`` unit-cube coordinates)."""
    best = json.loads((REPO / "results" / "best_known.json").read_text())["washer_9dv"]
    return float(best["value"]), space.to_unit(np.array([best["design"][n] for n in space.names]))


def gp_mean(X: np.ndarray, y: np.ndarray, Xt: np.ndarray) -> np.ndarray:
    """wm-bo's GP (library defaults) fitted to ``X, y``: its posterior mean at ``Xt`` (mm).

    Args:
        X: ``n x d`` inputs in unit-cube coordinates (rotated ones may lie outside the cube:
            the bounds given to the GP are the unit cube, so its ``Normalize`` is the identity
            and distances are kept).
        y: ``n`` values (mm).
        Xt: ``m x d`` points to predict at, in the same coordinates.

    Returns:
        ``m`` posterior means (mm).

    """
    d = X.shape[1]
    bounds = torch.stack([torch.zeros(d), torch.ones(d)]).double()
    gp = fit_gp(torch.tensor(X), torch.tensor(y), bounds, GPOptions()).model
    with torch.no_grad():
        return gp.posterior(torch.tensor(Xt)).mean.flatten().numpy()
