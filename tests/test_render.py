"""``wm-bo render`` and ``wm-bo view``: the films' frames, the refusals, the shared replay."""

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import mujoco
import mujoco.viewer
import numpy as np
import pytest
from matplotlib import animation
from PIL import Image

import wm_bo.render as render_module
from wm_bo.cli import main
from wm_bo.render import magnified, view_run
from wm_bo.washer.parameters import DEFAULT_PARAMETERS
from wm_bo.washer.replay import replay
from wm_bo.washer.simulate import SimulationSettings

REPO = Path(__file__).resolve().parents[1]


def wm_bo(*args, gl="egl", display=None):
    """``wm-bo`` in a process of its own: MuJoCo reads ``MUJOCO_GL`` when it is imported."""
    env = {**os.environ, "MUJOCO_GL": gl}
    if display is not None:
        env.update(DISPLAY=display, WAYLAND_DISPLAY="")
    return subprocess.run(
        [sys.executable, "-m", "wm_bo.cli", *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
    )


def assert_one_line_error(stderr, *words):
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), stderr
    for word in words:
        assert word in lines[0], lines[0]


def frames(path):
    with Image.open(path) as im:
        out = []
        for k in range(im.n_frames):
            im.seek(k)
            out.append(np.asarray(im.convert("RGB")))
        return out, im.info["duration"]


SHORT = ("--duration", 3, "--fps", 10, "--window", "1:2")


@pytest.mark.parametrize(
    ("extra", "size", "columns"),
    [((), (160, 120), 1), (("--compare", "standard", "--set", "K=0.7"), (200, 100), 2)],
    ids=["design", "compare"],
)
def test_a_short_run_renders_a_gif_of_the_frames_and_size_asked(tmp_path, extra, size, columns):
    out = tmp_path / "films" / "tub.gif"  # the folder is made
    run = wm_bo("render", *SHORT, "--size", f"{size[0]}x{size[1]}", *extra, "--out", out)
    if run.returncode == 2 and "no OpenGL context" in run.stderr:
        pytest.skip(f"no EGL on this machine: {run.stderr.strip()}")
    assert run.returncode == 0, run.stderr
    assert "(10 frames)" in run.stdout
    images, duration = frames(out)
    assert len(images) == 10  # 1 s of simulated time at 10 frames per second
    assert all(image.shape == (size[1], size[0], 3) for image in images)
    assert duration == 100  # ms: played in real time
    assert not np.array_equal(images[0], images[-1])  # the tub and the cursor moved
    assert list(tmp_path.joinpath("films").iterdir()) == [out]  # no partial file left


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (("--window", "2:1"), "--window"),
        (("--window", "4"), "--window"),
        (("--window", "-1:2"), "--window"),
        (("--window", "0:5", "--duration", "1"), "--window"),  # past the run's end
        (("--magnify", "0"), "--magnify"),
        (("--magnify", "nan"), "--magnify"),
        (("--magnify", "x"), "--magnify"),
        (("--size", "160"), "--size"),
        (("--fps", "0"), "--fps"),
    ],
)
def test_a_bad_option_is_one_error_line_naming_it(args, option, tmp_path, capsys):
    try:
        status = main(["render", *args, "--out", str(tmp_path / "a.gif")])
    except SystemExit as exit_:  # argparse's: the value's form
        status = exit_.code
    assert status == 2
    assert_one_line_error(capsys.readouterr().err, option)
    assert not list(tmp_path.iterdir())


def test_an_mp4_without_ffmpeg_is_refused_before_any_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(animation.FFMpegWriter, "isAvailable", classmethod(lambda cls: False))
    monkeypatch.setattr(render_module, "simulate", None)  # would raise if a run were started
    assert main(["render", "--out", str(tmp_path / "a.mp4")]) == 2
    assert_one_line_error(capsys.readouterr().err, "--out", "ffmpeg", ".gif")


def test_an_mp4_of_an_odd_size_is_refused_before_any_run(tmp_path, capsys, monkeypatch):
    monkeypatch.setattr(animation.FFMpegWriter, "isAvailable", classmethod(lambda cls: True))
    monkeypatch.setattr(render_module, "simulate", None)
    assert main(["render", "--size", "161x120", "--out", str(tmp_path / "a.mp4")]) == 2
    assert_one_line_error(capsys.readouterr().err, "--size", "even")


