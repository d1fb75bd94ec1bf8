"""Every analytic acquisition of BoTorch, through the GA and its ``CachedMoments`` fast path.

The classes are enumerated from ``botorch.acquisition.analytic``, so one that a new BoTorch
release adds is tested too; one whose constructor takes an argument this file does not know
fails ``test_every_class_is_covered`` until an argument (or a stated reason to skip) is added.
"""

import inspect
import warnings

import pytest
import torch
from botorch.acquisition import analytic
from botorch.acquisition.acquisition import AcquisitionFunction
from botorch.exceptions.warnings import NumericsWarning
from botorch.fit import fit_gpytorch_mll
from botorch.models import SingleTaskGP
from botorch.models.transforms.input import Normalize
from botorch.models.transforms.outcome import Standardize
from gpytorch.kernels import MaternKernel, ScaleKernel
from gpytorch.mlls import ExactMarginalLogLikelihood

from wm_bo.bo import fit_gp, latin_hypercube, optimize_acqf_ga
from wm_bo.bo.fast_posterior import fast_posterior as _fast_moments

CLASSES = sorted(
    (
        cls
        for cls in vars(analytic).values()
        if inspect.isclass(cls)
        and issubclass(cls, AcquisitionFunction)
        and cls.__module__ == analytic.__name__
        and not inspect.isabstract(cls)
    ),
    key=lambda cls: cls.__name__,
)

SKIP = {
    # Both weigh the objective output by the probability that *other* outputs meet their
    # constraints, and refuse the objective's own index as a constraint.
    "ConstrainedExpectedImprovement": "needs a constraint output besides the objective",
    "LogConstrainedExpectedImprovement": "needs a constraint output besides the objective",
}


# The fantasy-based noisy EIs accept only a GP with known observation noise
# (``FixedNoiseGaussianLikelihood``); ours learns its noise.
KNOWN_NOISE = {"LogNoisyExpectedImprovement", "NoisyExpectedImprovement"}


# Its ``maximize`` is about the standard deviation, not the objective: exploration wants the
# largest. (The smallest sits at the data points, a dozen needles of nearly equal height.)
OVERRIDES = {"PosteriorStandardDeviation": {"maximize": True}}


@pytest.fixture(scope="module")
def problem():
    """GPs fitted to a 2-D function with one interior minimum and a slope to a corner.

    Returns the GP of ``fit_gp`` (learned noise) and one with a known noise variance of
    1e-6, the points, the values and the box.
    """
    bounds = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64)
    X = latin_hypercube(12, bounds, seed=3)
    y = ((X - torch.tensor([0.3, 0.6], dtype=torch.float64)) ** 2).sum(-1) + 0.3 * X[:, 0]
    known = SingleTaskGP(
        X,
        y.unsqueeze(-1),
        train_Yvar=torch.full_like(y, 1e-6).unsqueeze(-1),
        covar_module=ScaleKernel(MaternKernel(nu=2.5, ard_num_dims=2)),
        input_transform=Normalize(d=2, bounds=bounds),
        outcome_transform=Standardize(m=1),
    )
    fit_gpytorch_mll(ExactMarginalLogLikelihood(known.likelihood, known))
    known.eval()
    return {"learned": fit_gp(X, y, bounds).model, "known": known}, X, y, bounds


def arguments(cls, model, X, y):
    """Keyword arguments for ``cls``: minimisation of ``y`` wherever the class asks."""
    known = {
        "model": model,
        "best_f": float(y.min()),
        "maximize": False,
        "beta": 4.0,
        "weights": torch.ones(1, dtype=torch.float64),  # q = 1
        "X_observed": X,
        # Feasible where the objective is below its median: a region, not the whole box.
        "constraints": {0: (None, float(y.median()))},
        **OVERRIDES.get(cls.__name__, {}),
    }
    kwargs = {}
    for name, parameter in inspect.signature(cls.__init__).parameters.items():
        if name == "self" or parameter.kind in (parameter.VAR_KEYWORD, parameter.VAR_POSITIONAL):
            continue
        if name in known:
            kwargs[name] = known[name]
        elif parameter.default is parameter.empty:
            raise LookupError(f"{cls.__name__} needs {name!r}: add it to arguments()")
    return kwargs


