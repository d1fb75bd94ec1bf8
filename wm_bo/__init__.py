"""wm-bo: Bayesian design optimisation of a front-loading washing machine's suspension."""

__version__ = "0.1.0"
