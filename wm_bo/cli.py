"""The ``wm-bo`` command: parses arguments and calls the library; no logic of its own.

Bad input (a DV name or value, a config, a run folder that does not match, a missing file), a
:class:`~wm_bo.errors.UserInputError`, is exit status 2 with one line on stderr that starts
with ``error:``; a run its environment stopped (:class:`~wm_bo.errors.RunStoppedError`) is exit
status 1 with one such line. This is the only place where those errors are caught; any other
exception is a bug and shows its traceback (exit status 1).
"""

from __future__ import annotations

import argparse
import dataclasses
import signal
import sys
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, NoReturn, TextIO

from wm_bo import __version__
from wm_bo.bo.validation import suggestion
from wm_bo.design_space import DV_BY_NAME, DesignError, design_text, make_design
from wm_bo.errors import FaultWarning, MissingFileError, RunStoppedError, UserInputError

if TYPE_CHECKING:
    from wm_bo.washer.simulate import SimulationSettings

MAX_DURATION_S = 3600.0
MIN_DURATION_S = 0.05
MAX_SEEDS = 10_000
FILE_OUTPUTS = ("export", "best-known", "study-time")
"""Commands whose ``--out`` is a file (its folder must be writable), not a folder."""

DESCRIPTION = """\
Design a front-loading washing machine's suspension by simulation. wm-bo simulates the
machine's 120 s spin-up in MuJoCo for any setting of its nine design variables (spin speed,
springs, dampers, counterweight; Table 1 of the paper) and finds the setting with the least
vibration (the smallest peak X displacement of the tub's front-top sensor) by Bayesian
optimisation (a Gaussian process and a genetic algorithm, as in the paper). Each command
writes its results to a folder you name: CSV, JSON and figures."""

EXAMPLES = """\
examples:
  wm-bo simulate --set K=0.8 --out runs/one        one design, its response and plot
  wm-bo sweep --out runs/sweep                     each design variable in turn
  wm-bo optimize configs/smoke.toml --out runs/s   a case study (add --resume after a stop)
  wm-bo reproduce --out results/paper              the paper's results, with REPORT.md

'wm-bo COMMAND --help' describes each command. The paper's case-study configs, smoke.toml
and the studies ship with the package: 'reproduce' finds them without a checkout, and
'optimize' and 'study' take their bare names (smoke.toml, quick.toml)."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors follow the one-line ``error:`` rule."""

    def error(self, message: str) -> NoReturn:  # noqa: D102 (argparse's hook)
        self.exit(2, f"error: {message}; see '{self.prog} --help'\n")


def _duration(text: str) -> float:
    # At least a few steps of the largest timestep a run may take (10 ms): a shorter run has
    # no step to take a peak over.
    allowed = f"allowed: seconds in [{MIN_DURATION_S:g}, {MAX_DURATION_S:g}]"
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number; {allowed}") from None
    if not MIN_DURATION_S <= value <= MAX_DURATION_S:
        raise argparse.ArgumentTypeError(f"{text} is out of range; {allowed}")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed; allowed: an integer >= 0")
    return value


def _workers(text: str) -> int:
    """A count of local processes (``--workers``, ``--jobs``): the bound ``evaluator.workers`` has.

    Checked here, before any folder or process exists: thousands of workers fill the memory.
    """
    from wm_bo.evaluators import check_workers, workers_allowed

    try:
        return check_workers(int(text))
    except (ValueError, UserInputError):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not allowed; allowed: {workers_allowed()}"
        ) from None


def _positive(text: str) -> int:
    value = _count(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed; allowed: an integer >= 1")
    return value


def _seed_list(text: str) -> tuple[int, ...]:
    """``"0-4"`` or ``"0,3,7"`` (or both, comma-separated) to a tuple of distinct seeds."""
    seeds: list[int] = []
    try:
        for part in text.split(","):
            low, _, high = part.strip().partition("-")
            first, last = int(low), int(high) if high else int(low)
            # A study of more seeds than this is a typo (and the list itself would fill memory).
            if first < 0 or last < first or len(seeds) + last - first >= MAX_SEEDS:
                raise ValueError
            seeds += range(first, last + 1)
    except ValueError:
        seeds = []
    if not seeds or len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not allowed; allowed: distinct seeds >= 0 as A-B ranges or a "
            f"comma-separated list, e.g. 0-4 or 0,2,5, at most {MAX_SEEDS} of them"
        )
    return tuple(seeds)


