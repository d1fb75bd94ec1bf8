"""Problems, methods and claims as data in a study file; imports in a study file and a config.

Bad input in any of them is one ``error:`` line and exit 2; an error of one's own code (a
problem whose constructor raises) is a traceback and exit 1; a run config's own acquisition
is never replaced silently.
"""

import contextlib
import io
import textwrap
from pathlib import Path

import pytest

from wm_bo.cli import main
from wm_bo.experiment.config import ConfigError, load_config
from wm_bo.experiment.store import read_history
from wm_bo.experiment.study import load_study, study_from_dict

REPO = Path(__file__).resolve().parents[2]

ACQ = """
from botorch.acquisition import UpperConfidenceBound
from wm_bo.bo import register_acquisition

@register_acquisition("lab_ucb_{tag}")
def lab_ucb(context, *, beta: float = 4.0):
    return UpperConfidenceBound(context.model, beta=beta, maximize=False)
"""

PROBLEMS = """
import torch
from botorch.test_functions.synthetic import SyntheticTestFunction

def bowl(X):
    return ((X - 0.3) ** 2).sum(-1)

class Broken(SyntheticTestFunction):
    dim = 2
    _optimal_value = 0.0

    def __init__(self):
        # The user's bug: BoTorch refuses this, and it is theirs to see (not bad input).
        super().__init__(bounds=[(0.0, 1.0)])

    def evaluate_true(self, X):
        return X.sum(-1)
"""


@pytest.fixture
def lab(tmp_path):
    """A package ``lab_<n>`` beside the study files (a fresh name per test: one process)."""
    tag = tmp_path.name.replace("-", "_")
    package = tmp_path / f"lab_{tag}"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "acq.py").write_text(ACQ.format(tag=tag))
    (package / "problems.py").write_text(PROBLEMS)
    return tmp_path, f"lab_{tag}", f"lab_ucb_{tag}"


def _cli(*args):
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = main([str(a) for a in args])
    return status, err.getvalue()


def _study(folder, text):
    path = folder / "s.toml"
    path.write_text(textwrap.dedent(text))
    return path


@pytest.mark.parametrize(
    ("body", "words"),
    [
        ('[methods.m]\nkind = "nope"\n', ["methods.m.kind = 'nope' is not known", "wmbo"]),
        ("[methods.m]\nq = 2\n", ["methods.m.kind is missing"]),
        ('[methods.m]\nkind = "wmbo"\nbeta = 2.0\n', ["methods.m.beta is not a known key"]),
        ('[methods.m]\nkind = "wmbo"\nacquisition = "pi"\n', ["methods.m.acquisition = 'pi'"]),
        ('[methods.m]\nkind = "random"\nq = 2\n', ["methods.m.q is not a known key"]),
        ('[methods.wmbo_ei]\nkind = "wmbo"\n', ["'wmbo_ei' is a built-in method"]),
        ('imports = ["no_such_module_x"]\n', ["imports: module 'no_such_module_x' cannot be"]),
        ('[[claims]]\nkind = "paired_faster"\na = "m"\nb = "x"\n', ["claims[0].b = 'x'"]),
    ],
)
def test_a_bad_method_import_or_claim_is_one_error_line(lab, body, words):
    folder, _, _ = lab
    text = 'name = "s"\nseeds = 1\n' + body
    text += '[methods.m]\nkind = "random"\n' if "[methods." not in body else ""
    text += "[problems.branin]\n"
    status, err = _cli("study", _study(folder, text), "--out", folder / "out", "--quick")
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    for w in words:
        assert w in lines[0], lines[0]
    assert not (folder / "out").exists()


@pytest.mark.parametrize(
    ("table", "words"),
    [
        ('function = "lab_X.problems:nope"', ["has no attribute 'nope'"]),
        ('function = "no_pkg_here.problems:bowl"', ["module 'no_pkg_here.problems' cannot be"]),
        ('function = "lab_X.problems"', ["is not 'package.module:attribute'"]),
        ('function = "lab_X.problems:bowl"', ["needs bounds"]),
        ('function = "lab_X.problems:bowl"\nbounds = [[1.0, 0.0]]', ["lower < upper"]),
    ],
)
def test_a_bad_function_problem_is_one_error_line(lab, table, words):
    folder, package, _ = lab
    table = table.replace("lab_X", package)
    text = f'name = "s"\nmethods = ["random"]\n[problems.mine]\n{table}\nn_init = 2\nn_iter = 1\n'
    with pytest.raises(ConfigError) as err:
        load_study(_study(folder, text))
    for w in words:
        assert w in str(err.value), err.value


def test_an_error_of_ones_own_problem_is_a_traceback_not_bad_input(lab):
    folder, package, _ = lab
    text = (
        f'name = "s"\nmethods = ["random"]\n[problems.broken]\n'
        f'function = "{package}.problems:Broken"\nn_init = 2\nn_iter = 1\n'
    )
    with pytest.raises(Exception) as err:  # noqa: PT011 - whatever BoTorch raises
        load_study(_study(folder, text))
    assert not isinstance(err.value, ConfigError)


