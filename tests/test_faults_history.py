"""Damaged files and second writers, with real files: a history torn by a power cut or
changed after it was written, a lost evaluation, two commands on one folder, the figures of a
killed run.

Each damaged folder is resumed through ``wm_bo.cli.main`` in this process (its exit status and
``stderr`` as a user sees them; the damage is in the files, not in a process), the second
writers as real processes beside the first. Histories are compared with a serial run of the
same config and seed.
"""

import contextlib
import io
import math
import time

import pandas as pd
import procs
import pytest
from procs import SHORT_S, SMOKE, fault_config

from wm_bo.cli import main
from wm_bo.experiment.store import RunStore, read_history, read_json

pytestmark = procs.linux_only


def _cli(*args):
    """``wm-bo ARGS`` in this process: ``(exit status, stderr)``."""
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        status = main([str(a) for a in args])
    return status, err.getvalue()


def _partial_copy(reference_out, out, n_rows):
    """A run folder as the reference run left it after ``n_rows`` rows."""
    out.mkdir()
    (out / "config.json").write_text((reference_out / "config.json").read_text())
    lines = (reference_out / "history.csv").read_text().splitlines(keepends=True)
    (out / "history.csv").write_text("".join(lines[: 1 + n_rows]))
    return out / "history.csv"


def _resumes_with_one_warning(config, out, expected, warning):
    """``--resume`` in ``out`` succeeds with one ``warning:`` line, and history ``expected``."""
    status, err = _cli("optimize", config, "--out", out, "--resume", "--quiet")
    assert status == 0, err
    warnings = [line for line in err.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 1 and warning in warnings[0], err
    pd.testing.assert_frame_equal(procs.history(out), expected)


@pytest.mark.parametrize("tear", ["cut", "nul"])
def test_a_torn_last_row_is_dropped_with_a_warning_and_redone(short_run, short, tmp_path, tear):
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, out, 5)
    text = path.read_text()
    last = text.rstrip("\n").rfind("\n") + 1
    cut = last + (len(text) - last) // 2
    # Power lost mid-write: the row is cut short, or (ext4 after a crash) its tail reads as
    # NUL bytes; either way the file's last line is not a row.
    torn = text[:cut] if tear == "cut" else text[:cut] + "\0" * (len(text) - cut)
    path.write_text(torn)
    _resumes_with_one_warning(config, out, short, "the last row (5) is torn")


@pytest.mark.parametrize("tear", ["empty", "cut", "nul"])
def test_a_torn_header_is_written_again_with_a_warning(short_run, short, tmp_path, tear):
    """Power lost as the run wrote its first line: no row was written, so nothing is lost."""
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, out, 0)
    header = path.read_bytes()
    cut = header[: len(header) // 2]
    torn = {"empty": b"", "cut": cut, "nul": cut + b"\0" * (len(header) - len(cut))}[tear]
    path.write_bytes(torn)
    _resumes_with_one_warning(config, out, short, "the header is torn")


def test_a_run_stopped_between_its_config_and_its_history_resumes(short_run, short, tmp_path):
    """Killed after config.json was written and before history.csv: nothing to lose."""
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    _partial_copy(short_run, out, 0).unlink()
    _resumes_with_one_warning(config, out, short, "is missing")


def test_another_runs_header_is_refused(short_run, tmp_path):
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, out, 0)
    path.write_text("iteration,phase,X1\n")
    status, err = _cli("optimize", config, "--out", out, "--resume")
    assert status == 2 and "has columns" in err, err


def test_a_torn_row_before_the_last_is_refused(short_run, tmp_path):
    out = tmp_path / "run"
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, out, 3)
    lines = path.read_text().splitlines(keepends=True)
    lines[1] = lines[1][:20] + "\n"
    path.write_text("".join(lines))
    status, err = _cli("optimize", config, "--out", out, "--resume")
    assert status == 2
    assert err.strip().splitlines() == [err.strip()] and "row 1 is not a row wm-bo wrote" in err


def _rewritten(run, out, n_rows, edit):
    """A run folder with ``run``'s first ``n_rows`` rows, passed through ``edit(records)`` and
    written as a run writes rows (each with its CRC): damage the CRC cannot see."""
    out.mkdir()
    (out / "config.json").write_text((run / "config.json").read_text())
    records = read_history(run / "history.csv").iloc[:n_rows].to_dict("records")
    store = RunStore(out, list(records[0]))
    store.start({})
    (out / "config.json").write_text((run / "config.json").read_text())
    for record in edit(records):
        store.append(record)
    return out


def _one_error_line(config, out):
    status, err = _cli("optimize", config, "--out", out, "--resume", "--quiet")
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def _replace(k, **cells):
    return lambda records: [{**r, **cells} if i == k else r for i, r in enumerate(records)]


@pytest.mark.parametrize("value", [math.nan, math.inf], ids=["nan", "inf"])
def test_an_ok_row_without_a_finite_objective_before_the_last_is_refused(
    short_run, tmp_path, value
):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    out = _rewritten(short_run, tmp_path / "run", 5, _replace(2, objective_mm=value))
    assert "row 3 is not a row wm-bo wrote (status ok" in _one_error_line(config, out)


def test_a_repeated_row_is_refused(short_run, tmp_path):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    twice = lambda records: [*records[:4], records[3], *records[4:]]  # noqa: E731
    out = _rewritten(short_run, tmp_path / "run", 5, twice)
    assert "row 5 is not a row wm-bo wrote (iteration 3 after 3)" in _one_error_line(config, out)


