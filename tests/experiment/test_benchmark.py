"""The held-out benchmark: exact transforms, the suite and its split, and a study that runs it.

Every transformed function is evaluated at its stated optimiser (the optimal value, to 1e-9
of max(|f*|, 1)) and at random points of its box (none below it).
"""

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import tomllib
import torch

from wm_bo.experiment import benchmark_suite
from wm_bo.experiment.benchmark import (
    FAMILIES,
    SHIFT_FROM_CENTRE,
    TransformedFunction,
    box_of,
    known_optimum,
)
from wm_bo.experiment.benchmark_suite import default_split, load_split
from wm_bo.experiment.config import ConfigError
from wm_bo.experiment.problems import FunctionSpecError, function_problem
from wm_bo.experiment.study import load_study

REPO = Path(__file__).resolve().parents[2]
WM_BO = str(Path(sys.executable).with_name("wm-bo"))
FAMILY_DIMS = [(name, d) for name, f in FAMILIES.items() for d in (f.dims or (2, 5))]


def _scale(f):
    return max(abs(f.optimal_value), 1.0)


def _points(f, n=4096, seed=0):
    """``n`` uniform points of ``f``'s box."""
    lower, upper = box_of(f)
    u = torch.rand(n, f.dim, dtype=torch.float64, generator=torch.Generator().manual_seed(seed))
    return lower + u * (upper - lower)


def _check_exact(f):
    """At its optimiser, its optimal value; nowhere in its box lower."""
    (x,) = f.optimizers
    assert bool(((x >= f.bounds[0]) & (x <= f.bounds[1])).all())
    assert abs(float(f(x[None])[0]) - f.optimal_value) <= 1e-9 * _scale(f)
    values = f(_points(f))
    values = values[~values.isnan()]
    assert values.numel() > 0 and float(values.min()) >= f.optimal_value - 1e-12 * _scale(f)


# --- the families ----------------------------------------------------------------------------


@pytest.mark.parametrize(("name", "dim"), FAMILY_DIMS)
def test_each_family_s_optimum_is_botorch_s_polished(name, dim):
    f = FAMILIES[name].make(dim)
    x, value = known_optimum(name, dim)
    assert value == pytest.approx(float(f(torch.tensor([x], dtype=torch.float64))[0]), abs=0)
    stated = f._optimal_value
    if stated is not None:  # BoTorch states it to about six digits
        assert abs(value - stated) <= 1e-4 * max(abs(stated), 1)
    if getattr(f, "_optimizers", None):  # polishing never makes it worse
        assert value <= float(f(f.optimizers[:1])[0])
    assert float(f(_points(f)).min()) >= value - 1e-12 * max(abs(value), 1)


@pytest.mark.parametrize("name", [n for n, f in FAMILIES.items() if f.whole_space])
def test_a_whole_space_family_is_lowest_at_its_optimum_far_outside_its_box(name):
    spec = FAMILIES[name]
    dim = (spec.dims or (3,))[0]
    lower, upper = box_of(spec.make(dim))
    centre, half = (lower + upper) / 2, (upper - lower) / 2
    wide = [(float(c - 5 * h), float(c + 5 * h)) for c, h in zip(centre, half, strict=True)]
    f = spec.make(dim, wide)
    _, value = known_optimum(name, dim)
    assert float(f(_points(f, 20_000)).min()) >= value - 1e-12 * max(abs(value), 1)


# --- each transform --------------------------------------------------------------------------

CHAINS = [
    ("branin", 2, ["shift"]),
    ("hartmann", 6, ["permute"]),
    ("hartmann", 3, ["mirror"]),
    ("hartmann", 6, ["rotate"]),
    ("styblinski_tang", 5, ["rotate"]),
    ("levy", 4, ["inert:3"]),
    ("michalewicz", 5, ["fail:0.2"]),
    ("ackley", 6, ["shift", "rotate", "inert:2", "permute", "mirror"]),
    ("rosenbrock", 4, ["shift", "fail:0.1", "mirror", "permute"]),
]


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(("name", "dim", "transforms"), CHAINS, ids=lambda c: str(c))
def test_a_transformed_function_takes_its_optimal_value_at_its_optimiser(
    name, dim, transforms, seed
):
    f = TransformedFunction(name, dim, transforms, seed)
    assert f.optimal_value == known_optimum(name, dim)[1]
    _check_exact(f)


