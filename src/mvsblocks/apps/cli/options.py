"""The one options builder of the ``mvsblocks`` commands, and the options of ``generate`` and of the process.

A command's options are one settings dataclass (:mod:`mvsblocks.settings`), possibly with nested ones
(``TrainConfig.model``, ``ReconstructConfig.fusion``); the builder derives everything from its fields:

- :func:`add_arguments`: argparse options (``a_b`` → ``--a-b``, choices, ``nargs`` for tuples,
  ``--x/--no-x`` for booleans, a JSON object for a mapping), one group per nested dataclass, absent
  from the namespace unless given;
- :func:`options_from_args`: the dataclass back from the parsed flags, over the values of other sources
  (a file, a checkpoint); a refused value raises :class:`OptionError`, ``--flag: <message>``, naming the
  flag(s) whose value the dataclass refused (no message is rewritten);
- :func:`flags`: the flag of every field (``"fusion.min_views"`` → ``--min-views``).

``demo`` takes :class:`mvsblocks.apps.report.DemoConfig`, ``reconstruct``
:class:`mvsblocks.apps.reconstruct.ReconstructConfig`, ``train`` :class:`~mvsblocks.apps.training.TrainConfig`,
``generate`` :class:`GenerateOptions`; every command :class:`ProcessOptions`.

Example:
    >>> import argparse
    >>> parser = argparse.ArgumentParser()
    >>> add_arguments(parser, GenerateOptions)
    >>> options_from_args(GenerateOptions, parser.parse_args(["--scenes", "2"])).num_scenes
    2
    >>> options_from_args(GenerateOptions, parser.parse_args(["--height", "100"]))
    Traceback (most recent call last):
    ...
    mvsblocks.apps.cli.options.OptionError: --height: `height` must be a multiple of 32, e.g. 96 or 128; got 100
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import typing
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Optional, TypeVar, Union

from mvsblocks.models.config import DDRNetConfig
from mvsblocks.settings import (
    check_plain,
    cli_fields,
    default_config,
    default_text,
    documented,
    field_choices,
    field_flag,
    field_help,
    field_type,
    from_plain,
    is_mapping,
    nested_class,
    setting,
)
from mvsblocks.validation import check_choice, check_positive_int
from mvsblocks.validation.options import check_size_multiples

__all__ = ["GenerateOptions", "OptionError", "ProcessOptions", "add_arguments", "flags", "options_from_args"]

T = TypeVar("T")
#: a help text that states its own default ("... (default: the shipped weights).")
_STATED_DEFAULT = re.compile(r"\(default[s]?\b", re.IGNORECASE)
#: a field's place in a settings class and its nested ones: ``("fusion", "min_views")``
Path = tuple[str, ...]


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
        mvsblocks.validation.RangeError: `threads` must be an integer >= 1, got 0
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


class OptionError(ValueError):
    """A value that a settings dataclass refused, named by the flag(s) that gave it: ``--flag: <message>``.

    Attributes:
        flags: the flags whose values the dataclass refused (one, or several given together).
        error: the dataclass's own error (its message names the field).
    """

    def __init__(self, flags: Sequence[str], error: Exception) -> None:
        super().__init__(f"{', '.join(flags)}: {error}")
        self.flags = tuple(flags)
        self.error = error


def _leaves(cls: type, prefix: Path = ()) -> Iterator[tuple[Path, dataclasses.Field]]:
    """The command-line fields of ``cls`` and of its nested settings classes, with their paths."""
    for field in cli_fields(cls):
        inner = nested_class(cls, field.name)
        if inner is not None:
            yield from _leaves(inner, (*prefix, field.name))
        else:
            yield (*prefix, field.name), field


def flags(cls: type) -> dict[str, str]:
    """``{field path: flag}`` of the command-line fields of ``cls``, nested ones as ``"fusion.min_views"``.

    Example:
        >>> flags(GenerateOptions)["num_depth"]
        '--planes'
    """
    return {".".join(path): field_flag(field) for path, field in _leaves(cls)}


def _merged(base: Mapping[str, Any], top: Mapping[str, Any]) -> dict[str, Any]:
    """``base`` with the values of ``top`` over it, nested dicts merged key by key."""
    out = dict(base)
    for key, value in top.items():
        below = out.get(key)
        out[key] = _merged(below, value) if isinstance(below, dict) and isinstance(value, dict) else value
    return out


def _dest(path: Path) -> str:
    return ".".join(path)


def _json_object(text: str) -> dict[str, Any]:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as error:
        raise argparse.ArgumentTypeError(f"not a JSON object: {error}") from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"not a JSON object: {text}")
    return value


def _add_flag(parser: Any, path: Path, field: dataclasses.Field, inner: Any, config: Any) -> None:
    kwargs: dict[str, Any] = {"dest": _dest(path), "default": argparse.SUPPRESS}
    text = field_help(field)
    text += "" if _STATED_DEFAULT.search(text) else f" (default: {default_text(field, config)})"
    if inner is bool:
        kwargs["action"] = argparse.BooleanOptionalAction
    elif is_mapping(inner):
        kwargs.update(type=_json_object, metavar="JSON")
    elif typing.get_origin(inner) is tuple:
        nargs = field.metadata.get("nargs") or ("*" if field.default == () else "+")
        kwargs.update(type=typing.get_args(inner)[0], nargs=nargs, metavar=field.name[0].upper())
    else:
        kwargs.update(type=inner, metavar=field.name.upper())
    if field.metadata.get("metavar"):
        kwargs["metavar"] = field.metadata["metavar"]
    choices = field_choices(field)
    if choices is not None:
        kwargs["choices"] = choices
    parser.add_argument(field_flag(field), help=text.replace("%", "%%"), **kwargs)  # one flag (pair) each


def add_arguments(
    parser: Union[argparse.ArgumentParser, Any], cls: type, prefix: Path = (), config: Any = None
) -> None:
    """Add one flag per setting of ``cls`` and of its nested settings classes to ``parser``.

    A field with a ``group`` is listed in that argument group, a nested settings class in a group of its
    own (after the others), titled by its field's name and described by its help text. Options are absent
    from the namespace unless given (``argparse.SUPPRESS``), so :func:`options_from_args` can layer them over
    other sources. The destination is the field's path (``"fusion.min_views"``); one flag (pair) per field,
    whose help ends ``(default: ...)`` unless the text states its default itself.

    Args:
        parser: an ``ArgumentParser`` or an argument group.
        cls: the settings dataclass.
        prefix: the path of ``cls`` in an enclosing settings class (its flags' destinations start with it).
        config: the instance whose values ``--help`` shows as defaults (default: ``cls()`` if it builds).
    """
    config = default_config(cls) if config is None else config
    groups: dict[str, Any] = {}
    fields = cli_fields(cls)
    for field in sorted(fields, key=lambda f: nested_class(cls, f.name) is not None):  # nested groups last
        path = (*prefix, field.name)
        inner = nested_class(cls, field.name)
        title = field.name if inner is not None else field.metadata.get("group")
        target = parser
        if title is not None and isinstance(parser, argparse.ArgumentParser):  # groups do not nest
            if title not in groups:
                groups[title] = parser.add_argument_group(title, field_help(field) if inner is not None else None)
            target = groups[title]
        if inner is not None:
            add_arguments(target, inner, path, getattr(config, field.name, None))
        else:
            _add_flag(target, path, field, field_type(cls, field.name)[0], config)


def _given(cls: type, args: Union[argparse.Namespace, Mapping[str, Any]]) -> dict[str, Any]:
    """The flags of ``cls`` given in ``args``, as a nested dict of field values."""
    namespace = vars(args) if isinstance(args, argparse.Namespace) else dict(args)
    out: dict[str, Any] = {}
    for path, _ in _leaves(cls):
        if _dest(path) in namespace:
            node = out
            for name in path[:-1]:
                node = node.setdefault(name, {})
            node[path[-1]] = namespace[_dest(path)]
    return out


def _only(path: Path, value: Any) -> dict[str, Any]:
    return {path[0]: _only(path[1:], value) if len(path) > 1 else value}


def _without(values: Mapping[str, Any], path: Path) -> dict[str, Any]:
    out = dict(values)
    if len(path) == 1:
        out.pop(path[0], None)
    else:
        out[path[0]] = _without(out[path[0]], path[1:])
    return out


def _given_paths(values: Mapping[str, Any], cls: type, prefix: Path = ()) -> Iterator[tuple[Path, Any]]:
    for name, value in values.items():
        inner = nested_class(cls, name)
        if inner is not None and isinstance(value, Mapping):
            yield from _given_paths(value, inner, (*prefix, name))
        else:
            yield (*prefix, name), value


def _refused(cls: type, values: Mapping[str, Any]) -> bool:
    try:
        from_plain(cls, values)
    except (ValueError, TypeError):
        return True
    return False


def options_from_args(
    cls: type[T],
    args: Union[argparse.Namespace, Mapping[str, Any]],
    base: Sequence[tuple[str, Mapping[str, Any]]] = (),
    source: str = "command line",
) -> T:
    """``cls`` built from the flags :func:`add_arguments` parsed into ``args``, over ``base``, over the defaults.

    Args:
        cls: the settings dataclass the flags were made from.
        args: the parsed namespace (or its ``vars``); flags not given are absent from it.
        base: the values of other sources, lowest first, as ``(source, values)`` pairs in the nested form
            of :func:`mvsblocks.settings.to_plain` (e.g. a checkpoint's options, then an options file); the
            flags win. Each source's keys and types are checked (``settings.check_plain``), naming it.
        source: how errors of the keys and types of the flags name them.

    Raises:
        OptionError: a value ``cls`` refuses, ``--flag: <message>``: the flags whose value alone (over
            ``base``) the class refuses, or else those without which the rest is accepted.
    """
    given = check_plain(cls, _given(cls, args), source)
    base_values: dict[str, Any] = {}
    for name, values in base:
        base_values = _merged(base_values, check_plain(cls, values, name))
    return _blamed_build(cls, base_values, given)


def _blamed_build(cls: type[T], base: dict[str, Any], given: dict[str, Any]) -> T:
    """``cls`` of ``given`` over ``base``; a refused value raises :class:`OptionError` naming its flags."""
    try:
        return from_plain(cls, _merged(base, given))
    except (ValueError, TypeError) as error:
        paths = list(_given_paths(given, cls))
        blamed = [path for path, value in paths if _refused(cls, _merged(base, _only(path, value)))]
        if not blamed:
            blamed = [path for path, _ in paths if not _refused(cls, _merged(base, _without(given, path)))]
        if not blamed:
            raise
        names = flags(cls)
        raise OptionError([names[_dest(path)] for path in blamed], error) from error
