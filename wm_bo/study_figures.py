"""The figures of a study (``wm-bo study``), one set per problem, from its tables.

- ``convergence``: best so far against evaluations, median line and interquartile band
  per method, the best known value dashed;
- ``final_best``: each method's final bests, a box with the runs drawn over it;
- ``ecdf``: the share of runs that have come within 1 % (solid) and 5 % (dashed) of the
  best known value after each number of evaluations (the runtime ECDFs of COCO/BBOB);
- ``final_designs``: each method's final best point per variable, in the unit cube of the
  variables (0 and 1 are the bounds), to show where the optima sit.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from wm_bo.figures import save_figure


def _colors(methods: Sequence[str]) -> dict[str, tuple[float, ...]]:
    """One colour per method, in the order given: tab20's ten strong colours, then its pale ones."""
    from matplotlib import colormaps

    cmap = colormaps["tab20"]
    order = [*range(0, 20, 2), *range(1, 20, 2)]
    return {m: cmap(order[i % 20]) for i, m in enumerate(methods)}


def plot_study_convergence(
    curves: pd.DataFrame, best_known: float, path: str | Path, title: str = "", ylabel: str = ""
) -> Path:
    """Median best so far with its interquartile band, per method (``curves.csv`` rows)."""
    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.subplots()
    methods = list(dict.fromkeys(curves["method"]))
    colors = _colors(methods)
    for m in methods:
        c = curves[curves["method"] == m]
        ax.plot(c["evaluation"], c["median"], color=colors[m], label=m)
        ax.fill_between(c["evaluation"], c["q25"], c["q75"], color=colors[m], alpha=0.2, lw=0)
    if math.isfinite(best_known):
        ax.axhline(best_known, color="k", ls="--", lw=0.8, label="best known")
    ax.set(xlabel="evaluations", ylabel=ylabel or "best so far")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    return save_figure(fig, path, title)


def plot_final_best(
    runs: pd.DataFrame, path: str | Path, title: str = "", ylabel: str = ""
) -> Path:
    """Final best per method: a box plot with every run as a point.

    A run with no successful evaluation has no final best; a method's label counts them.
    """
    methods = list(dict.fromkeys(runs["method"]))
    fig = Figure(figsize=(max(5.0, 0.7 * len(methods) + 2), 4.5))
    ax = fig.subplots()
    finals = [runs.loc[runs["method"] == m, "final_best"].to_numpy(dtype=float) for m in methods]
    data = [f[np.isfinite(f)] for f in finals]
    labels = [
        m + (f"\n({n} without success)" if (n := int((~np.isfinite(f)).sum())) else "")
        for m, f in zip(methods, finals, strict=True)
    ]
    ax.boxplot(data, tick_labels=labels, showfliers=False)
    rng = np.random.default_rng(0)  # jitter only; fixed so the figure is reproducible
    for i, values in enumerate(data, start=1):
        ax.plot(i + rng.uniform(-0.15, 0.15, len(values)), values, ".", color="tab:blue", ms=4)
    ax.set(ylabel=ylabel or "final best")
    ax.tick_params(axis="x", labelrotation=45)
    ax.grid(alpha=0.3, axis="y")
    return save_figure(fig, path, title)


def plot_ecdf(runs: pd.DataFrame, budget: int, path: str | Path, title: str = "") -> Path:
    """Share of runs within 1 % / 5 % of the best known value, against evaluations."""
    methods = list(dict.fromkeys(runs["method"]))
    colors = _colors(methods)
    fig = Figure(figsize=(7.0, 4.5))
    ax = fig.subplots()
    k = np.arange(1, budget + 1)
    for m in methods:
        r = runs[runs["method"] == m]
        for column, style in (("evals_to_1pct", "-"), ("evals_to_5pct", "--")):
            hits = r[column].to_numpy(dtype=float)
            share = (hits[None, :] <= k[:, None]).mean(axis=1) if len(hits) else k * 0.0
            label = m if style == "-" else None
            ax.step(k, share, where="post", ls=style, color=colors[m], label=label)
    ax.set(xlabel="evaluations", ylabel="share of runs at target", ylim=(-0.02, 1.02))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2, title="solid: 1 %, dashed: 5 %", title_fontsize=7)
    return save_figure(fig, path, title)


def plot_final_designs(
    designs: pd.DataFrame, names: Sequence[str], path: str | Path, title: str = ""
) -> Path:
    """Each method's final best point, one panel per variable (unit cube: 0, 1 = bounds)."""
    methods = list(dict.fromkeys(designs["method"]))
    colors = _colors(methods)
    cols = min(3, len(names))
    rows = math.ceil(len(names) / cols)
    fig = Figure(figsize=(4.0 * cols, 2.6 * rows + 0.8), layout="constrained")
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False).ravel())
    rng = np.random.default_rng(0)
    for ax, name in zip(axes, names, strict=False):
        for i, m in enumerate(methods):
            u = designs.loc[designs["method"] == m, f"u_{name}"].to_numpy(dtype=float)
            ax.plot(i + rng.uniform(-0.15, 0.15, len(u)), u, ".", color=colors[m], ms=5)
        ax.set_title(name, fontsize=9)
        ax.set_ylim(-0.05, 1.05)
        ax.set_xticks(range(len(methods)), methods, rotation=60, fontsize=6)
        ax.grid(alpha=0.3, axis="y")
    for ax in axes[len(names) :]:
        ax.set_visible(False)
    return save_figure(fig, path, title or "final best design (unit cube of the variables)")
