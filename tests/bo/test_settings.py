"""BOSettings: its defaults per schema version, its fingerprint, its validator, and minimize."""

import dataclasses

import pytest
import torch
from botorch.test_functions import Branin

from wm_bo.bo import BOSettings, GAOptions, GPOptions, TrustRegion, minimize, settings_from_table
from wm_bo.bo.initial import latin_hypercube
from wm_bo.bo.seeds import derive_seed
from wm_bo.bo.settings import SETTINGS_SCHEMA
from wm_bo.bo.validation import SettingsError

BRANIN = Branin().to(torch.float64)

# The defaults of schema 2, written out. A default that changes fails here: it is a new
# schema version, with a migration of the runs written under this one. (Two options that lost
# their experiments, composite and input_warping, off by default, were removed from it; a
# record that sets one is refused.)
SCHEMA_2_DEFAULTS = {
    "acquisition": "ei",
    "acquisition_options": {},
    "q": 1,
    "initial_design": "lhs",
    "failure_policy": "worst",
    "optimizer": "ga",
    "trust_region": False,
    "batch_strategy": "mc",
    "ga": {},
    "gp": {},
}
SCHEMA_2_GA = {
    "population_size": None,
    "elite_count": None,
    "crossover_fraction": 0.8,
    "mutation_scale": 1.0,
    "mutation_shrink": 1.0,
    "max_generations": None,
    "max_stall_generations": None,
    "function_tolerance": 1e-6,
    "polish": True,
}
SCHEMA_2_GP = {
    "prior": "gamma",
    "noise_floor": 1e-4,
    "max_iter": 100,
    "ftol": 1e-6,
    "warm_start": None,
    "log_outcome": False,
    "winsorize": False,
    "nu": 2.5,
}


def test_the_defaults_are_schema_2s():
    assert SETTINGS_SCHEMA == 2
    table = BOSettings(3, 4).to_table()
    assert table == {"n_init": 3, "n_iter": 4, **SCHEMA_2_DEFAULTS}
    assert dataclasses.asdict(GAOptions()) == SCHEMA_2_GA
    assert dataclasses.asdict(GPOptions()) == SCHEMA_2_GP


def test_the_fingerprint_holds_the_budget_and_what_differs_from_the_defaults():
    assert BOSettings(3, 4).fingerprint() == {"n_init": 3, "n_iter": 4}
    # A default asked for by name runs as its absence does, and is recorded as it.
    explicit = BOSettings(
        3,
        4,
        acquisition="ei",
        trust_region=False,
        ga={"crossover_fraction": 0.8},
        gp={"nu": 2.5, "prior": "gamma"},
        batch_strategy="mc",
    )
    assert explicit.fingerprint() == {"n_init": 3, "n_iter": 4}
    # Options that the run resolves alike have one fingerprint: a warm start asked for by
    # name under the default prior (which warm-starts anyway).
    assert BOSettings(3, 4, gp={"warm_start": True}).fingerprint() == {"n_init": 3, "n_iter": 4}
    changed = BOSettings(
        3,
        4,
        acquisition="logei",
        initial_design="centre",
        trust_region=TrustRegion(failure_tolerance=4),
        gp=GPOptions(winsorize=True),
    )
    assert changed.fingerprint() == {
        "n_init": 3,
        "n_iter": 4,
        "acquisition": "logei",
        "initial_design": "centre",
        "trust_region": {"failure_tolerance": 4},
        "gp": {"winsorize": True},
    }
    assert BOSettings(3, 4, trust_region=True).fingerprint()["trust_region"] is True


def test_replace_merges_option_tables_and_keeps_the_rest():
    base = BOSettings(3, 4, gp={"winsorize": True}, ga={"polish": False})
    changed = base.replace(gp={"nu": 1.5}, n_iter=9)
    assert changed.gp == {"winsorize": True, "nu": 1.5} and changed.ga == {"polish": False}
    assert changed.n_iter == 9 and base.n_iter == 4
    assert base.replace(gp=GPOptions(nu=0.5)).gp_options == GPOptions(nu=0.5)