def parse_sets(items: Sequence[str] | None) -> dict[str, float]:
    """``["W=1000", "K=0.8"]`` to ``{"W": 1000.0, "K": 0.8}``.

    Raises:
        DesignError: for a malformed item, an unknown DV or a value that is not a number
            (ranges are checked where the design is built).

    """
    values: dict[str, float] = {}
    for item in items or ():
        name, sep, text = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise DesignError(
                f"--set {item!r}: expected NAME=VALUE with NAME one of {', '.join(DV_BY_NAME)}"
            )
        dv = DV_BY_NAME.get(name)
        if dv is None:
            raise DesignError(
                f"--set {name}: unknown design variable{suggestion(name, DV_BY_NAME)}; "
                f"allowed: {', '.join(DV_BY_NAME)}"
            )
        try:
            values[name] = float(text)
        except ValueError:
            raise DesignError(
                f"--set {name}={text!r} is not a number; allowed: [{dv.lower:g}, {dv.upper:g}] "
                f"{dv.unit}"
            ) from None
    return values


def _settings(duration: float | None) -> SimulationSettings:
    from wm_bo.washer.simulate import SimulationSettings  # MuJoCo: not for bad input

    return SimulationSettings() if duration is None else SimulationSettings(duration=duration)


def _cmd_simulate(args: argparse.Namespace) -> int:
    values = make_design(parse_sets(args.set))  # before MuJoCo loads: a bad DV is answered at once
    from wm_bo.experiment.run_figures import figures_for_dir
    from wm_bo.experiment.single import simulate_to_dir

    result = simulate_to_dir(values, args.out, settings=_settings(args.duration), force=args.force)
    figures_for_dir(args.out)
    if result.status != "ok":
        print(f"simulation failed: {result.reason} (written to {args.out})", file=sys.stderr)
        return 1
    print(f"max |X| = {result.objective_mm:.4f} mm ({result.wall_time_s:.2f} s); wrote {args.out}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    values = make_design(parse_sets(args.set))  # before MuJoCo loads: a bad DV is answered at once
    from wm_bo.experiment.single import export_mjcf

    print(f"wrote {export_mjcf(values, args.out)}")
    return 0


def _cmd_sweep(args: argparse.Namespace) -> int:
    from wm_bo.evaluators import make_evaluator
    from wm_bo.experiment.run_figures import figures_for_dir
    from wm_bo.experiment.sweep import run_sweep, trend_directions

    with make_evaluator("process", args.workers) as evaluator:
        sweep = run_sweep(
            args.out,
            settings=_settings(args.duration),
            evaluator=evaluator,
            progress=not args.quiet,
        )
    figures_for_dir(args.out)
    print(trend_directions(sweep).to_string())
    print(f"wrote {Path(args.out) / 'sweep.csv'}")
    return 0


def _found(name: str, path: Path) -> Path:
    """``path``, the file ``name`` was found as; a packaged one is said on stderr."""
    if path != Path(name):
        note = f"note: {name} is not in the working folder; using the packaged {path}"
        print(note, file=sys.stderr)
    return path


def _cmd_optimize(args: argparse.Namespace) -> int:
    from wm_bo.experiment.config_file import find_config, read_config

    path = _found(args.config, find_config(args.config, "config"))
    # The file and its keys before torch and MuJoCo load: a typo is answered at once.
    read_config(path)
    from wm_bo.experiment.config import load_config
    from wm_bo.experiment.run_figures import figures_for_dir
    from wm_bo.experiment.runner import run_optimization

    config = load_config(path).with_seed(args.seed).with_scheduler(args.scheduler)
    summary = run_optimization(config, args.out, resume=args.resume, progress=not args.quiet)
    best = summary.best
    if best is None:
        print(f"every evaluation failed; wrote {args.out}", file=sys.stderr)
        return 1
    # The evaluation's number, as the progress bar, history.csv and summary.json count it.
    where = f"infill {best.infill_iteration}" if best.phase == "infill" else f"{best.phase} point"
    print(
        f"best max |X| = {best.objective:.4f} mm at evaluation {best.iteration} ({where}); "
        f"wrote {args.out}"
    )
    print(f"best design: {design_text(best.design)}")
    if summary.complete:
        figures = figures_for_dir(args.out)
        print(f"figures: {', '.join(str(p) for p in figures)}")
    return 0


def _cmd_figures(args: argparse.Namespace) -> int:
    from wm_bo.experiment.run_figures import figures_for_dir
    from wm_bo.experiment.study import STUDY_JSON
    from wm_bo.experiment.study_report import redraw_figures

    for run_dir in args.run_dirs:
        try:
            if (Path(run_dir) / STUDY_JSON).exists():
                paths = redraw_figures(run_dir)  # the study's figures/<problem>/
            else:
                paths = figures_for_dir(run_dir)
        except FileNotFoundError as err:
            # figures_for_dir's documented answer to a folder that holds no run.
            raise MissingFileError(str(err)) from err
        for path in paths:
            print(path)
        if _lacks_timeseries(Path(run_dir)):
            print(
                f"note: {run_dir} lacks its standard or best time series (committed results "
                "leave them out), so standard_vs_optimum.png is not drawn",
                file=sys.stderr,
            )
    return 0


def _lacks_timeseries(run_dir: Path) -> bool:
    """Whether ``run_dir`` is a complete run that wrote both time series and lacks one now.

    A run writes them when it finishes with a standard design and a best one (a study's
    baselines and a run whose every evaluation failed write none or one).
    """
    from wm_bo.experiment.records import RunSummary
    from wm_bo.experiment.runner import BEST_TIMESERIES, STANDARD_TIMESERIES
    from wm_bo.experiment.store import HISTORY, SUMMARY

    if not (run_dir / HISTORY).exists() or not (run_dir / SUMMARY).exists():
        return False
    summary = RunSummary.from_json(run_dir / SUMMARY)
    if not summary.complete or summary.standard is None or summary.best is None:
        return False
    return not all((run_dir / n).exists() for n in (STANDARD_TIMESERIES, BEST_TIMESERIES))


def _cmd_reproduce(args: argparse.Namespace) -> int:
    from wm_bo.experiment.paper import reproduce

    report = reproduce(
        args.out,
        configs_dir=args.configs,
        workers=args.workers,
        duration=args.duration,
        progress=not args.quiet,
    )
    print(f"wrote {report}")
    return 0


def _cmd_variants(args: argparse.Namespace) -> int:
    from wm_bo.experiment.variants import run_variants

    report = run_variants(
        args.out,
        variants=args.variant,
        configs_dir=args.configs,
        workers=args.workers,
        duration=args.duration,
        budget=(args.n_init, args.n_iter),
        progress=not args.quiet,
    )
    print(f"wrote {report}")
    return 0


def _cmd_study(args: argparse.Namespace) -> int:
    from wm_bo.experiment.config_file import find_config

    path = _found(args.study, find_config(args.study, "study", "studies"))
    from wm_bo.experiment.study import load_study, run_study
    from wm_bo.experiment.study_report import write_outputs

    study = load_study(path)
    if args.quick:
        study = study.quick()
    if args.seeds:
        extra = [s for s in args.seeds if s not in study.seeds]
        if extra:
            raise UserInputError(
                f"--seeds: seed {extra[0]} is not one of the study's; allowed: "
                f"{', '.join(map(str, study.seeds))}"
            )
        study = dataclasses.replace(study, seeds=tuple(args.seeds))
    result = run_study(
        study,
        args.out,
        resume=args.resume,
        jobs=args.jobs,
        progress=not args.quiet,
        scheduler=args.scheduler,
        cache=not args.no_cache,
    )
    command = " ".join(["wm-bo study", args.study, "--out", str(args.out)])
    command += " --quick" * args.quick + " --resume" * args.resume
    command += f" --jobs {args.jobs}" if args.jobs else ""
    command += f" --scheduler {args.scheduler}" if args.scheduler else ""
    command += f" --seeds {','.join(map(str, args.seeds))}" if args.seeds else ""
    command += " --no-cache" * args.no_cache
    report = write_outputs(args.out, study, {**result, "command": command})
    print(f"wrote {report}")
    for key, error in result["errors"].items():
        print(f"run {key} failed: {error}", file=sys.stderr)
    return 1 if result["errors"] else 0


def _output_file(out: str) -> Path:
    """``--out`` of a command that writes one file: not a folder."""
    if Path(out).is_dir():
        raise UserInputError(f"--out {out} is a folder; allowed: a file's path")
    return Path(out)


def _cmd_best_known(args: argparse.Namespace) -> int:
    from wm_bo.experiment.best_known import write_best_known

    _output_file(args.out)

    result, skipped = write_best_known(args.folders, args.out)
    if skipped:
        print(f"note: {skipped} runs of other model or simulation settings skipped")
    for problem, entry in result.items():
        bounds = ", ".join(f"{k} {v}" for k, v in entry["at_bound"].items())
        print(f"{problem}: {entry['value']:.4f} mm ({entry['source']}); {bounds}")
    return 0


def _cmd_study_time(args: argparse.Namespace) -> int:
    from wm_bo.experiment.study_time import study_time_text

    out = _output_file(args.out) if args.out else None
    text = study_time_text(Path(args.study_dir))
    print(text, end="")
    if out is not None:
        out.write_text(text)
    return 0


def _cmd_study_compare(args: argparse.Namespace) -> int:
    from wm_bo.experiment.study_compare import comparison_text

    text, same = comparison_text(Path(args.rerun), Path(args.committed))
    print(text, end="")
    return 0 if same else 1


def _add_result_commands(command: Callable[[str, str], argparse.ArgumentParser]) -> None:
    """Register ``best-known``, ``study-time`` and ``study-compare``: what study folders hold."""
    p = command(
        "best-known",
        "the best design of each washer problem over study folders: the best_known JSON a "
        "study reads",
    )
    p.add_argument("folders", nargs="+", type=Path, metavar="FOLDER", help="study folders")
    p.add_argument("--out", required=True, metavar="FILE.json")
    p.set_defaults(func=_cmd_best_known)

    p = command("study-time", "where a study folder's run time goes, per method and per seed")
    p.add_argument("study_dir", metavar="STUDY_DIR", help="a study folder (runs.csv)")
    p.add_argument("--out", default=None, metavar="FILE.txt", help="also write the text here")
    p.set_defaults(func=_cmd_study_time)

    p = command(
        "study-compare",
        "a rerun's histories against a committed study's, with the runs' wall times (exit "
        "status 1 if any differs)",
    )
    p.add_argument("rerun", metavar="RERUN", help="the rerun's study folder")
    p.add_argument("committed", metavar="COMMITTED", help="the committed study folder")
    p.set_defaults(func=_cmd_study_compare)


def _add_study_command(command: Callable[[str, str], argparse.ArgumentParser]) -> None:
    """Register ``wm-bo study``."""
    p = command("study", "many runs over problems, methods and seeds: runs.csv, figures, REPORT.md")
    p.add_argument(
        "study",
        metavar="STUDY.toml",
        help="a study file, e.g. configs/studies/quick.toml; a bare name that is not in the "
        "working folder (quick.toml, or quick) is one of the packaged studies",
    )
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--resume", action="store_true", help="continue the study in DIR")
    p.add_argument(
        "--jobs",
        type=_workers,
        default=0,
        metavar="N",
        help="runs at a time (default 0: one per core)",
    )
    p.add_argument(
        "--scheduler",
        default="",
        metavar="tcp://HOST:PORT",
        help="run the runs on this Dask cluster (the --out folder shared with its workers)",
    )
    p.add_argument(
        "--quick", action="store_true", help="2 seeds, tiny budgets, 5 s simulations: a check"
    )
    p.add_argument(
        "--seeds",
        type=_seed_list,
        default=None,
        metavar="A-B|A,B,...",
        help="run only these of the study's seeds now (a study in pieces: each piece's report "
        "covers its seeds; a last run without --seeds reuses them all)",
    )
    p.add_argument(
        "--no-cache",
        action="store_true",
        help="simulate every run's starting design in that run (default: each seed's shared "
        "starting design and the standard design are simulated once and kept in DIR/cache; "
        "the histories are the same either way)",
    )
    p.set_defaults(func=_cmd_study)


def _add_design_commands(command: Callable[[str, str], argparse.ArgumentParser]) -> None:
    """Register ``simulate``, ``export`` and ``sweep``: one design, its model, Fig 9."""
    units = ", ".join(f"{name} ({dv.unit})" for name, dv in DV_BY_NAME.items())
    dv_help = f"set a DV: one of {units}; repeatable"
    p = command("simulate", "simulate one design: summary.json, timeseries.csv, response.png")
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help=dv_help)
    p.add_argument("--duration", type=_duration, metavar="S", help="simulated time (default 120)")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument(
        "--force",
        action="store_true",
        help="replace a folder that holds another design's simulation (the same design is "
        "simply rerun)",
    )
    p.set_defaults(func=_cmd_simulate)

    p = command("export", "write the MJCF model that simulate runs (its spin profile not included)")
    p.description = (
        "Write the exact MJCF model that simulate runs, options included, but not its spin "
        "profile: the drum's speed is the target of the drum_servo actuator (its ctrl, in "
        "rad/s), which simulate sets at every step, so in MuJoCo's viewer the drum stands "
        "still until that control is set. The file's opening comment says so too."
    )
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help=dv_help)
    p.add_argument("--out", required=True, metavar="FILE.xml")
    p.set_defaults(func=_cmd_export)

    p = command("sweep", "one-at-a-time parametric analysis (paper Fig 9): sweep.csv, sweep.png")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--duration", type=_duration, metavar="S", help="simulated time (default 120)")
    p.add_argument(
        "--workers",
        type=_workers,
        default=0,
        metavar="N",
        help="worker processes (default 0: every core)",
    )
    p.set_defaults(func=_cmd_sweep)