def test_a_declared_method_and_function_problem_run_under_their_own_names(lab):
    folder, package, name = lab
    path = _study(
        folder,
        f"""
        name = "s"
        seeds = 1
        imports = ["{package}.acq"]
        [methods.ucb]
        kind = "wmbo"
        acquisition = "{name}"
        acquisition_options = {{ beta = 9.0 }}
        [methods.tpe_copy]
        kind = "random"
        description = "random search again"
        [problems.bowl2]
        function = "{package}.problems:bowl"
        bounds = [[0.0, 1.0], [0.0, 1.0]]
        n_init = 3
        n_iter = 2
        """,
    )
    study = load_study(path)
    assert study.methods["bowl2"] == ("ucb", "tpe_copy")
    assert study.catalog["ucb"].settings["acquisition_options"] == {"beta": 9.0}
    assert study.catalog["tpe_copy"].description == "random search again"
    out = folder / "out"
    status, err = _cli("study", path, "--out", out, "--jobs", "2", "--quiet")
    assert status == 0, err
    h = read_history(out / "runs" / "bowl2" / "ucb" / "seed_0" / "history.csv")
    assert list(h["acquisition"]) == ["", "", "", name, name]
    assert (out / "runs" / "bowl2" / "tpe_copy" / "seed_0" / "history.csv").exists()


def test_a_run_configs_own_acquisition_is_used_or_its_replacement_said(lab, tmp_path):
    folder, package, name = lab
    config = tmp_path / "own.toml"  # the smoke config, naming one's own acquisition
    text = (
        (REPO / "configs" / "smoke.toml")
        .read_text()
        .replace('acquisition = "ei"', f'acquisition = "{name}"')
        .replace("duration = 20.0", "duration = 2.0")
        .replace("seed = 0\n", f'seed = 0\nimports = ["{package}.acq"]\n')
    )
    assert name in text and "imports" in text
    config.write_text(text)
    # In optimize: the config's imports register the acquisition it names.
    status, err = _cli("optimize", config, "--out", tmp_path / "run", "--quiet")
    assert status == 0, err
    h = read_history(tmp_path / "run" / "history.csv")
    assert set(h.loc[h["phase"] == "infill", "acquisition"]) == {name}
    assert load_config(config).imports == (f"{package}.acq",)
    # In a study: wmbo_config runs it as it is; another wm-bo method replaces it, and says so.
    raw = {
        "name": "s",
        "seeds": 1,
        "problems": {"own": {"config": str(config), "methods": ["wmbo_config", "wmbo_ei"]}},
    }
    study = study_from_dict(raw, tmp_path)
    assert study.notes == (
        f"problems.own: method wmbo_ei runs acquisition = 'ei' in place of the run config's "
        f"'{name}'",
    )
    # Every setting a method replaces is named, not only the acquisition.
    raw["problems"]["own"]["methods"] = ["wmbo_logei_tr_centre_wins"]
    (note,) = study_from_dict(raw, tmp_path).notes
    for words in (
        "acquisition = 'logei'",
        "initial_design = 'centre' in place of the run config's 'lhs'",
        "trust_region = True in place of the run config's False",
        "gp = {'winsorize': True}",
    ):
        assert words in note, note
    out = tmp_path / "study"
    path = tmp_path / "s.toml"
    path.write_text(
        'name = "s"\nseeds = 1\n[problems.own]\nconfig = "own.toml"\n'
        'methods = ["wmbo_config", "wmbo_ei"]\n'
    )
    status, err = _cli("study", path, "--out", out, "--jobs", "1", "--quiet")
    assert status == 0, err
    assert "in place of the run config's" in err
    own = read_history(out / "runs" / "own" / "wmbo_config" / "seed_0" / "history.csv")
    assert set(own.loc[own["phase"] == "infill", "acquisition"]) == {name}
    ei = read_history(out / "runs" / "own" / "wmbo_ei" / "seed_0" / "history.csv")
    assert set(ei.loc[ei["phase"] == "infill", "acquisition"]) == {"ei"}
    assert "in place of the run config's" in (out / "REPORT.md").read_text()


def test_the_built_in_methods_are_the_presets_of_the_packaged_file():
    # A built-in method is a table of methods.toml, read as a study file's [methods.<id>]:
    # the same table declared in a study file gives the same method under its own id.
    from importlib import resources

    import tomllib

    from wm_bo.experiment.methods import METHODS, PRESETS, declared_method

    tables = tomllib.loads(resources.files("wm_bo.experiment").joinpath(PRESETS).read_text())
    assert list(tables) == list(METHODS)
    for method_id, table in tables.items():
        if table["kind"] != "wmbo":
            continue
        again = declared_method(f"{method_id}_again", table)
        built_in = METHODS[method_id]
        assert again.bo_settings(_own()) == built_in.bo_settings(_own())
        assert again.fingerprint() == {**built_in.fingerprint(), "id": f"{method_id}_again"}
    with pytest.raises(ConfigError, match="built-in method's id"):
        declared_method("wmbo_ei", {"kind": "wmbo"})


def _own():
    from wm_bo.bo import BOSettings

    return BOSettings(10, 20, gp={"nu": 1.5})
