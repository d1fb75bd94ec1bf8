import torch

from wm_bo.bo import latin_hypercube


def test_one_point_per_stratum_in_every_dimension():
    bounds = torch.tensor([[-5.0, 0.0, 100.0], [10.0, 1.0, 900.0]], dtype=torch.float64)
    n = 17
    X = latin_hypercube(n, bounds, seed=3)
    assert X.shape == (n, 3) and X.dtype == torch.float64
    unit = (X - bounds[0]) / (bounds[1] - bounds[0])
    assert ((unit >= 0) & (unit < 1)).all()
    strata = torch.floor(unit * n).long()
    for j in range(3):
        assert sorted(strata[:, j].tolist()) == list(range(n))


def test_seeded():
    bounds = torch.tensor([[0.0] * 4, [1.0] * 4], dtype=torch.float64)
    assert torch.equal(latin_hypercube(8, bounds, seed=1), latin_hypercube(8, bounds, seed=1))
    assert not torch.equal(latin_hypercube(8, bounds, seed=1), latin_hypercube(8, bounds, seed=2))