def test_shift_moves_the_optimiser_off_the_centre_and_keeps_the_box():
    base = FAMILIES["levy"].make(9)
    for seed in range(5):
        f = TransformedFunction("levy", 9, ["shift"], seed)
        assert torch.equal(f.bounds, base.bounds)
        away = ((f.optimizers[0] - f.bounds[0]) / (f.bounds[1] - f.bounds[0]) - 0.5).abs()
        low, high = SHIFT_FROM_CENTRE
        assert bool(((away >= low - 1e-12) & (away <= high + 1e-12)).all())


def test_permute_and_mirror_are_the_function_at_the_moved_point():
    base = FAMILIES["hartmann"].make(6)
    f = TransformedFunction("hartmann", 6, ["permute", "mirror"], 3)
    permute, mirror = f.steps
    order = permute.matrix.argmax(dim=0)  # new variable j is old order[j]
    assert sorted(order.tolist()) == list(range(6)) and order.tolist() != list(range(6))
    flipped = mirror.matrix.diagonal() < 0
    assert flipped.any()
    Y = _points(f, 64)
    Z = torch.where(flipped, 1 - Y, Y)  # Hartmann's box is [0, 1]^6
    X = torch.empty_like(Z)
    X[:, order] = Z
    assert torch.allclose(f(Y), base(X), rtol=0, atol=1e-12)


def test_rotate_is_orthogonal_in_box_scaled_coordinates():
    f = TransformedFunction("six_hump_camel", 2, ["rotate"], 0)
    (step,) = f.steps
    half = (f.bounds[1] - f.bounds[0]) / 2
    q = torch.diag(1 / half) @ step.matrix @ torch.diag(half)
    assert torch.allclose(q @ q.T, torch.eye(2, dtype=torch.float64), atol=1e-12)
    assert not torch.allclose(q.abs(), torch.eye(2, dtype=torch.float64), atol=1e-3)


def test_inert_variables_change_nothing():
    f = TransformedFunction("branin", 2, ["inert:4"], 0)
    assert f.dim == 6 and f.bounds[:, 2:].tolist() == [[0.0] * 4, [1.0] * 4]
    Y = _points(f, 256)
    moved = Y.clone()
    moved[:, 2:] = torch.rand(256, 4, dtype=torch.float64)
    assert torch.equal(f(Y), f(moved))


def test_a_failure_region_has_its_share_and_misses_the_optimiser():
    for seed in range(4):
        f = TransformedFunction("hartmann", 6, ["fail:0.2"], seed)
        failed = f(_points(f, 20_000, seed)).isnan().float().mean().item()
        assert abs(failed - 0.2) < 4 * math.sqrt(0.2 * 0.8 / 20_000)
        assert not math.isnan(float(f(f.optimizers)[0]))


def test_chains_whose_optimum_would_not_be_known_are_refused():
    with pytest.raises(ValueError, match="no shift or rotate"):
        TransformedFunction("michalewicz", 5, ["rotate"])
    with pytest.raises(ValueError, match="after fail"):
        TransformedFunction("levy", 4, ["fail:0.2", "shift"])
    with pytest.raises(ValueError, match="0 < share < 0.25"):
        TransformedFunction("levy", 4, ["fail:0.3"])
    with pytest.raises(ValueError, match="allowed: inert:<int>"):
        TransformedFunction("levy", 4, ["inert:two"])
    with pytest.raises(ValueError, match="not known; allowed: shift"):
        TransformedFunction("levy", 4, ["twist"])
    with pytest.raises(ValueError, match="no known optimum in 4"):
        TransformedFunction("hartmann", 4)


def test_a_chain_is_the_same_for_the_same_seed_and_another_for_another():
    X = _points(FAMILIES["levy"].make(5), 32)
    a, b, c = (TransformedFunction("levy", 5, ["shift", "rotate"], s) for s in (7, 7, 8))
    assert torch.equal(a(X), b(X)) and not torch.equal(a(X), c(X))


# --- the suite and its split -----------------------------------------------------------------

SPLIT = default_split()
TEST_FUNCTIONS = [p for p in SPLIT.problems if not p.is_washer]


@pytest.mark.parametrize("problem", TEST_FUNCTIONS, ids=lambda p: p.name)
def test_every_suite_problem_is_exact_and_follows_the_budget_rule(problem):
    f = problem.function()
    _check_exact(f)
    assert f.dim == problem.d and (problem.n_init, problem.n_iter) == SPLIT.rule_budget(f.dim)
    assert getattr(benchmark_suite, problem.name) is benchmark_suite.suite_function(problem.name)