def _add_run_commands(command: Callable[[str, str], argparse.ArgumentParser]) -> None:
    """Register ``optimize`` and ``figures``."""
    p = command("optimize", "run (or resume) a case study from a TOML config")
    p.add_argument(
        "config",
        metavar="CONFIG",
        help="a TOML config, e.g. configs/smoke.toml; a bare name that is not in the working "
        "folder (smoke.toml, or smoke) is one of the packaged configs",
    )
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument("--seed", type=_count, metavar="N", help="override the config's seed")
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue the run in DIR without re-running finished evaluations",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the simulations on the Dask cluster whose scheduler is at ADDRESS "
        "(tcp://host:port); sets evaluator.kind = 'dask' and evaluator.address",
    )
    p.set_defaults(func=_cmd_optimize)

    p = command(
        "figures",
        "draw the figures of optimize, sweep, simulate or study folders again (a study's: "
        "figures/<problem>/ from its tables; a study's run: its own)",
    )
    p.add_argument("run_dirs", nargs="+", metavar="RUN_DIR")
    p.set_defaults(func=_cmd_figures)


def _add_paper_commands(command: Callable[[str, str], argparse.ArgumentParser]) -> None:
    """Register ``reproduce`` and ``variants``: the paper, and what its model's choices change."""
    p = command("reproduce", "the paper end to end: sweep, four case studies, figures, REPORT.md")
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument(
        "--configs",
        default=None,
        metavar="DIR",
        help="folder with case1_5dv_lb.toml ... case2_9dv_ei.toml (default: the packaged configs/)",
    )
    p.add_argument(
        "--workers",
        type=_workers,
        default=0,
        metavar="N",
        help="worker processes for the sweep (default 0: every core)",
    )
    p.add_argument(
        "--duration",
        type=_duration,
        metavar="S",
        help="simulated time of the standard run and the sweep (default 120; the case "
        "studies use their configs)",
    )
    p.set_defaults(func=_cmd_reproduce)

    p = command(
        "variants",
        "the Fig 9 sweep and a short 5-DV optimisation under each model variant: REPORT.md",
    )
    p.add_argument("--out", required=True, metavar="DIR")
    p.add_argument(
        "--variant",
        action="append",
        metavar="NAME",
        help="run only this variant (repeatable; default: all of wm_bo.experiment.variants)",
    )
    p.add_argument("--configs", default=None, metavar="DIR", help="folder with case1_5dv_ei.toml")
    p.add_argument("--workers", type=_workers, default=0, metavar="N", help="default 0: every core")
    p.add_argument("--duration", type=_duration, metavar="S", help="simulated time (default 120)")
    p.add_argument("--n-init", type=_positive, default=20, metavar="N", help="LHS points (20)")
    p.add_argument("--n-iter", type=_count, default=30, metavar="N", help="EI infills (30)")
    p.set_defaults(func=_cmd_variants)


