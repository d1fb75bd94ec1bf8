"""The built wheel, installed into a fresh venv, works outside the checkout.

The wheel is built from a copy of the package's files (so the checkout gets no ``build/``),
offline (``--no-build-isolation``: the setuptools of this environment, a dev dependency).
The fresh venv gets wm-bo from the wheel only; its dependencies (torch, MuJoCo, ...) come
from this environment through a ``.pth`` line, which adds their folder to ``sys.path``
without running this environment's own ``.pth`` files, so the editable wm-bo installed here
stays invisible there.
"""

import json
import os
import shutil
import site
import subprocess
import sys
from pathlib import Path

import pytest

import wm_bo

REPO = Path(__file__).resolve().parents[1]
# What `pip wheel .` reads: the project file, the readme it names, the package and the
# configs that wm_bo/configs links to.
SOURCES = ("pyproject.toml", "README.md", "wm_bo", "configs")


def run(*args, **kw):
    """Run a command; its output is part of the failure message."""
    done = subprocess.run([str(a) for a in args], capture_output=True, text=True, **kw)
    assert done.returncode == 0, f"{args}: {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """A fresh venv with the wheel installed; returns its ``bin`` folder and a clean env."""
    tmp = tmp_path_factory.mktemp("package")
    src = tmp / "src"
    src.mkdir()
    ignore = shutil.ignore_patterns("__pycache__", "*.egg-info", "build")
    for name in SOURCES:
        path = REPO / name
        if path.is_dir():
            shutil.copytree(path, src / name, symlinks=True, ignore=ignore)
        else:
            shutil.copy2(path, src / name)
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check"]
    run(*pip, "wheel", "-q", "--no-deps", "--no-build-isolation", "--no-index", "-w", tmp, src)
    (wheel,) = tmp.glob("wm_bo-*.whl")
    venv = tmp / "venv"
    run(sys.executable, "-m", "venv", "--without-pip", venv)
    python = venv / "bin" / "python"
    run(*pip, "--python", python, "install", "-q", "--no-deps", "--no-index", wheel)
    purelib = run(python, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])")
    deps = "\n".join(site.getsitepackages())
    (Path(purelib.stdout.strip()) / "wm_bo_test_dependencies.pth").write_text(deps + "\n")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    elsewhere = tmp / "elsewhere"  # no configs/, no wm_bo/ next to it
    elsewhere.mkdir()
    return venv / "bin", {"env": env, "cwd": elsewhere}


@pytest.mark.slow
def test_the_wheel_runs_outside_the_checkout(installed):
    bin_dir, kw = installed
    where = run(bin_dir / "python", "-c", "import wm_bo; print(wm_bo.__file__)", **kw)
    assert Path(where.stdout.strip()).is_relative_to(bin_dir.parent)  # not the checkout's
    assert run(bin_dir / "wm-bo", "--version", **kw).stdout.strip() == (
        f"wm-bo {wm_bo.__version__}"
    )
    help_text = " ".join(run(bin_dir / "wm-bo", "--help", **kw).stdout.split())
    assert "by Bayesian optimisation" in help_text and "optimize" in help_text
    assert "--configs" in run(bin_dir / "wm-bo", "reproduce", "--help", **kw).stdout
    # reproduce's configs come with the package, and every one of them loads.
    check = (
        "from wm_bo.experiment.config import load_config\n"
        "from wm_bo.experiment.paper import STUDIES, default_configs_dir\n"
        "configs = default_configs_dir()\n"
        "for runs in STUDIES.values():\n"
        "    for case in runs.values():\n"
        "        load_config(configs / f'{case}.toml')\n"
        "print(configs)\n"
    )
    configs = Path(run(bin_dir / "python", "-c", check, **kw).stdout.strip())
    assert configs.is_relative_to(bin_dir.parent)
    # A smoke run of the packaged smoke config, from a folder outside the checkout, by its name.
    run(bin_dir / "wm-bo", "optimize", "smoke.toml", "--out", "run", "--quiet", **kw)
    summary = json.loads((kw["cwd"] / "run" / "summary.json").read_text())
    assert summary["complete"] and summary["n_evaluations"] == 8  # the standard, 4 LHS, 3 EI
    assert summary["best"]["objective_mm"] > 0
    # The built-in methods' presets are package data too: a study's catalogue loads from it.
    presets = "from wm_bo.experiment.methods import METHODS; print(list(METHODS))"
    from wm_bo.experiment.methods import METHODS

    assert run(bin_dir / "python", "-c", presets, **kw).stdout.strip() == str(list(METHODS))
    # So are the studies, which `wm-bo study NAME` finds.
    studies = (
        "from wm_bo.experiment.config_file import find_config\n"
        "from wm_bo.experiment.study import load_study\n"
        "print(load_study(find_config('quick.toml', 'study', 'studies')).name)\n"
    )
    assert run(bin_dir / "python", "-c", studies, **kw).stdout.strip() == "quick"
    # So is the held-out benchmark's split: its problems' functions resolve from the wheel.
    suite = (
        "from wm_bo.experiment.benchmark_suite import default_split, levy9_shift\n"
        "print(len(default_split().problems), levy9_shift.dim)"
    )
    assert run(bin_dir / "python", "-c", suite, **kw).stdout.split() == ["30", "9"]