def test_the_suite_spans_the_families_dimensions_and_both_sets():
    families = {p.family for p in SPLIT.problems}
    assert len(SPLIT.problems) >= 24 and len(families - {"washer"}) >= 8
    assert {p.d for p in TEST_FUNCTIONS} >= {2, 12} and all(2 <= p.d <= 12 for p in SPLIT.problems)
    assert {"branin", "hartmann", "levy"} <= set(SPLIT.tuning)
    assert families == set(SPLIT.tuning) | set(SPLIT.held_out)
    assert not set(SPLIT.tuning) & set(SPLIT.held_out)
    for name in ("tuning", "held_out"):
        assert len({p.family for p in SPLIT.of_set(name)}) >= 4
    assert len({p.name for p in SPLIT.problems}) == len(SPLIT.problems)
    assert SPLIT.rule["regret_floor"] == 1e-6 and SPLIT.rule["choose_on"] == "tuning"


def test_the_washer_problems_are_the_built_in_ones_with_a_best_known_value():
    best = json.loads((REPO / "results" / "best_known.json").read_text())
    washers = [p for p in SPLIT.problems if p.is_washer]
    assert {p.name for p in washers} == {"washer_5dv", "washer_9dv"}
    study = load_study(REPO / "configs" / "studies" / "benchmark.toml")
    for p in washers:
        built = next(q for q in study.problems if q.id == p.name)
        assert (built.n_init, built.n_iter, built.dim) == (p.n_init, p.n_iter, p.dim)
        assert p.name in best and p.set == "tuning"


def test_the_benchmark_study_lists_every_suite_problem_and_the_peers():
    raw = tomllib.loads((REPO / "configs" / "studies" / "benchmark.toml").read_text())
    assert raw["problems"] == {p.name: p.study_table() for p in SPLIT.problems}
    assert raw["seeds"] == 10
    peers = {"ax_default", "optuna_gp", "optuna_tpe", "botorch_qlognei", "cma_es", "random"}
    assert peers <= set(raw["methods"])
    study = load_study(REPO / "configs" / "studies" / "benchmark.toml")
    optima = {q.id: q.optimum for q in study.problems}
    assert all(optima[p.name] == p.function().optimal_value for p in TEST_FUNCTIONS)


def test_a_split_with_a_family_in_both_sets_is_refused(tmp_path):
    text = (REPO / "configs" / "benchmark" / "split.toml").read_text()
    path = tmp_path / "split.toml"
    path.write_text(text.replace("held_out = [\n", 'held_out = [\n    "levy",\n', 1))
    with pytest.raises(ConfigError, match="in both sets"):
        load_split(path)


def test_a_study_names_a_suite_problem_that_does_not_exist_as_bad_input():
    with pytest.raises(FunctionSpecError, match="has no attribute 'levy99'"):
        function_problem("x", "wm_bo.experiment.benchmark_suite:levy99", 5, 5)


# --- a study of it ---------------------------------------------------------------------------


def test_the_quick_benchmark_study_runs_and_reports(tmp_path):
    study = REPO / "configs" / "studies" / "benchmark_quick.toml"
    out = tmp_path / "out"
    done = subprocess.run(
        [WM_BO, "study", str(study), "--out", str(out), "--quiet"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 8 and runs["complete"].all()  # 2 problems x 2 methods x 2 seeds
    assert set(runs["problem"]) == {"hartmann6_perm_fail", "six_hump_camel2_shift_rotate"}
    assert (runs["best_known_source"] == "known optimum").all() and (runs["regret"] > 0).all()
    report = (out / "REPORT.md").read_text()
    assert "hartmann6_perm_fail (6 variables" in report
    assert np.isfinite(runs["final_best"]).all()


def test_the_docs_suite_table_is_the_split_file():
    rows = re.findall(
        r"^\| `(\w+)` \| (\w+) \| (\d+) \| ([^|]+) \| (\d+) \+ (\d+) \| ([\w-]+) \|$",
        (REPO / "docs" / "benchmark.md").read_text(),
        flags=re.M,
    )
    expected = [
        (
            p.name,
            p.family,
            str(p.d),
            ", ".join(p.transforms) or "none",
            str(p.n_init),
            str(p.n_iter),
            p.set.replace("_", "-"),
        )
        for p in SPLIT.problems
    ]
    assert [tuple(c.strip() for c in r) for r in rows] == expected
