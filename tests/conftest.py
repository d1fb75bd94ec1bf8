"""Fixtures shared by the fault and Dask tests."""

import procs
import pytest

from wm_bo.experiment.config import load_config
from wm_bo.experiment.runner import run_optimization


@pytest.fixture(scope="session")
def reference_run(tmp_path_factory):
    """The same study, serial and uninterrupted: its folder."""
    tmp = tmp_path_factory.mktemp("reference")
    out = tmp / "run"
    run_optimization(load_config(procs.fault_config(tmp / "c.toml", "serial")), out, progress=False)
    assert procs.rows(out) == procs.N_ROWS
    return out


@pytest.fixture(scope="session")
def reference(reference_run):
    """Its history, timing columns aside."""
    return procs.history(reference_run)