def _window(text: str) -> tuple[float, float]:
    """``--window T0:T1``: simulated seconds, ``0 <= T0 < T1`` (the run's end is checked later)."""
    try:
        start, end = (float(v) for v in text.split(":"))
    except ValueError:
        start, end = -1.0, -1.0
    if not (0.0 <= start < end <= MAX_DURATION_S):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not allowed; allowed: T0:T1 in seconds with 0 <= T0 < T1, e.g. 4:7"
        )
    return start, end


def _magnify(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not 0.0 < value <= 1000.0:  # NaN fails too
        raise argparse.ArgumentTypeError(f"{text!r} is not allowed; allowed: a factor in (0, 1000]")
    return value


def _fps(text: str) -> int:
    value = _positive(text)
    if value > 100:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not allowed; allowed: an integer in [1, 100]"
        )
    return value


def _size(text: str) -> tuple[int, int]:
    """``--size WxH`` in pixels, each in [16, 4096]."""
    try:
        width, height = (int(v) for v in text.lower().split("x"))
    except ValueError:
        width, height = 0, 0
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        raise argparse.ArgumentTypeError(
            f"{text!r} is not allowed; allowed: WxH in pixels, each in [16, 4096], e.g. 800x600"
        )
    return width, height


def _cmd_render(args: argparse.Namespace) -> int:
    from wm_bo.render import RenderOptions, render_film

    options = RenderOptions(
        magnify=args.magnify,
        window=args.window,
        fps=args.fps,
        size=args.size,
        compare={"standard": {}} if args.compare else None,
    )
    design = parse_sets(args.set)
    path, frames = render_film(
        design, args.out_file, settings=_settings(args.duration), options=options
    )
    print(f"wrote {path} ({frames} frames)")
    return 0


