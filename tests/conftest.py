"""Fixtures shared by the fault and Dask tests."""

import procs
import pytest

from wm_bo.experiment.config import load_config
from wm_bo.experiment.runner import run_optimization


def _reference_run(tmp_path_factory, duration):
    tmp = tmp_path_factory.mktemp("reference")
    out = tmp / "run"
    config = procs.fault_config(tmp / "c.toml", "serial", duration=duration)
    run_optimization(load_config(config), out, progress=False)
    assert procs.rows(out) == procs.N_ROWS
    return out


@pytest.fixture(scope="session")
def reference_run(tmp_path_factory):
    """The same study, serial and uninterrupted: its folder."""
    return _reference_run(tmp_path_factory, 200.0)


@pytest.fixture(scope="session")
def reference(reference_run):
    """Its history, timing columns aside."""
    return procs.history(reference_run)


@pytest.fixture(scope="session")
def short_run(tmp_path_factory):
    """The same study with ``procs.SHORT_S`` runs, serial and uninterrupted: its folder."""
    return _reference_run(tmp_path_factory, procs.SHORT_S)


@pytest.fixture(scope="session")
def short(short_run):
    """Its history, timing columns aside."""
    return procs.history(short_run)
