"""Simulated evaluations kept on disk, so that runs which share a design simulate it once.

The runs of a study share their starting designs on purpose: at one seed, wm-bo's methods,
plain BoTorch, both Optuna samplers and the direct GA start from the same Latin hypercube,
and every wm-bo washer run first simulates the same standard design. A simulation is
deterministic (the same model, settings, MuJoCo build and design give the same numbers, bit
for bit), so the second run that needs a design can read the first one's result instead of
simulating it again. On the 9-DV washer at the paper's budget that is 50 of the 120
simulations of eight of its nine runs that start from the shared LHS.

Layout: ``ROOT/<model>/<design>.json``, one file per design, written through a renamed
temporary (a reader sees a whole entry or none). ``<model>`` is a hash of everything a
simulation depends on besides the design (:func:`model_fingerprint`: the model constants, the
simulation settings, the MuJoCo and NumPy versions, and the source of :mod:`wm_bo.washer`, of
the design space, of the objective and of this module, which fixes the entries' layout), so an
entry of another model or code version is not read: it sits in another folder.

An evaluation read from the cache has ``sim_time_s = 0``: the time the run spent on it (the
run that simulated it has the simulation's time), so a run's summed ``sim_time_s`` is what it
spent simulating.

Runs in parallel do not simulate a design twice either. Before simulating a design a run
claims it (an exclusive ``flock`` on ``<design>.lock``, released by the OS if the process
dies); a design another run has claimed is left for later and the run goes on with the next
one, so two runs that start together split a shared design between them instead of both
simulating all of it. The entry is written before the claim is released, so whoever gets the
claim next finds it.

On a file system without ``flock`` (some network and FUSE mounts), or one that does not lock
across machines, runs go on without claims and two of them may both simulate a design; so may
a run that waited for a claim whose holder lost its design to a fault. Their entries are the
same, so that costs time, never a result.

Only what a simulation decides is kept: an ``ok`` run and a simulated failure (divergence,
infeasible geometry). A fault (a worker lost, a time limit) says nothing about the design and
is not kept, so the next run that needs the design simulates it.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import json
import math
import os
from collections.abc import Callable, Iterator
from dataclasses import asdict
from functools import cache
from pathlib import Path
from typing import IO, Any

import mujoco
import numpy as np

from wm_bo.files import atomic_write
from wm_bo.objective import Evaluation
from wm_bo.washer.parameters import WasherParameters
from wm_bo.washer.simulate import SimulationSettings

_PACKAGE = Path(__file__).resolve().parent
SOURCES: tuple[Path, ...] = (
    *sorted((_PACKAGE / "washer").glob("*.py")),
    _PACKAGE / "design_space.py",  # nominal values and bounds the model reads
    _PACKAGE / "objective.py",  # evaluate_design: the evaluation and its reasons
    Path(__file__).resolve(),  # the entries' layout
)
"""The source files whose text is part of the model fingerprint."""


@cache
def _source_hash() -> str:
    """SHA-256 over :data:`SOURCES` (names and contents), once per process."""
    digest = hashlib.sha256()
    for path in SOURCES:
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def model_fingerprint(params: WasherParameters, settings: SimulationSettings) -> str:
    """A hash (16 hex digits) of everything a simulation depends on besides its design.

    Args:
        params: The model constants.
        settings: The simulation settings (duration, solver, failure thresholds).

    """
    material = {
        "params": repr(params),  # dataclass reprs: every field, floats in full
        "settings": repr(settings),
        "mujoco": mujoco.__version__,
        "numpy": np.__version__,  # the geometry's linear algebra
        "source": _source_hash(),
    }
    return hashlib.sha256(json.dumps(material, sort_keys=True).encode()).hexdigest()[:16]


def design_key(design: dict[str, float]) -> str:
    """The file name (without suffix) of a design: a hash of its exact values."""
    return hashlib.sha256(json.dumps(_exact(design)).encode()).hexdigest()


def _is_simulated(ev: Evaluation) -> bool:
    """Whether an evaluation is the simulation's verdict (not a fault of where it ran)."""
    return ev.status == "ok" or not ev.reason.startswith(("worker lost", "timeout"))


