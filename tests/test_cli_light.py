"""Bad input is answered before torch and MuJoCo load (seconds), and a config is found by name.

Each case runs ``main`` in a fresh interpreter, which then prints whether ``torch`` and
``mujoco`` were imported: a DV name, value or config key that is wrong gets its one
``error:`` line (exit status 2) without either.
"""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from wm_bo.experiment.config_file import find_config, packaged_configs_dir

REPO = Path(__file__).resolve().parents[1]
SMOKE = REPO / "configs" / "smoke.toml"
WRAPPER = (
    "import sys\n"
    "from wm_bo.cli import main\n"
    "rc = main(sys.argv[1:])\n"
    "print(rc, 'torch' in sys.modules, 'mujoco' in sys.modules)\n"
)


def run_main(*args, cwd=None):
    """``main(args)`` in a fresh interpreter: ``(stdout's last line, stderr)``."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    run = subprocess.run(
        [sys.executable, "-c", WRAPPER, *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        env=env,
        timeout=120,
    )
    return run.stdout.strip().splitlines()[-1], run.stderr


def smoke_with(tmp_path, old, new):
    text = SMOKE.read_text()
    assert old in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["simulate", "--set", "k=0.8"], ["--set k", "did you mean 'K'?", "allowed: W, K"]),
        (["simulate", "--set", "W=2000"], ["W=2000", "out of range", "[800, 1700] rpm"]),
        (["simulate", "--set", "W=fast"], ["W='fast'", "not a number"]),
        (["export", "--set", "Q=1"], ["--set Q", "unknown design variable"]),
    ],
)
def test_a_bad_design_variable_loads_neither_torch_nor_mujoco(args, words, tmp_path):
    out = tmp_path / ("m.xml" if args[0] == "export" else "out")
    last, err = run_main(*args, "--out", out)
    assert last == "2 False False", err
    (line,) = err.strip().splitlines()
    assert line.startswith("error: ")
    for word in words:
        assert word in line, line
    assert not out.exists()


@pytest.mark.parametrize(
    ("old", "new", "words"),
    [
        ("seed = 0\n", "seed = 0\nsed = 1\n", ["config.sed is not a known key", "'seed'"]),
        ('dvs = ["K"', 'dv = ["K"', ["design.dv is not a known key", "'dvs'"]),
        ('kind = "serial"', 'knd = "serial"', ["evaluator.knd is not a known key", "'kind'"]),
        ("[evaluator]", "[model]\ndamping_units = 'N.s/mm'\n[evaluator]", ["model.damping_units"]),
    ],
)
def test_a_bad_config_key_loads_neither_torch_nor_mujoco(old, new, words, tmp_path):
    config = smoke_with(tmp_path, old, new)
    last, err = run_main("optimize", config, "--out", tmp_path / "run")
    assert last == "2 False False", err
    (line,) = err.strip().splitlines()
    assert line.startswith(f"error: config {config}: ")
    for word in words:
        assert word in line, line
    assert not (tmp_path / "run").exists()


def test_a_missing_config_loads_neither_and_says_where_it_looked(tmp_path):
    last, err = run_main("optimize", "nosuch.toml", "--out", tmp_path / "run", cwd=tmp_path)
    assert last == "2 False False", err
    (line,) = err.strip().splitlines()
    assert "'nosuch.toml' is neither in the working folder" in line
    assert str(tmp_path) in line and str(packaged_configs_dir()) in line
    assert "smoke.toml" in line  # what is there instead


def test_a_bare_name_is_found_among_the_packaged_configs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    packaged = packaged_configs_dir()
    assert find_config("smoke.toml") == packaged / "smoke.toml"
    assert find_config("smoke") == packaged / "smoke.toml"
    assert find_config("quick.toml", "study", "studies") == packaged / "studies" / "quick.toml"
    # A file in the working folder comes first, and a path with a folder is itself.
    (tmp_path / "smoke.toml").write_text("")
    assert find_config("smoke.toml") == Path("smoke.toml")
    assert find_config("configs/other.toml") == Path("configs/other.toml")
    with pytest.raises(ValueError, match="study file 'case1_5dv_ei' is neither in the working"):
        find_config("case1_5dv_ei", "study", "studies")  # a config, not a study


def test_optimize_and_study_find_a_packaged_config_by_name(tmp_path):
    # The packaged file is found (the note says which); the command is then refused (a
    # --resume with nothing to resume, a seed the study lacks), so nothing is simulated.
    last, err = run_main("optimize", "smoke.toml", "--out", "run", "--resume", cwd=tmp_path)
    assert last.startswith("2 "), err
    assert f"using the packaged {packaged_configs_dir() / 'smoke.toml'}" in err
    assert "--resume: " in err
    last, err = run_main("study", "quick", "--out", "study", "--seeds", "7", cwd=tmp_path)
    assert last.startswith("2 "), err
    assert f"using the packaged {packaged_configs_dir() / 'studies' / 'quick.toml'}" in err
    assert "--seeds: seed 7 is not one of the study's" in err