def test_a_film_without_an_opengl_backend_is_one_error_line_naming_mujoco_gl(tmp_path):
    run = wm_bo("render", "--duration", 0.2, "--out", tmp_path / "a.gif", gl="disable")
    assert run.returncode == 2, run.stderr
    assert_one_line_error(run.stderr, "MUJOCO_GL=egl", "osmesa")
    assert not list(tmp_path.iterdir())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display check is X/Wayland")
def test_view_without_a_display_is_one_error_line(monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(render_module, "simulate", None)  # refused before any run
    assert main(["view", "--duration", "1"]) == 2
    assert_one_line_error(capsys.readouterr().err, "display", "wm-bo render")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the display check is X/Wayland")
def test_view_on_a_display_no_server_answers_is_one_error_line():
    # GLFW does not start there; the viewer, left to find that out itself, ends the process
    # (exit status 1, "ERROR: could not initialize GLFW").
    run = wm_bo("view", "--duration", 1, display=":4711")
    assert run.returncode == 2, run.stderr
    assert_one_line_error(run.stderr, "cannot open a window", "':4711'", "wm-bo render")


def test_help_lists_render_and_view(capsys):
    for command in ("render", "view"):
        with pytest.raises(SystemExit) as exit_:
            main([command, "--help"])
        assert exit_.value.code == 0
        assert capsys.readouterr().out.startswith(f"usage: wm-bo {command}")


class FakeViewer:
    """A passive viewer's handle that records the positions it is shown, for one pass."""

    def __init__(self, model, data, shown):
        self.model, self.data, self.shown, self.poses = model, data, shown, []
        self.cam = mujoco.MjvCamera()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def lock(self):
        return contextlib.nullcontext()

    def is_running(self):
        return len(self.poses) < self.shown

    def sync(self):
        self.poses.append(self.data.qpos.copy())


def test_view_replays_the_states_of_the_shared_replay_function(monkeypatch):
    monkeypatch.setenv("DISPLAY", ":99")  # the fake viewer needs none
    monkeypatch.setattr(render_module, "glfw_starts", lambda: True)
    settings = SimulationSettings(duration=1.0)
    design = {"K": 0.9}
    reference = replay(design, DEFAULT_PARAMETERS, settings)
    shown = np.flatnonzero(reference.time_s <= 0.2 + 1e-9)
    calls, viewers = [], []

    def spy(*args, **kw):
        calls.append(args)
        return replay(*args, **kw)

    def launch(model, data):
        viewers.append(FakeViewer(model, data, len(shown)))
        return viewers[0]

    monkeypatch.setattr(render_module, "replay", spy)
    monkeypatch.setattr(mujoco.viewer, "launch_passive", launch)
    view_run(design, settings=settings, magnify=1.0, window=(0.0, 0.2))
    assert calls and calls[0][0] == design
    viewer = viewers[0]
    assert viewer.cam.fixedcamid == viewer.model.camera("film").id
    np.testing.assert_allclose(np.array(viewer.poses), reference.qpos[shown], rtol=0, atol=1e-12)


def test_magnified_moves_the_tub_n_times_as_far_and_leaves_the_drum():
    start = np.array([0.0, 0.05, 0.07, 1.0, 0.0, 0.0, 0.0, 0.3])
    angle = 2e-3  # rad, about a tilted axis
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    qpos = start.copy()
    qpos[:3] += [1e-3, -2e-3, 5e-4]
    mujoco.mju_axisAngle2Quat(qpos[3:7], axis, angle)
    qpos[7] = 12.0
    out = magnified(qpos, start, 20.0)
    np.testing.assert_allclose(out[:3] - start[:3], 20.0 * (qpos[:3] - start[:3]), atol=1e-15)
    rotvec = np.empty(3)
    mujoco.mju_quat2Vel(rotvec, out[3:7], 1.0)
    np.testing.assert_allclose(rotvec, 20.0 * angle * axis, atol=1e-12)
    assert out[7] == 12.0
    np.testing.assert_allclose(magnified(qpos, start, 1.0), qpos, atol=1e-15)
