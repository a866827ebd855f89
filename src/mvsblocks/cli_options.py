"""The options of ``mvsblocks generate`` as a frozen settings dataclass, and building options from flags.

``mvsblocks demo`` takes :class:`mvsblocks.report.DemoConfig`, ``mvsblocks reconstruct``
:class:`mvsblocks.reconstruct.ReconstructConfig` (with its nested fusion settings).

Like :class:`~mvsblocks.training.TrainConfig` for ``mvsblocks train``, each field is a
:func:`mvsblocks.settings.setting`: its flag, help text and default come from the declaration, and
``__post_init__`` checks the values, so a bad option is refused before anything is computed or written.
Fields carry the names of the library parameters they feed (``num_views`` → ``--views``), so an error
raised deeper down, which names the parameter, is translated to the flag by
:func:`mvsblocks.settings.flag_message`.

Example:
    >>> GenerateOptions(num_scenes=2).image_format
    'png'
    >>> GenerateOptions(height=100)
    Traceback (most recent call last):
    ...
    ValueError: `height` must be a multiple of 32, e.g. 96 or 128; got 100
"""

from __future__ import annotations

import argparse
import dataclasses
import typing
from dataclasses import dataclass
from typing import Any, Optional, TypeVar

from mvsblocks._checks import check_choice, check_positive_int
from mvsblocks.models.config import DDRNetConfig
from mvsblocks.option_checks import check_size_multiples
from mvsblocks.settings import documented, field_choices, setting

__all__ = ["GenerateOptions", "ProcessOptions", "options_from_args"]

T = TypeVar("T")


def _check_scene(options: Any) -> None:
    """The rig and sweep sizes shared by both commands: sizes the shipped network can take."""
    check_positive_int(options.num_views, "num_views", 2)
    check_positive_int(options.num_depth, "num_depth", 2)
    check_size_multiples({"height": options.height, "width": options.width}, DDRNetConfig().size_multiple)
    for field in dataclasses.fields(options):
        choices = field_choices(field)
        if choices is not None:
            check_choice(getattr(options, field.name), field.name, choices)


@documented
@dataclass(frozen=True)
class GenerateOptions:
    """Options of ``mvsblocks generate`` (the keyword arguments of ``write_synthetic_scenes``)."""

    num_scenes: int = setting(1, "Scenes to write (scan1, scan2, ...).", flag="--scenes", metavar="N")
    seed: int = setting(0, "Dataset seed (scene i is item i of SyntheticMVSDataset with this seed).")
    num_views: int = setting(5, "V, views per scene (each with GT depth and mask).", flag="--views", metavar="V")
    height: int = setting(256, "Image height (a multiple of 32).", metavar="H")
    width: int = setting(320, "Image width (a multiple of 32).", metavar="W")
    num_depth: int = setting(192, "D0, the planes of each view's depth range.", flag="--planes", metavar="D0")
    image_format: str = setting("png", "File format of the images.", choices=("png", "jpg"))
    overwrite: bool = setting(False, "Overwrite existing scene folders.", flag="--force")

    def __post_init__(self) -> None:
        check_positive_int(self.num_scenes, "num_scenes", 1)
        _check_scene(self)


@documented
@dataclass(frozen=True)
class ProcessOptions:
    """Options of every ``mvsblocks`` command (given before or after the command's name): the process's CPU use.

    Example:
        >>> ProcessOptions().threads is None, ProcessOptions(threads=1).threads
        (True, 1)
        >>> ProcessOptions(threads=0)
        Traceback (most recent call last):
        ...
        ValueError: `threads` must be an integer >= 1, got 0
    """

    threads: Optional[int] = setting(
        None,
        "CPU threads of torch's kernels (default: OMP_NUM_THREADS or MKL_NUM_THREADS when set, else the cores this "
        "process may run on).",
        metavar="N",
    )

    def __post_init__(self) -> None:
        if self.threads is not None:
            check_positive_int(self.threads, "threads", 1)


def options_from_args(cls: type[T], args: argparse.Namespace) -> T:
    """``cls`` built from the parsed flags of :func:`mvsblocks.settings.add_arguments` (absent: the default).

    A nested settings dataclass (e.g. ``ReconstructConfig.fusion``) is built from its own fields' flags.

    Raises:
        ValueError: a value ``cls`` rejects (the message names the field; see ``settings.flag_message``).
    """
    hints = typing.get_type_hints(cls)
    given: dict[str, Any] = {}
    for field in dataclasses.fields(cls):  # type: ignore[arg-type]
        if dataclasses.is_dataclass(hints[field.name]):
            given[field.name] = options_from_args(hints[field.name], args)
        elif hasattr(args, field.name):
            given[field.name] = getattr(args, field.name)
    return cls(**given)
