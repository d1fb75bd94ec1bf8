"""MuJoCo's process-wide state for simulating the washer: no stage timers, no warning text.

:mod:`wm_bo.washer.model` calls :func:`configure_mujoco` when it is imported, so every process
that builds a model (the ``wm-bo`` process itself, pool and Dask workers, a study's workers)
simulates with the same settings.
"""

from __future__ import annotations

import mujoco

CALLBACKS: tuple[str, ...] = (
    "act_bias",
    "act_dyn",
    "act_gain",
    "contactfilter",
    "control",
    "passive",
    "sensor",
    "time",
)
"""The ``mjcb_*`` callbacks that ``mj_resetCallbacks`` sets back to NULL."""


def configure_mujoco() -> None:
    """Switch off MuJoCo's stage timers and its warning text in this process.

    ``import mujoco`` installs a C ``mjcb_time`` (a ``clock_gettime`` reader) that Python cannot
    see (``mujoco.get_mjcb_time()`` is None) nor clear (``set_mjcb_time(None)`` leaves it).
    With it set, every step times its stages into ``MjData.timer``: on this model a fifth to
    a third of a rollout (``experiments/bench_simulation.py``), for numbers nothing reads.
    ``mj_resetCallbacks`` is MuJoCo's own call to set every callback back to NULL; callbacks a
    user set from Python are set again afterwards. The timers' ``number`` fields still count.

    MuJoCo's default warning handler prints each warning and appends it to ``MUJOCO_LOG.TXT``
    in the working directory. Warnings are still counted in ``MjData.warning``, and a run with
    any is reported as failed with the warning's name, so the text adds nothing but noise
    under progress bars.
    """
    kept = {name: getattr(mujoco, f"get_mjcb_{name}")() for name in CALLBACKS}
    mujoco.mj_resetCallbacks()
    for name, callback in kept.items():
        if callback is not None:
            getattr(mujoco, f"set_mjcb_{name}")(callback)
    mujoco.set_mju_user_warning(lambda _message: None)
