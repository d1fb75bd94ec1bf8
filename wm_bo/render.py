"""The tub's motion as a film (``wm-bo render``) or in MuJoCo's viewer (``wm-bo view``).

Both replay the states of the run ``simulate`` reports (:func:`wm_bo.washer.replay.replay`),
with the tub's displacement magnified: each shown pose of the tub's free joint is its start
pose moved ``magnify`` times as far, in position (of the tub's origin, the shaft centre P_c)
and in orientation (the rotation vector from the start orientation, scaled). Every point of
the tub then moves ``magnify`` times its simulated displacement, to first order in the
displacement (the rotations are milliradians). The drum turns at its true angle.

A film's frame is the MuJoCo image (``mujoco.Renderer``, offscreen, through the OpenGL
backend that ``MUJOCO_GL`` picks: ``egl`` or ``osmesa`` without a display, ``glfw`` with
one) above the run's drum speed and |X|, with a cursor at the frame's time; frames are one
``1 / fps`` of simulated time apart and play at ``fps``, in real time. ``docs/render.md``.
"""

from __future__ import annotations

import math
import os
import sys
import tempfile
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pandas as pd
from matplotlib import animation
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from wm_bo.errors import UserInputError
from wm_bo.washer.parameters import DEFAULT_PARAMETERS, WasherParameters
from wm_bo.washer.replay import Replay, replay
from wm_bo.washer.simulate import SimulationSettings, simulate

HALF_WINDOW_S = 1.5
"""The default film shows this long (s) either side of the run's peak |X|."""
DPI = 128
"""Figure resolution: a power of two, so that a frame of W x H pixels is W / DPI x H / DPI
inches exactly, and the written frames are the size asked for."""
IMAGE_SHARE = 0.62
"""The share of a frame's height that the MuJoCo image takes; the traces take the rest but
the title's."""
TITLE_SHARE = 0.06
"""The least share of a frame's height above the image, for its title."""
WRITERS = {".gif": animation.PillowWriter, ".mp4": animation.FFMpegWriter}
GL_HINT = "set MUJOCO_GL=egl (or MUJOCO_GL=osmesa) for offscreen rendering without a display"


@dataclass(frozen=True)
class RenderOptions:
    """What a film shows.

    Attributes:
        magnify: Factor on the tub's displacement from its start pose (1: true scale).
        window: ``(start, end)`` of simulated time shown (s); ``None``: ``HALF_WINDOW_S``
            either side of each run's own peak |X| (shifted to lie within the run).
        fps: Frames per second of simulated time, and of playback.
        size: ``(width, height)`` of a frame (pixels), whatever the number of designs.
        compare: Designs shown beside the given one, by label (``{"standard": {}}``); with a
            ``window`` all show the same times, without one each its own peak.

    """

    magnify: float = 20.0
    window: tuple[float, float] | None = None
    fps: int = 25
    size: tuple[int, int] = (800, 600)
    compare: Mapping[str, Mapping[str, float]] | None = None


@dataclass(frozen=True)
class Clip:
    """One design's part of a film: its replayed states, time series, peak |X| and window."""

    label: str
    run: Replay
    series: pd.DataFrame
    peak_s: float
    peak_mm: float
    window: tuple[float, float]


def check_output(out: str | Path) -> Path:
    """The film's path: a ``.gif``, or an ``.mp4`` where ``ffmpeg`` is installed.

    Raises:
        UserInputError: naming ``--out`` and what is allowed.

    """
    path = Path(out)
    if path.suffix.lower() not in WRITERS:
        raise UserInputError(f"--out {out!r}: not a .gif or .mp4 file; allowed: FILE.gif, FILE.mp4")
    if path.is_dir():
        raise UserInputError(f"--out {out} is a folder; allowed: a file's path")
    if path.suffix.lower() == ".mp4" and not animation.FFMpegWriter.isAvailable():
        raise UserInputError(
            f"--out {out}: an .mp4 needs ffmpeg on PATH, which is not installed here; "
            "a .gif needs nothing more (--out FILE.gif)"
        )
    # Made now, and written to once, before any simulation runs. (Not the experiment store's
    # folder check: it loads torch, seconds of a short film's time.)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path.parent):
            pass
    except OSError as err:
        raise UserInputError(f"--out {out}: its folder cannot be written: {err}") from None
    return path