def test_a_table_round_trips_and_a_bad_one_names_its_field():
    settings, extra = settings_from_table(
        {"n_init": 3, "n_iter": 4, "acquisition": "lb", "acquisition_options": {"A": 3.0}},
        dim=2,
    )
    assert extra == {} and settings.acquisition_options == {"A": 3.0}
    again, _ = settings_from_table(settings.to_table(), dim=2)
    assert again.fingerprint() == settings.fingerprint()
    for table, words in (
        ({"n_init": 3}, "bo.n_iter is missing"),
        ({"n_init": 3, "n_iter": 1, "initial_design": "sobol"}, "bo.initial_design"),
        ({"n_init": 3, "n_iter": 1, "gp": {"nu": 2.0}}, "bo.gp"),
        ({"n_init": 3, "n_iter": 1, "acq_options": {}}, "bo.acq_options"),
    ):
        with pytest.raises(SettingsError, match=words) as err:
            settings_from_table(table, dim=2)
        assert "\n" not in str(err.value)
    # A study's method has no budget of its own.
    method, _ = settings_from_table({"acquisition": "logei"}, "methods.m", dim=2, budget=False)
    assert (method.n_init, method.n_iter, method.acquisition) == (1, 0, "logei")


def test_minimize_with_settings_is_minimize_with_their_fields():
    fields = {"n_init": 5, "n_iter": 3, "acquisition": "logei", "gp": {"winsorize": True}}
    by_fields = minimize(BRANIN, BRANIN.bounds, seed=4, **fields)
    by_settings = minimize(BRANIN, BRANIN.bounds, BOSettings(**fields), seed=4)
    assert torch.equal(by_fields.X, by_settings.X) and torch.equal(by_fields.y, by_settings.y)
    # Keywords change the given settings.
    longer = minimize(BRANIN, BRANIN.bounds, BOSettings(**fields), seed=4, n_iter=4)
    assert torch.equal(longer.X[:8], by_settings.X) and len(longer.y) == 9


def test_the_centre_design_is_the_box_centre_then_the_seeded_lhs():
    seed, n_init = 2, 5
    result = minimize(
        BRANIN, BRANIN.bounds, seed=seed, n_init=n_init, n_iter=0, initial_design="centre"
    )
    assert torch.equal(result.X[0], BRANIN.bounds.mean(dim=0))
    lhs = latin_hypercube(n_init, BRANIN.bounds, seed=derive_seed(seed, 0))
    assert torch.allclose(result.X[1:], lhs[1:], rtol=0, atol=1e-12)
    # The same as giving the centre as a design of one's own.
    own = minimize(BRANIN, BRANIN.bounds, seed=seed, n_init=n_init, n_iter=0, X_init=result.X[:1])
    assert torch.equal(own.X, result.X)


def test_an_old_keyword_names_its_new_name():
    with pytest.raises(TypeError, match="acq_options is now acquisition_options"):
        minimize(BRANIN, BRANIN.bounds, n_init=3, n_iter=0, acq_options={"A": 2.0})
    with pytest.raises(TypeError, match="gp_options is now gp"):
        minimize(BRANIN, BRANIN.bounds, n_init=3, n_iter=0, gp_options={})


def test_a_batch_size_and_a_callable_are_fingerprinted_as_what_they_are():
    assert BOSettings(3, 4, q=2).fingerprint()["q"] == 2

    def my_optimizer(acq_function, bounds, q, *, seed):  # pragma: no cover - never called
        raise AssertionError

    named = BOSettings(3, 4, optimizer=my_optimizer).fingerprint()["optimizer"]
    assert named.endswith(
        ":test_a_batch_size_and_a_callable_are_fingerprinted_as_what_they_are.<locals>.my_optimizer"
    )
