"""The ``mvsblocks`` command: ``demo``, ``generate``, ``reconstruct``, ``evaluate``, ``panel``, ``study``, ``average``,
``train``.

Run ``mvsblocks --help`` or ``python -m mvsblocks --help``; ``mvsblocks --version`` prints the version.
Every command's options are one settings dataclass (:mod:`mvsblocks.apps.cli.options`,
:class:`~mvsblocks.apps.training.TrainConfig`, ...), whose flags the one options builder derives
(:func:`mvsblocks.apps.cli.options.add_arguments`) and turns back into the dataclass
(:func:`mvsblocks.apps.cli.options.options_from_args`), checked before anything is written. Errors are reported on
one line, ``mvsblocks COMMAND: error: ...``, exit status 2: a refused value as ``--flag: <message>``, an
existing output as ``--force: <message>``; so are disk errors (no space, a read-only file system, a folder
given as a file, no permission), which name the path (:mod:`mvsblocks.apps.cli.errors`).

Torch's CPU threads are set once per run (:func:`mvsblocks.apps.cli.threads.configure_threads`): ``--threads N``,
else ``OMP_NUM_THREADS`` / ``MKL_NUM_THREADS`` when set, else the cores the process may run on.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import os
import sys
import weakref
from collections.abc import Sequence
from pathlib import Path
from typing import Optional

from mvsblocks.apps.cli.errors import disk_error_message, is_write_failure
from mvsblocks.apps.cli.options import (
    GenerateOptions,
    OptionError,
    ProcessOptions,
    add_arguments,
    flags,
    options_from_args,
)
from mvsblocks.apps.cli.threads import THREAD_VARIABLES, configure_threads

__all__ = ["main"]

#: the bars :func:`_progress` made, closed before an error is printed so that it gets a line of its own
_BARS: weakref.WeakSet = weakref.WeakSet()
#: the parsed arguments that name what a command writes (named by a disk error that names no path)
_TARGETS = ("out", "output", "root")
#: the flag of every command's setting that replaces existing outputs
_FORCE = "--force"
_EPILOG = (
    f"CPU threads: torch's kernels use --threads N threads; without it, {' or '.join(THREAD_VARIABLES)} when "
    "set, else at most the cores this process may run on (os.sched_getaffinity). On a busy or shared machine the "
    "threads spin while they wait for each other: pass --threads 1, or start the command with "
    "OMP_WAIT_POLICY=PASSIVE in its environment (read when torch loads). Errors are one line on stderr, exit "
    "status 2."
)


def _progress(iterable, **kwargs):
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is an optional extra: degrade to a plain iterator
        return iterable
    bar = tqdm(iterable, disable=None, **kwargs)  # None: a bar on a terminal only, not in logs or pipes
    _BARS.add(bar)
    return bar


def _version() -> str:
    from importlib import metadata

    try:
        return metadata.version("mvsblocks")
    except metadata.PackageNotFoundError:  # run from a source tree that is not installed
        import mvsblocks

        return str(getattr(mvsblocks, "__version__", "unknown"))


def _demo(args: argparse.Namespace) -> int:
    from mvsblocks.apps.report import DemoConfig, run_demo

    folder = run_demo(options_from_args(DemoConfig, args), progress=_progress)
    print(f"report written to {(folder / 'report.html').resolve()}")
    print((folder / "metrics.md").read_text(encoding="utf-8").strip())
    return 0


def _generate(args: argparse.Namespace) -> int:
    from mvsblocks.synthetic import write_synthetic_scenes

    options = options_from_args(GenerateOptions, args)
    paths = write_synthetic_scenes(args.root, **dataclasses.asdict(options), progress=_progress)
    print(f"wrote {len(paths)} scene(s) in the evaluation layout under {args.root}")
    return 0


def _subcommand(sub, name: str, help: str, func, options: type, positionals: Optional[dict] = None):
    """The parser of command ``name``, whose settings class is ``options`` (``positionals``: dest → metavar)."""
    parser = sub.add_parser(name, help=help, description=help, epilog=_EPILOG)
    parser.set_defaults(func=func, options=options, positionals=positionals or {})
    return parser


def _build_parser() -> argparse.ArgumentParser:
    from mvsblocks.apps.report import DemoConfig

    parser = argparse.ArgumentParser(
        prog="mvsblocks", description="Multi-view stereo building blocks (DDR-Net).", epilog=_EPILOG
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress details (default: off)")
    parser.add_argument("--version", action="version", version=f"mvsblocks {_version()}")
    add_arguments(parser, ProcessOptions)
    sub = parser.add_subparsers(dest="command", required=True)

    text = (
        "the main job: an analytic scene, the plane sweep and the shipped DDRNet, fused and evaluated against the "
        "exact ground truth; writes a report folder (report.html)"
    )
    add_arguments(_subcommand(sub, "demo", text, _demo, DemoConfig), DemoConfig)

    text = "write synthetic scenes in the evaluation layout (images, cams, depths, masks, pair.txt)"
    gen = _subcommand(sub, "generate", text, _generate, GenerateOptions, {"root": "OUT"})
    gen.add_argument("root", metavar="OUT", help="output folder (created if missing)")
    add_arguments(gen, GenerateOptions)

    _add_reconstruct(sub)
    _add_evaluate(sub)
    _add_panel(sub)
    _add_study(sub)
    _add_average(sub)
    _add_train(sub)
    for command in sub.choices.values():  # the process options also after the command's name, listed last
        add_arguments(command.add_argument_group("process"), ProcessOptions)
    return parser


def _add_reconstruct(sub) -> None:
    from mvsblocks.apps.reconstruct import ReconstructConfig

    text = "depth maps, confidence and a fused coloured point cloud from an evaluation-layout scan or a COLMAP model"
    parser = _subcommand(sub, "reconstruct", text, _reconstruct, ReconstructConfig, {"input": "INPUT", "out": "--out"})
    parser.add_argument(
        "input", metavar="INPUT", help="a scan folder (images/, cams/, pair.txt), a COLMAP workspace or sparse model"
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder (required; created if missing)")
    add_arguments(parser, ReconstructConfig)  # with its nested fusion settings, in their own group


def _reconstruct(args: argparse.Namespace) -> int:
    from mvsblocks.apps.reconstruct import ReconstructConfig, reconstruct
    from mvsblocks.apps.reconstruct.sharding import RankFailedError

    config = options_from_args(ReconstructConfig, args)
    try:
        result = reconstruct(args.input, args.out, config, progress=_progress)
    except RankFailedError as error:  # another rank's error, which that rank reports itself: one line here
        return _error(args, error, str(error))
    if os.environ.get("RANK", "0") == "0":  # under torchrun, rank 0 alone reports the result
        done = len(result.depth_paths) - result.skipped_views
        print(
            f"{len(result.depth_paths)} depth map(s) in {result.out_dir / 'depths'} ({done} new, "
            f"{result.skipped_views} from an earlier run); {result.num_points} fused points in {result.ply}"
        )
    return 0


def _add_evaluate(sub) -> None:
    from mvsblocks.apps.evaluation import EvaluateConfig

    text = "depth maps against GT depth maps, and a fused cloud against GT points (DTU, F-score); writes JSON"
    parser = _subcommand(sub, "evaluate", text, _evaluate, EvaluateConfig, {"reconstruction": "RECONSTRUCTION"})
    parser.add_argument(
        "reconstruction", metavar="RECONSTRUCTION", help="a `mvsblocks reconstruct` folder, or a .ply point cloud"
    )
    add_arguments(parser, EvaluateConfig)


def _evaluate(args: argparse.Namespace) -> int:
    from mvsblocks.apps.evaluation import EvaluateConfig, evaluation_summary, run_evaluation

    result = run_evaluation(args.reconstruction, options_from_args(EvaluateConfig, args))
    print(evaluation_summary(result))  # units, thresholds, both sections, where the JSON went
    return 0


def _add_panel(sub) -> None:
    from mvsblocks.apps.panel import PanelConfig

    text = (
        "networks against classical plane sweeps on held-out realistic synthetic scenes, per condition "
        "(texture-less, specular, stereo, wide baseline, far range, low light, noise); prints tables, writes JSON"
    )
    parser = _subcommand(sub, "panel", text, _panel, PanelConfig)
    add_arguments(parser, PanelConfig)


def _panel(args: argparse.Namespace) -> int:
    from mvsblocks.apps.panel import PanelConfig, panel_table, run_panel

    report = run_panel(options_from_args(PanelConfig, args), progress=_progress)
    for metric in ("relative_mae", "bad_1", "bad_2", "stage1_coverage", "stage2_coverage"):
        table = panel_table(report, metric)
        if table:
            print(table)
    if report["config"]["out"] is not None:
        print(f"results written to {report['config']['out']}")
    return 0


def _add_average(sub) -> None:
    from mvsblocks.apps.training.average import AverageConfig

    text = (
        "the uniform mean of the parameters of several checkpoints of one model (a model soup); writes a weights "
        "file for --checkpoint and --init-weights"
    )
    parser = _subcommand(sub, "average", text, _average, AverageConfig, {"checkpoints": "CHECKPOINT"})
    parser.add_argument(
        "checkpoints", metavar="CHECKPOINT", nargs="+", help="shipped weights, checkpoint files or run folders"
    )
    add_arguments(parser, AverageConfig)


def _average(args: argparse.Namespace) -> int:
    from mvsblocks.apps.training.average import AverageConfig, write_average

    path = write_average(args.checkpoints, options_from_args(AverageConfig, args))
    print(f"mean of {len(args.checkpoints)} checkpoints written to {path}")
    return 0


def _add_study(sub) -> None:
    from mvsblocks.apps.study import StudyConfig

    text = (
        "the range study: CasMVSNet's fixed, UCSNet's variance and DDR-Net's learned ranges (with and without the "
        "clamp-refined loss), each trained at several seeds under one budget and scored on exact ground truth; "
        "resumable; writes study.json, figures/ and tables.md to --out"
    )
    parser = _subcommand(sub, "study", text, _study, StudyConfig)
    add_arguments(parser, StudyConfig)


def _study(args: argparse.Namespace) -> int:
    from mvsblocks.apps.study import StudyConfig, run_study
    from mvsblocks.apps.study.report import study_tables, write_figures

    config = options_from_args(StudyConfig, args)
    report = run_study(config, progress=_progress)
    root = Path(str(config.out))
    write_figures(report, root / "figures")
    tables = study_tables(report)
    (root / "tables.md").write_text(tables, encoding="utf-8")
    print(tables)
    print(f"results written to {root / 'study.json'}; figures in {root / 'figures'}")
    return 0


def _add_train(sub) -> None:
    from mvsblocks.apps.training import TrainConfig, add_train_arguments

    text = "train DDRNet (or the fixed/variance baselines)"
    add_train_arguments(_subcommand(sub, "train", text, _train, TrainConfig, {"config": "--config"}))


def _train(args: argparse.Namespace) -> int:
    from mvsblocks.apps.training import run_from_args

    result = run_from_args(args, progress=_progress)
    if result.checkpoint is not None:  # rank 0 writes, and reports
        print(f"trained to epoch {result.epoch + 1}, step {result.step}; checkpoint {result.checkpoint}")
        if result.metrics:
            last = result.metrics[-1]
            shown = {k: v for k, v in last.items() if isinstance(v, (int, float)) and not isinstance(v, bool)}
            print("last validation: " + ", ".join(f"{k} {v:.4g}" for k, v in shown.items()))
    return 0


def _target(args: argparse.Namespace) -> Optional[str]:
    """What the command writes (``--out``, ``--output``, ``OUT``), for a disk error that names no path."""
    given = [getattr(args, name) for name in _TARGETS if getattr(args, name, None)]
    return str(given[0]) if given else None


def _run(args: argparse.Namespace) -> int:
    configure_threads(options_from_args(ProcessOptions, args).threads)
    return int(args.func(args) or 0)


def _named(args: argparse.Namespace, error: BaseException, message: str) -> str:
    """``message`` after the flag the error is about, when the command's settings know it.

    A refused value (:class:`~mvsblocks.apps.cli.options.OptionError`) names its flags itself; an existing output of
    a command with a ``--force`` flag is about it; a typed input error names its ``argument``,
    a field (or a positional argument) of the command.
    """
    if isinstance(error, OptionError) or not hasattr(args, "options"):
        return message
    named = {**flags(args.options), **args.positionals}
    named |= {path.rsplit(".", 1)[-1]: flag for path, flag in named.items() if "." in path}
    if isinstance(error, FileExistsError) and not error.strerror and _FORCE in named.values():
        return f"{_FORCE}: {message}"
    argument = getattr(error, "argument", None)  # mvsblocks.validation's typed errors
    return f"{named[argument]}: {message}" if isinstance(argument, str) and argument in named else message


def _error(args: argparse.Namespace, error: BaseException, message: str) -> int:
    for bar in list(_BARS):
        bar.close()  # end a bar's line before the error's
    print(f"mvsblocks {args.command}: error: {_named(args, error, message)}", file=sys.stderr)
    return 2


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Entry point of the ``mvsblocks`` console script."""
    parser = _build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(message)s")
    try:
        return _run(args)
    except OSError as error:  # FileExistsError and FileNotFoundError of mvsblocks, and the disk's own errors
        return _error(args, error, disk_error_message(error, _target(args)))
    except RuntimeError as error:
        if not is_write_failure(error):  # torch.save's for a failed write (the disk's OSError is its context)
            raise
        return _error(args, error, disk_error_message(error, _target(args)))
    except (ValueError, ImportError, FloatingPointError) as error:
        # FloatingPointError: mvsblocks.apps.training.NonFiniteError (a non-finite loss, gradient or weight)
        return _error(args, error, str(error))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