def magnified(qpos: np.ndarray, start: np.ndarray, factor: float) -> np.ndarray:
    """``qpos`` with the tub's free joint (its first 7 entries) moved ``factor`` times as far.

    Args:
        qpos: Joint positions, ``nq``: tub position (m), tub quaternion, drum angle (rad).
        start: The start pose's joint positions, ``nq``.
        factor: Magnification of the displacement from ``start`` (1: ``qpos`` itself).

    Returns:
        A new ``nq`` array; the drum angle unchanged.

    """
    out = qpos.copy()
    out[:3] = start[:3] + factor * (qpos[:3] - start[:3])
    # The rotation from the start orientation (world frame), as a rotation vector, scaled.
    inverse, relative, rotvec = np.empty(4), np.empty(4), np.empty(3)
    mujoco.mju_negQuat(inverse, start[3:7])
    mujoco.mju_mulQuat(relative, qpos[3:7], inverse)
    mujoco.mju_quat2Vel(rotvec, relative, 1.0)
    scaled = np.empty(4)
    angle = float(np.linalg.norm(rotvec)) * factor
    axis = rotvec / np.linalg.norm(rotvec) if angle > 0.0 else np.array([1.0, 0.0, 0.0])
    mujoco.mju_axisAngle2Quat(scaled, axis, angle)
    mujoco.mju_mulQuat(out[3:7], scaled, start[3:7])
    return out