def _cmd_view(args: argparse.Namespace) -> int:
    from wm_bo.render import view_run

    design = parse_sets(args.set)
    view_run(design, settings=_settings(args.duration), magnify=args.magnify, window=args.window)
    return 0


def _motion_options(p: argparse.ArgumentParser, window_help: str) -> None:
    """The options ``render`` and ``view`` share: the design, its run, the magnification."""
    dv_help = f"set a DV (Table 1 units): one of {', '.join(DV_BY_NAME)}; repeatable"
    p.add_argument("--set", action="append", metavar="NAME=VALUE", help=dv_help)
    p.add_argument("--duration", type=_duration, metavar="S", help="simulated time (default 120)")
    p.add_argument(
        "--magnify",
        type=_magnify,
        default=20.0,
        metavar="N",
        help="factor on the tub's displacement from its start pose (default 20; 1: true scale)",
    )
    p.add_argument("--window", type=_window, metavar="T0:T1", help=window_help)


def _add_motion_commands(command: Callable[[str, str], argparse.ArgumentParser]) -> None:
    """Register ``render`` and ``view``: one design's run replayed (``docs/render.md``)."""
    p = command("render", "a film (GIF, or MP4 with ffmpeg) of the tub's motion in one run")
    _motion_options(p, "simulated seconds shown (default: 1.5 s either side of the peak |X|)")
    # Not dest "out": main's folder checks are for folders; render checks its file itself.
    p.add_argument("--out", dest="out_file", required=True, metavar="FILE.gif|FILE.mp4")
    p.add_argument(
        "--compare",
        choices=["standard"],
        help="the standard design beside it: with --window the same times, without it each "
        "run's own peak",
    )
    p.add_argument(
        "--fps",
        type=_fps,
        default=25,
        metavar="N",
        help="frames per simulated and played second (default 25: real time)",
    )
    p.add_argument(
        "--size",
        type=_size,
        default=(800, 600),
        metavar="WxH",
        help="frame size in pixels (default 800x600)",
    )
    p.set_defaults(func=_cmd_render)

    p = command("view", "MuJoCo's interactive viewer replaying one run (needs a display)")
    _motion_options(p, "simulated seconds replayed, over and over (default: the whole run)")
    p.set_defaults(func=_cmd_view)


