from pathlib import Path

import pytest

from wm_bo.experiment.config import load_config
from wm_bo.experiment.runner import run_optimization

REPO = Path(__file__).resolve().parents[2]
SMOKE = REPO / "configs" / "smoke.toml"


@pytest.fixture(scope="session")
def smoke_config():
    return load_config(SMOKE)


@pytest.fixture(scope="session")
def smoke_run(smoke_config, tmp_path_factory):
    """An uninterrupted smoke case study (real simulations and GP fits)."""
    out = tmp_path_factory.mktemp("smoke") / "run"
    summary = run_optimization(smoke_config, out, progress=False)
    return out, summary