def _camera_axes(azimuth_deg: float, elevation_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Camera position direction and ``xyaxes`` for a view of the machine, Y up.

    MuJoCo's free camera turns about Z; the washer's world has Y up (the paper's frame), so
    the film's camera is a fixed one, placed with its own axes.
    """
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    back = np.array([math.sin(az) * math.cos(el), math.sin(el), math.cos(az) * math.cos(el)])
    right = np.cross([0.0, 1.0, 0.0], back)
    right /= np.linalg.norm(right)
    return back, np.concatenate([right, np.cross(back, right)])


def render_model(run: Replay, width: int = 640, height: int = 480) -> mujoco.MjModel:
    """The run's model with a camera, a floor and offscreen buffers of ``width x height``.

    Compiled from the run's MJCF: the same bodies, joints and ``qpos`` layout; the camera and
    the floor (a visual plane, without contact) change nothing the replay shows but the view.
    The camera stands back further for an image narrower than 4:3, so that the machine fits.
    """
    spec = mujoco.MjSpec.from_string(run.model.mjcf)
    spec.visual.global_.offwidth = max(width, 640)
    spec.visual.global_.offheight = max(height, 480)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]  # the only light: brighter shells
    spec.visual.headlight.diffuse = [0.75, 0.75, 0.75]
    centre = np.array([0.0, 0.0, 0.06])  # m: below P_c (0, 0.05, 0.07), the floor in view too
    back, xyaxes = _camera_axes(35.0, 22.0)
    distance = 2.1 * max(1.0, (4.0 / 3.0) / (width / height)) ** 0.75  # m
    spec.worldbody.add_camera(name="film", pos=centre + distance * back, xyaxes=xyaxes, fovy=40.0)
    floor_y = float(run.model.geometry.damper_floor[:, 1].min()) * 1e-3
    floor = spec.worldbody.add_geom(
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.7, 0.7, 0.05],
        pos=[0.0, floor_y, 0.0],
        quat=[math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0],  # its normal +Y: the floor
        rgba=[0.82, 0.82, 0.8, 1.0],
    )
    floor.contype = floor.conaffinity = 0
    return spec.compile()


def open_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """An offscreen renderer, or a :class:`UserInputError` saying how to get one.

    Raises:
        UserInputError: where no OpenGL backend can make a context (MuJoCo raises a
            ``FatalError``, an ``ImportError``, PyOpenGL's ``NullFunctionError``, ... by
            backend).

    """
    backend = os.environ.get("MUJOCO_GL") or "glfw, the default"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # GLFW warns before it fails: one line is the rule
            return mujoco.Renderer(model, height=height, width=width)
    except Exception as err:  # each backend fails its own way
        message = " ".join(str(err).split()) or type(err).__name__
        raise UserInputError(
            f"no OpenGL context for rendering (MUJOCO_GL={backend}: {message[:160]}); {GL_HINT}"
        ) from None


def clip(
    label: str,
    design: Mapping[str, float] | None,
    params: WasherParameters,
    settings: SimulationSettings,
    window: tuple[float, float] | None,
) -> Clip:
    """Simulate and replay one design and choose its window (s).

    Raises:
        UserInputError: for a ``window`` outside the run (a failed run ends early).

    """
    result = simulate(design, params, settings)
    run = replay(design, params, settings)
    assert result.timeseries is not None
    series = result.timeseries
    # The run's end: its last sample and one sampling interval (a 3 s run's last is 2.992 s).
    end = float(run.time_s[-1] + (run.time_s[1] - run.time_s[0] if len(run.time_s) > 1 else 0))
    abs_x = series["x_mm"].abs().to_numpy()
    # A failed run has no metrics; its peak is that of the series it has.
    peak = result.metrics.get("time_of_max_x_s", float(series["time_s"].iloc[abs_x.argmax()]))
    peak_mm = result.metrics.get("max_abs_x_mm", float(abs_x.max()))
    if window is None:
        # Shifted, not cut, where the peak is near the run's start or end: every clip of a
        # film then has the same length.
        length = min(end, 2.0 * HALF_WINDOW_S)
        start = min(max(0.0, peak - HALF_WINDOW_S), end - length)
        window = (start, start + length)
    elif window[1] > end + 1e-9:
        raise UserInputError(
            f"--window {window[0]:g}:{window[1]:g}: the {label} run ends at {end:g} s"
            f"{' (' + result.reason + ')' if result.reason else ''}; allowed: T0:T1 within "
            f"0:{end:g}"
        )
    return Clip(label, run, series, peak_s=peak, peak_mm=peak_mm, window=window)


def label(design: Mapping[str, float] | None) -> str:
    """A design's name in a film: the DVs it sets (``"K=0.8, C=0.3"``), or ``"standard"``."""
    return ", ".join(f"{k}={v:g}" for k, v in (design or {}).items()) or "standard"


def frame_times(window: tuple[float, float], fps: int) -> np.ndarray:
    """The frames' simulated times (s): ``1 / fps`` apart from the window's start."""
    count = max(1, int(round((window[1] - window[0]) * fps)))
    return window[0] + np.arange(count) / fps


def _trace_axes(ax: Axes, c: Clip, font: float) -> None:
    """Draw |X| and the drum speed over a clip's window on ``ax``."""
    t = c.series["time_s"].to_numpy()
    inside = (t >= c.window[0] - 1e-9) & (t <= c.window[1] + 1e-9)
    ax.plot(t[inside], c.series["x_mm"].abs().to_numpy()[inside], color="tab:blue", lw=0.9)
    ax.set_ylabel("|X| (mm)", color="tab:blue", fontsize=font)
    ax.set_xlim(*c.window)
    ax.tick_params(labelsize=font * 0.85, pad=1)
    speed = ax.twinx()
    speed.plot(t[inside], c.series["speed_rpm"].to_numpy()[inside], color="tab:orange", lw=0.9)
    speed.set_ylabel("drum (rpm)", color="tab:orange", fontsize=font)
    speed.tick_params(labelsize=font * 0.85, pad=1)
    ax.set_xlabel("time (s)", fontsize=font, labelpad=1)


@dataclass(frozen=True)
class Panel:
    """Where one clip's image and cursor go in a frame (pixel rows from the top, columns).

    Attributes:
        rows: ``(first, last + 1)`` rows of the MuJoCo image.
        columns: ``(first, last + 1)`` columns of the image.
        trace_rows: Rows of the traces' plot area, which the cursor spans.
        trace_columns: Columns of the traces' plot area: its window's start and end.
        window: The clip's window (s).

    """

    rows: tuple[int, int]
    columns: tuple[int, int]
    trace_rows: tuple[int, int]
    trace_columns: tuple[int, int]
    window: tuple[float, float]

    def column_of(self, t: float) -> int:
        """The pixel column of simulated time ``t`` (s) on the traces."""
        (x0, x1), (t0, t1) = self.trace_columns, self.window
        return int(round(x0 + (t - t0) / (t1 - t0) * (x1 - x0))) if t1 > t0 else x0


def _box(ax: Axes, height: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """An axes' rows (from the top) and columns in a frame ``height`` pixels high."""
    box = ax.get_window_extent()
    rows = (height - int(round(box.y1)), height - int(round(box.y0)))
    return rows, (int(round(box.x0)), int(round(box.x1)))


def _background(
    clips: Sequence[Clip], size: tuple[int, int], magnify: float
) -> tuple[np.ndarray, list[Panel]]:
    """The still part of every frame, ``height x width x 4`` (RGBA), and where each clip's goes.

    Per clip a title, the image's place and the traces beneath, side by side: drawn once,
    so that a frame costs the MuJoCo image, a cursor and the writer, not a whole figure
    (a tenth of the time).
    """
    width, height = size
    fig = Figure(figsize=(width / DPI, height / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    font = max(4.0, height / 55.0) * 72.0 / DPI  # points: ~1/55 of the frame's height
    title = max(TITLE_SHARE, 1.6 * font / 72.0 * DPI / height)
    column = 1.0 / len(clips)
    pictures, traces = [], []
    for i, c in enumerate(clips):
        text = f"{c.label}: max |X| {c.peak_mm:.2f} mm at {c.peak_s:.2f} s; motion x{magnify:g}"
        fig.text((i + 0.02) * column, 1.0 - title / 2, text, va="center", fontsize=font)
        pictures.append(fig.add_axes((i * column, 1 - title - IMAGE_SHARE, column, IMAGE_SHARE)))
        pictures[-1].set_axis_off()
        low = 1.0 - title - IMAGE_SHARE
        traces.append(fig.add_axes(((i + 0.1) * column, 0.09, 0.74 * column, low - 0.13)))
        _trace_axes(traces[-1], c, font)
    canvas.draw()
    background = np.asarray(canvas.buffer_rgba()).copy()  # RGBA bytes: the writer's own form
    panels = []
    for c, picture, trace in zip(clips, pictures, traces, strict=True):
        rows, columns = _box(picture, height)
        trace_rows, trace_columns = _box(trace, height)
        panels.append(Panel(rows, columns, trace_rows, trace_columns, c.window))
    return background, panels


def _composite(
    background: np.ndarray, panels: Sequence[Panel], shots: Sequence[tuple[np.ndarray, float]]
) -> np.ndarray:
    """One frame: each clip's image in its place, and its cursor at its time."""
    frame = background.copy()
    line = max(1, frame.shape[0] // 300)  # px: the cursor's width
    for panel, (image, t) in zip(panels, shots, strict=True):
        frame[slice(*panel.rows), slice(*panel.columns), :3] = image
        x = panel.column_of(t)
        frame[slice(*panel.trace_rows), max(0, x - line // 2) : x - line // 2 + line, :3] = 0
    return frame


def _nearest(run: Replay, t: float) -> int:
    """Index of the replay sample nearest to time ``t`` (s)."""
    return int(np.clip(np.searchsorted(run.time_s, t - 1e-9), 0, len(run.time_s) - 1))


def _pose(
    model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray, start: np.ndarray, magnify: float
) -> None:
    """Put ``data`` in the magnified pose: positions, tendon paths for the drawing."""
    data.qpos[:] = magnified(qpos, start, magnify)
    mujoco.mj_fwdPosition(model, data)


def _frames(
    clips: Sequence[Clip], options: RenderOptions, image_px: tuple[int, int]
) -> Callable[[int], list[tuple[np.ndarray, float]]]:
    """A function of the frame number to each clip's ``(image, time s)``.

    Raises:
        UserInputError: where there is no OpenGL context (before any frame is drawn).

    """
    models = [render_model(c.run, *image_px) for c in clips]
    datas = [mujoco.MjData(m) for m in models]
    renderers = [open_renderer(m, *image_px) for m in models]
    times = [frame_times(c.window, options.fps) for c in clips]

    def frame(k: int) -> list[tuple[np.ndarray, float]]:
        out = []
        for c, model, data, renderer, t in zip(clips, models, datas, renderers, times, strict=True):
            _pose(model, data, c.run.qpos[_nearest(c.run, t[k])], c.run.qpos[0], options.magnify)
            renderer.update_scene(data, camera="film")
            out.append((renderer.render(), float(t[k])))
        return out

    return frame


def render_film(
    design: Mapping[str, float] | None,
    out: str | Path,
    params: WasherParameters = DEFAULT_PARAMETERS,
    settings: SimulationSettings | None = None,
    options: RenderOptions | None = None,
) -> tuple[Path, int]:
    """Write a film of a design's run (and of the ``compare`` designs) to ``out``.

    Args:
        design: DV name to value in Table 1 units; missing DVs are nominal.
        out: A ``.gif``, or an ``.mp4`` (needs ``ffmpeg``).
        params: Model constants.
        settings: Duration and integrator of the runs.
        options: Magnification, window, frame rate and size.

    Returns:
        ``(path written, number of frames)``.

    Raises:
        UserInputError: for a bad ``out`` or window, or where no OpenGL backend works.

    """
    path = check_output(out)
    settings = settings or SimulationSettings()
    options = options or RenderOptions()
    if path.suffix.lower() == ".mp4" and (options.size[0] % 2 or options.size[1] % 2):
        raise UserInputError(
            f"--size {options.size[0]}x{options.size[1]}: an .mp4 (H.264) needs an even "
            "width and height; allowed: even WxH, e.g. 800x600"
        )
    designs = [(label(design), design), *(options.compare or {}).items()]
    clips = [clip(k, d, params, settings, options.window) for k, d in designs]
    background, panels = _background(clips, options.size, options.magnify)
    first = panels[0]
    image_px = (first.columns[1] - first.columns[0], first.rows[1] - first.rows[0])
    frame = _frames(clips, options, image_px)
    count = min(len(frame_times(c.window, options.fps)) for c in clips)  # runs may end early
    # The writer shows each frame as one image, pixel for pixel (figimage: no resampling), in
    # a figure of the frame's size.
    fig = Figure(figsize=(options.size[0] / DPI, options.size[1] / DPI), dpi=DPI)
    shown = fig.figimage(background, origin="upper")
    part = path.with_name(f".{path.stem}.part{path.suffix}")  # the writer reads the suffix
    writer: Any = WRITERS[path.suffix.lower()](fps=options.fps)
    try:
        with writer.saving(fig, str(part), DPI):
            for k in range(count):
                shown.set_data(_composite(background, panels, frame(k)))
                writer.grab_frame()
        os.replace(part, path)
    finally:
        part.unlink(missing_ok=True)  # a film cut short leaves no partial file
    return path, count


def glfw_starts() -> bool:
    """Whether GLFW, the viewer's window system, starts on this display.

    Asked before the viewer is launched: the viewer's own start ends the process where GLFW
    does not start (``ERROR: could not initialize GLFW``, exit status 1).
    """
    import glfw  # a dependency of mujoco's viewer

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # GLFW warns why it fails: the error line says so
        return bool(glfw.init())


def _check_display() -> None:
    """Refuse ``wm-bo view`` where no display is: the viewer needs a window."""
    hint = "without one, write a film: wm-bo render --out FILE.gif"
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise UserInputError(
            f"wm-bo view needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set); {hint}"
        )
    if not glfw_starts():
        display = os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY", "")
        raise UserInputError(f"wm-bo view cannot open a window on the display {display!r}; {hint}")


def play(
    handle: Any,
    model: mujoco.MjModel,
    data: mujoco.MjData,
    run: Replay,
    window: tuple[float, float],
    magnify: float,
) -> None:
    """Show the window's samples in the viewer in real time, over and over, until it closes."""
    shown = np.flatnonzero((run.time_s >= window[0] - 1e-9) & (run.time_s <= window[1] + 1e-9))
    while handle.is_running():
        start = time.perf_counter()
        for i in shown:
            with handle.lock():
                _pose(model, data, run.qpos[i], run.qpos[0], magnify)
                data.time = run.time_s[i]
            handle.sync()
            if not handle.is_running():
                return
            lag = (run.time_s[i] - run.time_s[shown[0]]) - (time.perf_counter() - start)
            time.sleep(max(0.0, lag))


def view_run(
    design: Mapping[str, float] | None,
    params: WasherParameters = DEFAULT_PARAMETERS,
    settings: SimulationSettings | None = None,
    magnify: float = 20.0,
    window: tuple[float, float] | None = None,
) -> None:
    """Replay a design's run in MuJoCo's interactive viewer, magnified, until it is closed.

    Args:
        design: DV name to value in Table 1 units; missing DVs are nominal.
        params: Model constants.
        settings: Duration and integrator of the run.
        magnify: Factor on the tub's displacement from its start pose.
        window: ``(start, end)`` of simulated time replayed (s); ``None``: the whole run.

    Raises:
        UserInputError: without a display, or where the viewer cannot open a window.

    """
    _check_display()
    import mujoco.viewer  # only here: it loads GLFW

    settings = settings or SimulationSettings()
    c = clip(label(design), design, params, settings, window)
    model = render_model(c.run)
    data = mujoco.MjData(model)
    try:
        handle = mujoco.viewer.launch_passive(model, data)
    except Exception as err:  # GLFW fails, or macOS runs no mjpython
        raise UserInputError(f"the viewer cannot open a window: {err}; {GL_HINT}") from None
    with handle:
        handle.cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        handle.cam.fixedcamid = model.camera("film").id
        play(handle, model, data, c.run, window or (0.0, float(c.run.time_s[-1])), magnify)