def test_a_row_outside_the_unit_box_is_refused(short_run, tmp_path):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    u = next(c for c in read_history(short_run / "history.csv").columns if c.startswith("u_"))
    out = _rewritten(short_run, tmp_path / "run", 5, _replace(2, **{u: 1.5}))
    assert f"{u} = 1.5 outside the unit box" in _one_error_line(config, out)


def test_a_changed_cell_fails_its_crc_and_is_refused(short_run, tmp_path):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    path = _partial_copy(short_run, tmp_path / "run", 5)
    lines = path.read_text().splitlines(keepends=True)
    cells = lines[3].split(",")
    cells[4] = repr(float(cells[4]) * 1.001)  # a DV's value, nowhere else checked
    lines[3] = ",".join(cells)
    path.write_text("".join(lines))
    assert "row 3 is not a row wm-bo wrote (its crc32 does not match" in _one_error_line(
        config, path.parent
    )


@pytest.mark.parametrize("reason", ["timeout: still running after 4 s", "worker lost: died"])
def test_an_evaluation_lost_to_a_fault_is_redone_on_resume(short_run, short, tmp_path, reason):
    # Not the design's doing: the row and the rows after it (proposed knowing it) are redone.
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    lost = _replace(3, status="failed", reason=reason, objective_mm=math.nan)
    out = _rewritten(short_run, tmp_path / "run", 6, lost)
    _resumes_with_one_warning(config, out, short, "row 4 was lost to a fault")


def test_a_history_without_its_first_row_is_refused(short_run, tmp_path):
    config = fault_config(tmp_path / "c.toml", "serial", SHORT_S)
    out = _rewritten(short_run, tmp_path / "run", 5, lambda records: records[1:])
    assert "row 1 is not a row wm-bo wrote (iteration 1 first)" in _one_error_line(config, out)


def _refused_in_use(args):
    status, _, err = procs.finish(procs.start(*args))
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and "is in use by wm-bo process" in lines[0], err


def test_a_second_simulate_into_a_folder_being_written_is_refused(tmp_path):
    # Seen: the second exited 0 with "wrote ...", then the first overwrote its files.
    out = tmp_path / "sim"
    first = procs.start("simulate", "--set", "K=0.7", "--duration", "1500", "--out", out)
    try:
        deadline = time.time() + 60
        while not (out / ".lock").exists() and time.time() < deadline:
            time.sleep(0.05)
        _refused_in_use(["simulate", "--set", "K=1.7", "--duration", "1", "--out", out])
        status, _, err = procs.finish(first)
    finally:
        if first.poll() is None:
            first.kill()
    assert status == 0, err
    assert read_json(out / "summary.json")["design"]["K"] == 0.7


def test_a_second_study_into_a_folder_being_written_is_refused(tmp_path):
    from wm_bo.experiment.store import run_lock

    study = tmp_path / "s.toml"
    study.write_text('name = "s"\nseeds = 1\n[problems.branin]\nmethods = ["random"]\n')
    out = tmp_path / "study"
    with run_lock(out):  # a study in progress holds its folder for as long as it runs
        _refused_in_use(["study", study, "--out", out, "--quick"])
        assert not (out / "study.json").exists()


def test_a_refused_resume_leaves_no_folder_behind(tmp_path):
    out = tmp_path / "new"
    status, err = _cli("optimize", SMOKE, "--out", out, "--resume")
    assert status == 2, err
    assert not out.exists()


@pytest.mark.parametrize("command", ["simulate", "optimize"])
def test_an_out_that_is_a_dangling_link_is_one_error_line(tmp_path, command):
    link = tmp_path / "dangling"
    link.symlink_to(tmp_path / "gone")
    args = ["simulate", "--duration", "1"] if command == "simulate" else ["optimize", SMOKE]
    status, err = _cli(*args, "--out", link)
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1, err
    assert lines[0].startswith("error: --out") and "symbolic link" in lines[0], err
    assert link.is_symlink() and not (tmp_path / "gone").exists()


@pytest.mark.parametrize("tear", ["cut", "nul"])
def test_figures_of_a_run_killed_mid_write_draw_its_whole_rows(short_run, tmp_path, tear):
    # The state after a power cut, before --resume: the figures of what is whole, and a
    # warning naming what was left out; the files as they were.
    out = tmp_path / "run"
    path = _partial_copy(short_run, out, 5)
    text = path.read_text()
    cut = len(text) - len(text.rstrip("\n").rsplit("\n", 1)[1]) // 2 - 1
    torn = text[:cut] + ("\0" * (len(text) - cut) if tear == "nul" else "")
    path.write_text(torn)
    status, err = _cli("figures", out)
    assert status == 0, err
    assert "warning:" in err and "the last row (5) is torn" in err and "left out" in err, err
    assert (out / "figures" / "convergence.png").stat().st_size > 0
    assert path.read_text() == torn


def test_figures_of_a_run_with_a_torn_config_is_one_error_line(short_run, tmp_path):
    out = tmp_path / "run"
    _partial_copy(short_run, out, 3)
    (out / "config.json").write_text((out / "config.json").read_text()[:40])
    status, err = _cli("figures", out)
    lines = err.strip().splitlines()
    assert status == 2 and len(lines) == 1 and "config.json cannot be read as JSON" in err, err
