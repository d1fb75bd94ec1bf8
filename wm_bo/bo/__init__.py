"""Bayesian optimisation of a black-box function on a box (BoTorch GP, LB/EI, our GA).

Knows nothing of washing machines: ``minimize(f, bounds, ...)`` works on any function of an
``n x d`` tensor. See ``docs/bo.md`` and ``docs/extending.md``.
"""

from wm_bo.bo.acquisition import (
    AcquisitionContext,
    AcquisitionFactory,
    Capabilities,
    available_acquisitions,
    build_acquisition,
    capabilities,
    get_acquisition,
    register_acquisition,
)
from wm_bo.bo.failures import training_data
from wm_bo.bo.ga import GAOptions, GAResult, ga_maximize, gen_candidates_ga, optimize_acqf_ga
from wm_bo.bo.initial import latin_hypercube, unit_bounds
from wm_bo.bo.loop import BOResult, EvaluationRecord, minimize, recorded_hyperparameters
from wm_bo.bo.seeds import derive_seed
from wm_bo.bo.settings import BOSettings, settings_from_table
from wm_bo.bo.surrogate import (
    FittedGP,
    GPFitWarning,
    GPHyperparameters,
    GPOptions,
    build_gp,
    fit_gp,
)
from wm_bo.bo.trust_region import TrustRegion

__all__ = [
    "AcquisitionContext",
    "AcquisitionFactory",
    "Capabilities",
    "BOResult",
    "BOSettings",
    "EvaluationRecord",
    "FittedGP",
    "GAOptions",
    "GAResult",
    "GPFitWarning",
    "GPHyperparameters",
    "GPOptions",
    "available_acquisitions",
    "build_acquisition",
    "build_gp",
    "capabilities",
    "derive_seed",
    "fit_gp",
    "ga_maximize",
    "gen_candidates_ga",
    "get_acquisition",
    "latin_hypercube",
    "minimize",
    "optimize_acqf_ga",
    "recorded_hyperparameters",
    "register_acquisition",
    "settings_from_table",
    "training_data",
    "TrustRegion",
    "unit_bounds",
]