class EvaluationCache:
    """The evaluations of one model (constants and settings) under a cache folder.

    Args:
        root: The cache folder (a study's ``DIR/cache``); created when first written.
        params: The model constants.
        settings: The simulation settings.

    Attributes:
        folder: ``root/<model fingerprint>``.
        simulated: Designs this object simulated (its misses).
        reused: Designs it read from the folder (its hits).

    """

    def __init__(
        self, root: str | Path, params: WasherParameters, settings: SimulationSettings
    ) -> None:
        self.folder = Path(root) / model_fingerprint(params, settings)
        self.simulated = 0
        self.reused = 0

    def _path(self, design: dict[str, float], suffix: str) -> Path:
        return self.folder / f"{design_key(design)}{suffix}"

    def get(self, design: dict[str, float]) -> Evaluation | None:
        """The kept evaluation of ``design`` (``sim_time_s`` 0), or ``None``.

        ``None`` also for an entry that cannot be read or is not this design's (a damaged
        file, a hash collision): the design is then simulated, and its entry written again.
        """
        try:
            entry = json.loads(self._path(design, ".json").read_text())
            if entry["requested"] != _exact(design):
                return None
            fields = entry["evaluation"]
            objective = fields["objective_mm"]
            return Evaluation(
                design={str(k): float(v) for k, v in fields["design"].items()},
                status=str(fields["status"]),
                reason=str(fields["reason"]),
                objective_mm=math.nan if objective is None else float(objective),
                metrics={str(k): float(v) for k, v in fields["metrics"].items()},
                sim_time_s=0.0,  # this run spent no simulation on it
            )
        except (OSError, ValueError, KeyError, TypeError, AttributeError):
            return None

    def put(self, design: dict[str, float], ev: Evaluation) -> None:
        """Keep the evaluation of ``design`` (a fault is not kept; see the module docstring)."""
        if not _is_simulated(ev):
            return
        fields = asdict(ev)
        if not math.isfinite(fields["objective_mm"]):
            fields["objective_mm"] = None  # JSON has no NaN; a failed run's objective
        entry = {"requested": _exact(design), "evaluation": fields}
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self._path(design, ".json")
        atomic_write(path, json.dumps(entry))

    @contextlib.contextmanager
    def claim(self, design: dict[str, float], *, wait: bool) -> Iterator[bool]:
        """Hold the claim on simulating ``design``; yields whether it is held.

        Args:
            design: The design.
            wait: Block until the claim is free; else yield False at once if it is taken.

        """
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self._path(design, ".lock")
        while True:
            with open(path, "a") as fh:
                held = _lock(fh, wait)
                if held and not _is_current(path, fh):
                    # Its holder unlinked it as this process waited: the claim is the file now
                    # at the path (its entry is written by now, unless the holder lost it).
                    _unlock(fh)
                    continue
                try:
                    yield held
                finally:
                    if held:
                        # Unlinked while held: whoever opened it meanwhile finds the entry once
                        # it gets the lock (and retries on the fresh file); whoever opens it
                        # later creates a fresh one.
                        with contextlib.suppress(OSError):
                            path.unlink()
                        _unlock(fh)
                return

    def evaluate(
        self,
        designs: list[dict[str, float]],
        simulate: Callable[[dict[str, float]], Evaluation],
    ) -> Iterator[Evaluation]:
        """The evaluations of ``designs`` in order: kept ones read, the others simulated.

        A design another process has claimed is passed over and taken up after the rest: by
        then its entry is usually there; if not (that process lost it to a fault, or died),
        it is simulated here.

        Args:
            designs: Full designs.
            simulate: Simulates one design (the objective's evaluator, one design at a time).

        Yields:
            One evaluation per design, in input order, each as soon as it and all before it
            are known (a read one with ``sim_time_s`` 0).

        """
        known: dict[int, Evaluation] = {}
        passed: list[int] = []
        nxt = 0
        for i, design in enumerate(designs):
            ev = self._try(design, simulate, wait=False)
            if ev is None:
                passed.append(i)
            else:
                known[i] = ev
            while nxt in known:
                yield known.pop(nxt)
                nxt += 1
        for i in passed:
            ev = self._try(designs[i], simulate, wait=True)
            if ev is None:  # a waited-for claim is always held
                raise RuntimeError(f"lost the claim on {designs[i]} while waiting for it")
            known[i] = ev
            while nxt in known:
                yield known.pop(nxt)
                nxt += 1

    def _try(
        self,
        design: dict[str, float],
        simulate: Callable[[dict[str, float]], Evaluation],
        *,
        wait: bool,
    ) -> Evaluation | None:
        """The design's evaluation: kept, or simulated under its claim; None if claimed."""
        ev = self.get(design)
        if ev is not None:
            self.reused += 1
            return ev
        with self.claim(design, wait=wait) as held:
            if not held:
                return None
            ev = self.get(design)  # kept between the first look and the claim
            if ev is not None:
                self.reused += 1
                return ev
            ev = simulate(design)
            self.simulated += 1
            self.put(design, ev)  # before the claim is released: see claim()
            return ev


def _exact(design: dict[str, float]) -> dict[str, str]:
    """A design's values as exact hexadecimal floats, sorted by name."""
    return {name: float(value).hex() for name, value in sorted(design.items())}


def _lock(fh: IO[Any], wait: bool) -> bool:
    """``flock`` a file exclusively; False if ``wait`` is off and another process holds it.

    True without a lock where the file system has no ``flock`` (ENOLCK, EOPNOTSUPP, ...):
    the run then goes on unclaimed (see the module docstring).
    """
    try:
        fcntl.flock(fh, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
    except BlockingIOError:
        return False
    except OSError:
        return True
    return True


def _unlock(fh: IO[Any]) -> None:
    """Release a :func:`_lock` (nothing to release where the file system has no locks)."""
    with contextlib.suppress(OSError):
        fcntl.flock(fh, fcntl.LOCK_UN)


def _is_current(path: Path, fh: IO[Any]) -> bool:
    """Whether ``fh`` is still the file at ``path`` (not unlinked, not replaced)."""
    try:
        return os.stat(path).st_ino == os.fstat(fh.fileno()).st_ino
    except OSError:
        return False
