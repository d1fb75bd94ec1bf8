"""The fast posterior's one entry point: which acquisitions it takes, and its switch."""

import pytest
import torch
from botorch.acquisition import ExpectedImprovement, qExpectedImprovement
from botorch.acquisition.logei import qLogNoisyExpectedImprovement

from wm_bo.bo import fit_gp, latin_hypercube
from wm_bo.bo.fast_posterior import CachedMoments, fast_posterior, set_fast_posterior


@pytest.fixture(scope="module")
def model():
    bounds = torch.tensor([[0.0, 0.0], [1.0, 1.0]], dtype=torch.float64)
    X = latin_hypercube(12, bounds, seed=3)
    y = (X - 0.4).pow(2).sum(-1) + 0.2 * torch.sin(6 * X[:, 0])
    return fit_gp(X, y, bounds).model


@pytest.fixture
def points():
    return torch.rand(50, 1, 2, dtype=torch.float64, generator=torch.Generator().manual_seed(1))


def test_an_accepted_acquisition_runs_on_the_stand_in_with_botorchs_values(model, points):
    acq = ExpectedImprovement(model, best_f=0.05, maximize=False)
    exact = acq(points)
    with fast_posterior(acq, q=1):
        assert isinstance(acq.model, CachedMoments)
        fast = acq(points)
    assert acq.model is model  # restored
    torch.testing.assert_close(fast, exact, rtol=1e-9, atol=1e-12)


def test_an_acquisition_outside_its_list_runs_on_botorchs_own_path(model, points):
    acq = qLogNoisyExpectedImprovement(model, X_baseline=model.train_inputs[0])
    with fast_posterior(acq, q=1):
        assert acq.model is model


def test_the_switch_turns_it_off_for_the_process(model, points):
    acq = qExpectedImprovement(model, best_f=-0.05)
    set_fast_posterior(False)
    try:
        with fast_posterior(acq, q=1):
            assert acq.model is model
    finally:
        set_fast_posterior(True)
    with fast_posterior(acq, q=1):
        assert isinstance(acq.model, CachedMoments)
