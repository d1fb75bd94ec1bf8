"""Do the bits of a GP fit and of a BO run depend on MKL's code path or the thread count?

Each case runs in a fresh process (MKL reads ``MKL_CBWR`` when it first runs; torch sets its
threads at start), fits wm-bo's GP to one fixed data set and runs a short ``minimize`` on
Hartmann-6, and prints a hash of every float it produced: equal hashes, equal bits.

    .venv/bin/python results/determinism/fp_paths.py [--out results/determinism/fp_paths.txt]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

CASES = [
    ("default", None, 1),
    ("default", None, 2),
    ("COMPATIBLE", "COMPATIBLE", 1),
    ("COMPATIBLE", "COMPATIBLE", 2),
    ("AVX2", "AVX2", 1),
    ("AVX2", "AVX2", 2),
]


def child(threads: int) -> dict[str, object]:
    import torch
    from botorch.test_functions import Hartmann

    from wm_bo.bo import minimize
    from wm_bo.bo.surrogate import GPOptions, fit_gp

    torch.set_num_threads(threads)
    g = torch.Generator().manual_seed(0)
    X = torch.rand(60, 9, generator=g, dtype=torch.float64)
    y = (X - 0.3).pow(2).sum(-1) + 0.1 * torch.sin(7 * X).sum(-1)
    start = time.process_time()
    box = torch.stack([torch.zeros(9), torch.ones(9)]).double()
    fitted = fit_gp(X, y, box, GPOptions())
    fit_s = time.process_time() - start
    h = fitted.hyperparameters
    fit_bits = [h.outputscale, h.noise, *h.lengthscales]
    f = Hartmann(dim=6)
    bounds = torch.stack([torch.zeros(6), torch.ones(6)]).double()
    start = time.process_time()
    result = minimize(lambda Z: f(Z), bounds, n_init=12, n_iter=8, acquisition="logei", seed=3)
    run_s = time.process_time() - start

    def digest(values: object) -> str:
        return hashlib.sha256(repr(values).encode()).hexdigest()[:16]

    return {
        "fit": digest(fit_bits),
        "run": digest(result.X.tolist()),
        "fit_cpu_s": fit_s,
        "run_cpu_s": run_s,
        "best": float(result.best_y),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path)
    parser.add_argument("--child", type=int)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(args.child)))
        return
    lines = [f"$ .venv/bin/python {' '.join(sys.argv)}", f"cpu: {_cpu()}", ""]
    lines.append(f"{'MKL_CBWR':<12}{'threads':>8}  {'GP fit':<18}{'BO run':<18}fit s   run s")
    for label, cbwr, threads in CASES:
        env = {k: v for k, v in os.environ.items() if k != "MKL_CBWR"}
        if cbwr:
            env["MKL_CBWR"] = cbwr
        out = subprocess.run(
            [sys.executable, __file__, "--child", str(threads)],
            env=env, capture_output=True, text=True, check=True,
        ).stdout  # fmt: skip
        r = json.loads(out.strip().splitlines()[-1])
        lines.append(
            f"{label:<12}{threads:>8}  {r['fit']:<18}{r['run']:<18}"
            f"{r['fit_cpu_s']:.2f}    {r['run_cpu_s']:.1f}"
        )
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        args.out.write_text(text)


def _cpu() -> str:
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown"


if __name__ == "__main__":
    main()