def test_every_class_is_covered(problem):
    models, X, y, _ = problem
    assert len(CLASSES) >= 14  # BoTorch 0.16-0.18 have 14 concrete analytic classes
    for cls in CLASSES:
        if cls.__name__ not in SKIP:
            arguments(cls, models["learned"], X, y)  # raises for an unknown argument


@pytest.mark.filterwarnings("ignore::botorch.exceptions.warnings.NumericsWarning")
@pytest.mark.parametrize("cls", CLASSES, ids=lambda cls: cls.__name__)
def test_ga_maximises_every_analytic_acquisition(problem, cls):
    if cls.__name__ in SKIP:
        pytest.skip(SKIP[cls.__name__])
    models, X, y, bounds = problem
    model = models["known" if cls.__name__ in KNOWN_NOISE else "learned"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumericsWarning)
        acq = cls(**arguments(cls, model, X, y))
    # The fast path gives what the model gives, wherever the GA would use it.
    Z = latin_hypercube(256, bounds, seed=8).unsqueeze(1)
    own = acq.model  # the GP, or for the noisy EIs the GP of their fantasies
    with torch.no_grad():
        exact = acq(Z)
        with _fast_moments(acq, q=1):
            fast = acq(Z)
    assert acq.model is own  # restored
    assert torch.allclose(fast, exact, rtol=1e-8, atol=1e-10), cls.__name__
    # The GA's point is at least as good as the best of a dense sample of the box, up to
    # 0.1 % of the acquisition's range over that sample.
    candidate, value = optimize_acqf_ga(acq, bounds, q=1, seed=0)
    assert candidate.shape == (1, 2)
    assert ((candidate >= bounds[0]) & (candidate <= bounds[1])).all()
    dense = latin_hypercube(4096, bounds, seed=9).unsqueeze(1)
    with torch.no_grad():
        sample = acq(dense)
        at_candidate = acq(candidate.unsqueeze(0))
    assert torch.isfinite(sample).any()
    finite = sample[torch.isfinite(sample)]
    tolerance = 1e-3 * float(finite.max() - finite.min())
    assert float(at_candidate) == pytest.approx(float(value), rel=1e-9, abs=1e-12)
    assert float(at_candidate) >= float(finite.max()) - tolerance, cls.__name__


@pytest.mark.parametrize(
    "cls",
    __import__("wm_bo.bo.fast_posterior", fromlist=["x"]).FAST_MC_ACQUISITIONS,
    ids=lambda c: c.__name__,
)
def test_monte_carlo_fast_path_matches_the_model_with_pending_points(problem, cls):
    from botorch.acquisition.objective import GenericMCObjective
    from botorch.sampling import SobolQMCNormalSampler

    models, X, y, bounds = problem
    model = models["learned"]
    options = {"best_f": -float(y.min()), "beta": 4.0, "tau": 1e-3}
    names = inspect.signature(cls.__init__).parameters
    acq = cls(
        model,
        sampler=SobolQMCNormalSampler(sample_shape=torch.Size([64]), seed=5),
        objective=GenericMCObjective(lambda s, X=None: -s[..., 0]),  # minimisation
        **{k: v for k, v in options.items() if k in names},
    )
    for pending in (None, latin_hypercube(2, bounds, seed=11)):
        acq.set_X_pending(pending)
        for q in (1, 3):
            Z = latin_hypercube(40 * q, bounds, seed=12 + q).reshape(40, q, 2)
            Z.requires_grad_(True)
            exact = acq(Z)
            (g_exact,) = torch.autograd.grad(exact.sum(), Z)
            with _fast_moments(acq, q=q):
                assert type(acq.model).__name__ == "CachedMoments"  # the fast path is taken
                fast = acq(Z)
                (g_fast,) = torch.autograd.grad(fast.sum(), Z)
            assert acq.model is model  # restored
            assert torch.allclose(fast, exact, rtol=1e-6, atol=1e-9), (cls.__name__, q)
            assert torch.allclose(g_fast, g_exact, rtol=1e-4, atol=1e-7), (cls.__name__, q)
    # And through the GA: sequential greedy with the fast path gives an in-box batch.
    acq.set_X_pending(None)
    candidates, values = optimize_acqf_ga(acq, bounds, q=2, seed=0)
    assert candidates.shape == (2, 2) and torch.isfinite(values).all()
    assert ((candidates >= bounds[0]) & (candidates <= bounds[1])).all()