def build_parser() -> argparse.ArgumentParser:
    """The ``wm-bo`` argument parser."""
    parser = _Parser(
        prog="wm-bo",
        description=DESCRIPTION,
        epilog=EXAMPLES,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"wm-bo {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def command(name: str, help: str) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help, description=help)
        p.add_argument("--quiet", action="store_true", help="no progress bar")
        return p

    _add_design_commands(command)
    _add_run_commands(command)
    _add_paper_commands(command)
    _add_study_command(command)
    _add_result_commands(command)
    _add_motion_commands(command)
    return parser


def _exit_on_signal(signum: int, _frame: object) -> None:
    # Python's default for SIGTERM ends the process without unwinding, which leaves the
    # process pool's workers behind, idle, for ever; its default for SIGINT (Ctrl-C) raises
    # KeyboardInterrupt wherever the main thread is, a traceback for the user. Raising
    # SystemExit runs the evaluators' ``close`` (their ``with`` blocks, which stop the
    # workers); every finished history row is already on disk, so ``--resume`` continues.
    # A second Ctrl-C while that unwinding stops the workers would cut it short and leave
    # them behind, so further signals are ignored from here to the exit.
    for s in _SIGNALS:
        signal.signal(s, signal.SIG_IGN)
    raise _SignalExit(128 + signum)


class _SignalExit(SystemExit):
    """The exit a signal asked for (main then leaves further signals ignored)."""


_SIGNALS = (signal.SIGTERM, signal.SIGINT)


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: TextIO | None = None,
    line: str | None = None,
) -> None:
    """Faults a run survived as one ``warning:`` line; other warnings as Python shows them."""
    if issubclass(category, FaultWarning):
        print(f"warning: {' '.join(str(message).split())}", file=sys.stderr)
    else:
        _python_showwarning(message, category, filename, lineno, file, line)


