"""The evaluation cache: kept evaluations are the simulated ones, read instead of simulated,
never of another model, never a fault; runs in parallel split a shared design between them."""

import json
import subprocess
import sys
import textwrap
import threading
import time
from dataclasses import replace

import numpy as np

from wm_bo.design_space import DesignSpace
from wm_bo.evaluation_cache import EvaluationCache, model_fingerprint
from wm_bo.objective import WasherObjective, failed_evaluation
from wm_bo.washer.parameters import DEFAULT_PARAMETERS
from wm_bo.washer.simulate import SimulationSettings

SHORT = SimulationSettings(duration=2.0)
SPACE = DesignSpace.from_names(["K", "C", "W"])
U = np.array([[0.0, 0.0, 0.2], [1.0, 1.0, 0.7], [0.5, 0.25, 0.4]])


def _cached(root, settings=SHORT):
    cache = EvaluationCache(root, DEFAULT_PARAMETERS, settings)
    return WasherObjective(SPACE, settings=settings, cache=cache), cache


def test_a_kept_evaluation_is_the_simulated_one_and_is_read_not_simulated(tmp_path):
    fresh = list(WasherObjective(SPACE, settings=SHORT).evaluate(U))
    first, cache = _cached(tmp_path)
    kept = list(first.evaluate(U, reuse=True))
    assert (cache.simulated, cache.reused) == (3, 0)
    assert len(list(cache.folder.glob("*.json"))) == 3
    assert not list(cache.folder.glob("*.lock"))  # each claim went with its entry
    assert all(e.status == "ok" for e in fresh)
    for a, b in zip(fresh, kept, strict=True):
        assert (a.design, a.status, a.objective_mm, a.metrics) == (
            b.design,
            b.status,
            b.objective_mm,
            b.metrics,
        )
    second, again = _cached(tmp_path)  # another run: a new object, the same folder
    read = list(second.evaluate(U, reuse=True))
    assert (again.simulated, again.reused) == (0, 3)
    assert read == [replace(e, sim_time_s=0.0) for e in kept]  # it spent no simulation on them
    assert all(e.sim_time_s > 0 for e in kept)
    # What is read is the file: an edited entry comes back edited.
    path = next(again.folder.glob("*.json"))
    entry = json.loads(path.read_text())
    entry["evaluation"]["objective_mm"] = 123.0
    path.write_text(json.dumps(entry))
    assert 123.0 in [e.objective_mm for e in second.evaluate(U, reuse=True)]
    # Without reuse (a run's infill points) the cache is neither read nor written.
    assert 123.0 not in list(second(U))
    assert again.reused == 6 and again.simulated == 0


def test_another_model_or_setting_is_another_folder(tmp_path):
    base = model_fingerprint(DEFAULT_PARAMETERS, SHORT)
    assert model_fingerprint(DEFAULT_PARAMETERS, SimulationSettings(duration=2.0)) == base
    assert model_fingerprint(DEFAULT_PARAMETERS, SimulationSettings(duration=3.0)) != base
    heavier = replace(DEFAULT_PARAMETERS, tub_mass=DEFAULT_PARAMETERS.tub_mass + 1e-9)
    assert model_fingerprint(heavier, SHORT) != base
    objective, cache = _cached(tmp_path)
    list(objective.evaluate(U, reuse=True))
    longer, other = _cached(tmp_path, SimulationSettings(duration=3.0))
    list(longer.evaluate(U, reuse=True))
    assert other.folder != cache.folder and (other.simulated, other.reused) == (3, 0)


def test_a_simulated_failure_is_kept_a_fault_is_not(tmp_path):
    tight = SimulationSettings(duration=1.0, max_displacement_mm=1e-3)
    objective, cache = _cached(tmp_path, tight)
    (ev,) = objective.evaluate(U[:1], reuse=True)
    assert ev.status == "failed" and "mm" in ev.reason and np.isnan(ev.objective_mm)
    (again,) = objective.evaluate(U[:1], reuse=True)  # the model's verdict: kept, NaN and all
    assert cache.reused == 1 and again.reason == ev.reason and np.isnan(again.objective_mm)
    design = objective.designs(U[1:2])[0]
    for reason in ("timeout: still running after 1 s", "worker lost: killed (2 attempts)"):
        cache.put(design, failed_evaluation(design, reason, 1.0))
        assert cache.get(design) is None  # says nothing of the design: simulate it next time