_python_showwarning = warnings.showwarning


def _print_error(err: BaseException) -> None:
    message = " ".join(str(err).split()) or type(err).__name__
    print(f"error: {message}", file=sys.stderr)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``wm-bo`` command; returns the exit status."""
    args = build_parser().parse_args(argv)
    previous = {s: signal.signal(s, _exit_on_signal) for s in _SIGNALS}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", FaultWarning)
            warnings.showwarning = _show_warning
            out = getattr(args, "out", None)
            if out is not None:
                from wm_bo.experiment.store import (
                    FOLDER_MARKERS,
                    OutputFolderError,
                    check_folder_command,
                    run_lock,
                    writable_folder,
                )

                if not out.strip():
                    # Path("") is the current folder: the files would land there, unasked.
                    raise OutputFolderError(f"--out {out!r} is empty; allowed: a folder's path")
                # Before any simulation runs: a folder that cannot be written is bad input, and
                # so is one that holds another command's files (they would mix).
                writable_folder(Path(out).parent if args.command in FILE_OUTPUTS else out)
                if args.command in FOLDER_MARKERS:
                    check_folder_command(out, args.command)
                # One writer per folder, the whole command long (the library functions that
                # Python callers use take the same lock, nested).
                if args.command in FOLDER_MARKERS:
                    with run_lock(out):
                        return args.func(args)
            return args.func(args)
    except UserInputError as err:
        _print_error(err)
        return 2
    except RunStoppedError as err:
        _print_error(err)
        return 1
    except _SignalExit:
        previous.clear()  # exiting on a signal: the next one must not end the process early
        raise
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