def test_a_design_claimed_elsewhere_is_taken_up_after_the_rest(tmp_path):
    objective, cache = _cached(tmp_path)
    designs = objective.designs(U)
    held, release = threading.Event(), threading.Event()

    def claimer():  # another run that claims the second design, then loses it (no entry)
        with cache.claim(designs[1], wait=False) as got:
            assert got
            held.set()
            release.wait(30)

    thread = threading.Thread(target=claimer)
    thread.start()
    held.wait(30)
    evaluations = objective.evaluate(U, reuse=True)
    first = next(evaluations)  # the first design, simulated at once
    assert first.design == designs[0] and cache.simulated == 1
    at_release = []
    timer = threading.Timer(0.5, lambda: (at_release.append(cache.simulated), release.set()))
    timer.start()
    rest = list(evaluations)
    thread.join()
    assert [e.design for e in rest] == designs[1:] and cache.simulated == 3
    assert at_release == [2]  # the third was simulated while the second's claim was held


def test_a_damaged_or_foreign_entry_is_simulated_again(tmp_path):
    objective, cache = _cached(tmp_path)
    (first,) = objective.evaluate(U[:1], reuse=True)
    path = next(cache.folder.glob("*.json"))
    good = path.read_text()
    entry = json.loads(good)
    damaged = [
        good[: len(good) // 2],  # torn
        json.dumps({**entry, "requested": {"K": "0x1p-1"}}),  # another design's
        json.dumps({"requested": entry["requested"]}),  # another layout
        json.dumps({**entry, "evaluation": {**entry["evaluation"], "metrics": None}}),
    ]
    for k, text in enumerate(damaged, start=1):
        path.write_text(text)
        (again,) = objective.evaluate(U[:1], reuse=True)
        assert cache.simulated == 1 + k and again.objective_mm == first.objective_mm
        rewritten = json.loads(path.read_text())  # written again, whole
        rewritten["evaluation"]["sim_time_s"] = entry["evaluation"]["sim_time_s"]
        assert rewritten == entry


SCRIPT = textwrap.dedent(
    """
    import json, sys, time
    from pathlib import Path
    import numpy as np
    from wm_bo.design_space import DesignSpace
    from wm_bo.evaluation_cache import EvaluationCache
    from wm_bo.objective import WasherObjective
    from wm_bo.washer.parameters import DEFAULT_PARAMETERS
    from wm_bo.washer.simulate import SimulationSettings

    root, go = Path(sys.argv[1]), Path(sys.argv[2])
    settings = SimulationSettings(duration=10.0)
    cache = EvaluationCache(root, DEFAULT_PARAMETERS, settings)
    objective = WasherObjective(DesignSpace.from_names(["K", "C"]), settings=settings, cache=cache)
    U = np.linspace(0.0, 1.0, 16)[:, None].repeat(2, axis=1)
    (root.parent / f"ready-{sys.argv[3]}").touch()
    while not go.exists():
        time.sleep(0.001)
    values = [e.objective_mm for e in objective.evaluate(U, reuse=True)]
    print(json.dumps({"simulated": cache.simulated, "reused": cache.reused, "values": values}))
    """
)


def test_runs_in_parallel_split_a_shared_design_and_simulate_none_twice(tmp_path):
    script = tmp_path / "run.py"
    script.write_text(SCRIPT)
    go = tmp_path / "go"
    procs = [
        subprocess.Popen(
            [sys.executable, str(script), str(tmp_path / "cache"), str(go), str(k)],
            stdout=subprocess.PIPE,
            text=True,
        )
        for k in range(2)
    ]
    deadline = time.time() + 120
    while len(list(tmp_path.glob("ready-*"))) < 2 and time.time() < deadline:
        time.sleep(0.01)
    go.touch()  # both start their 16 designs together
    out = [json.loads(p.communicate(timeout=120)[0]) for p in procs]
    assert all(p.returncode == 0 for p in procs)
    assert out[0]["values"] == out[1]["values"] and np.isfinite(out[0]["values"]).all()
    assert out[0]["simulated"] + out[1]["simulated"] == 16  # none twice ...
    assert all(o["simulated"] + o["reused"] == 16 for o in out)
    assert min(o["simulated"] for o in out) >= 1  # ... and both did a share
