"""Frozen dataclass settings: the one converter to and from JSON, and the argparse flags they derive.

A setting lives in one place, a dataclass field. Its help text and choices sit in the field's
``metadata`` (:func:`setting`), and everything else is derived from it:

- :func:`to_plain` / :func:`from_plain`: JSON- and ``weights_only``-safe dicts (tuples as lists, nested
  dataclasses as dicts), read back with type checks that name the source and the key;
- :func:`add_arguments`: argparse options (``a_b`` → ``--a-b``, choices, ``nargs`` for tuples,
  ``--x/--no-x`` for booleans), absent from the namespace unless given;
- :func:`options_table`: the Markdown table of the options for the docs;
- :func:`flag_message`: an error message naming ```field``` names rewritten with their flags;
- :func:`documented`: appends the ``Attributes:`` section of a class docstring from the help texts.

Example:
    >>> from dataclasses import dataclass
    >>> @documented
    ... @dataclass(frozen=True)
    ... class Sweep:
    ...     planes: tuple[int, ...] = setting((48, 32), "hypotheses per stage")
    ...     mode: str = setting("linear", "spacing", choices=("linear", "inverse"))
    >>> to_plain(Sweep())
    {'planes': [48, 32], 'mode': 'linear'}
    >>> from_plain(Sweep, {"planes": [8, 8]})
    Sweep(planes=(8, 8), mode='linear')
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Callable, Optional, TypeVar, Union

__all__ = [
    "LIBRARY_KEYWORDS",
    "add_arguments",
    "coerce_fields",
    "documented",
    "field_choices",
    "field_flag",
    "field_help",
    "flag_message",
    "flag_names",
    "from_plain",
    "options_table",
    "setting",
    "to_plain",
]

T = TypeVar("T")
_UNION_TYPES = (typing.Union,) + ((types.UnionType,) if hasattr(types, "UnionType") else ())

#: a help text that states its own default ("... (default: the shipped weights).")
_STATED_DEFAULT = re.compile(r"\(default[s]?\b", re.IGNORECASE)

#: library keywords that a setting of another name feeds: errors naming them get that setting's flag
LIBRARY_KEYWORDS = {"overwrite": "force"}

#: ``metadata`` keys that :func:`setting` understands
_HELP, _CHOICES, _FLAG, _CLI, _NARGS, _METAVAR = "help", "choices", "flag", "cli", "nargs", "metavar"


def setting(
    default: Any,
    help: str,
    *,
    choices: Union[Iterable[Any], Callable[[], Iterable[Any]], None] = None,
    flag: Optional[str] = None,
    cli: bool = True,
    nargs: Union[int, str, None] = None,
    metavar: Union[str, tuple[str, ...], None] = None,
) -> Any:
    """A dataclass field with its help text, choices and command-line flag.

    Args:
        default: the default value (immutable: tuples, numbers, strings, frozen dataclasses).
        help: one sentence for ``--help``, the docs and the class docstring.
        choices: allowed values, or a callable returning them (read when validating, so registries that
            grow after import are honoured).
        flag: the command-line flag (default ``--`` + the field name with ``-`` for ``_``).
        cli: ``False`` keeps the field off the command line.
        nargs: values a tuple field takes on the command line (default ``"+"``, ``"*"`` when the default is
            empty); e.g. ``"*"`` for a tuple that may be emptied, ``2`` for a pair.
        metavar: the value's name in ``--help`` (a tuple names each of ``nargs`` values).
    """
    metadata = {_HELP: help, _CHOICES: choices, _FLAG: flag, _CLI: cli, _NARGS: nargs, _METAVAR: metavar}
    if dataclasses.is_dataclass(default) and not isinstance(default, type):
        return dataclasses.field(default_factory=lambda: default, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def field_help(field: dataclasses.Field) -> str:
    """The help text of a field made with :func:`setting` (empty otherwise)."""
    return str(field.metadata.get(_HELP, ""))


def field_choices(field: dataclasses.Field) -> Optional[tuple[Any, ...]]:
    """The allowed values of a field, or ``None`` when any value of its type is allowed."""
    choices = field.metadata.get(_CHOICES)
    if choices is None:
        return None
    return tuple(choices() if callable(choices) else choices)


def field_flag(field: dataclasses.Field) -> str:
    """The command-line flag of a field: ``--a-b`` for ``a_b`` unless :func:`setting` named another."""
    return field.metadata.get(_FLAG) or "--" + field.name.replace("_", "-")


def flag_names(*classes: type) -> dict[str, str]:
    """``{field name: flag}`` of the command-line fields of ``classes`` and of their nested dataclasses."""
    names: dict[str, str] = {}
    for cls in classes:
        for field in dataclasses.fields(cls):
            inner, _ = _unwrap_optional(_hints(cls)[field.name])
            nested = flag_names(inner) if dataclasses.is_dataclass(inner) else {field.name: field_flag(field)}
            names.update({k: v for k, v in nested.items() if k not in names and field.metadata.get(_CLI, True)})
    return names


def flag_message(message: str, flags: Mapping[str, str]) -> str:
    """``message`` with the field names of ``flags`` (```max_steps```, ```resize[1]```, ``force=True``) as flags.

    A keyword of :data:`LIBRARY_KEYWORDS` (``overwrite=True``) gets the flag of the setting feeding it (``--force``).

    Example:
        >>> flag_message("`max_steps` must be >= 1; pass overwrite=True; `imgs`", {"max_steps": "--max-steps",
        ...              "overwrite": "--force"})
        '--max-steps must be >= 1; pass --force; `imgs`'
        >>> flag_message("out.json exists; pass overwrite=True to replace it", {"force": "--force"})
        'out.json exists; pass --force to replace it'
    """

    def swap(match: re.Match) -> str:
        name = match.group(1) or match.group(3)
        name = name if name in flags else LIBRARY_KEYWORDS.get(name, name)
        return flags[name] + (match.group(2) or "") if name in flags else match.group(0)

    text = re.sub(r"`([A-Za-z_]\w*)((?:\[\d+\])*)`|\b([A-Za-z_]\w*)=True\b", swap, message)
    return re.sub(r"(--[\w-]+) \(\1\)", r"\1", text)  # "pass --force (force=True)": once is enough


def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _unwrap_optional(tp: Any) -> tuple[Any, bool]:
    if typing.get_origin(tp) in _UNION_TYPES:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0], len(args) < len(typing.get_args(tp))
    return tp, False


# ----------------------------------------------------------------------------------------- to / from plain


def to_plain(config: Any) -> dict[str, Any]:
    """A dataclass as a plain dict: tuples as lists, nested dataclasses as dicts (JSON-safe)."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        return value

    return plain(config)


def _coerce(name: str, value: Any, tp: Any, source: str) -> Any:
    inner, optional = _unwrap_optional(tp)
    if value is None:
        if optional:
            return None
        raise ValueError(f"{source}: `{name}` must not be null")
    if dataclasses.is_dataclass(inner):
        if isinstance(value, inner):
            return value
        if not isinstance(value, Mapping):
            raise ValueError(f"{source}: `{name}` must be an object of {inner.__name__} fields, got {value!r}")
        return from_plain(inner, value, f"{source}, `{name}`")
    if typing.get_origin(inner) is tuple:
        item_type = typing.get_args(inner)[0]
        if isinstance(value, str) and item_type is str:
            return (value,)
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            raise ValueError(f"{source}: `{name}` must be a list, got {value!r}")
        return tuple(_coerce(f"{name}[{i}]", v, item_type, source) for i, v in enumerate(value))
    if inner is bool:
        if not isinstance(value, bool):
            raise ValueError(f"{source}: `{name}` must be true or false, got {value!r}")
        return value
    if inner is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ValueError(f"{source}: `{name}` must be an integer, got {value!r}")
        return value
    if inner is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{source}: `{name}` must be a number, got {value!r}")
        return float(value)
    if inner is str:
        if not isinstance(value, (str, os.PathLike)):
            raise ValueError(f"{source}: `{name}` must be a string, got {value!r}")
        return os.fspath(value)
    raise TypeError(f"{source}: `{name}` has a field type that settings cannot convert: {tp!r}")


def coerce_fields(cls: type, values: Mapping[str, Any], source: str = "config") -> dict[str, Any]:
    """Check and convert ``values`` into keyword arguments of dataclass ``cls``.

    Keys may use ``-`` for ``_``; lists become tuples; nested dataclass fields accept dicts.

    Raises:
        ValueError: an unknown key (the valid ones are listed) or a value of the wrong type, naming
            ``source`` and the key.
    """
    hints = _hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    out: dict[str, Any] = {}
    unknown = []
    for key, value in values.items():
        name = str(key).replace("-", "_")
        if name not in names:
            unknown.append(str(key))
            continue
        out[name] = _coerce(name, value, hints[name], source)
    if unknown:
        raise ValueError(f"{source}: unknown key(s) {sorted(unknown)}; valid keys are {sorted(names)}")
    return out


def from_plain(cls: type[T], values: Mapping[str, Any], source: str = "config") -> T:
    """The dataclass ``cls`` built from a plain dict (the inverse of :func:`to_plain`).

    Raises:
        ValueError: unknown keys, wrong types, or values the dataclass itself rejects.
    """
    if not isinstance(values, Mapping):
        raise ValueError(f"{source} must be an object of {cls.__name__} fields, got {type(values).__name__}")
    return cls(**coerce_fields(cls, values, source))


# ----------------------------------------------------------------------------------------- argparse


def _cli_fields(cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(cls) if f.metadata.get(_CLI, True) and _HELP in f.metadata]


def _default_text(field: dataclasses.Field) -> str:
    if field.default is not dataclasses.MISSING:
        value = field.default
    elif field.default_factory is not dataclasses.MISSING:
        value = field.default_factory()
    else:  # pragma: no cover - every setting has a default
        return ""
    if isinstance(value, tuple):
        return " ".join(str(v) for v in value) if value else "none"
    return str(value)


def add_arguments(parser: Union[argparse.ArgumentParser, Any], cls: type, skip: Iterable[str] = ()) -> None:
    """Add one option per :func:`setting` field of ``cls`` to ``parser`` (or an argument group).

    Options are absent from the parsed namespace unless given (``argparse.SUPPRESS``), so callers can
    layer them over other sources. The destination is the field name; one flag per field (a boolean's
    ``--x/--no-x``), whose help ends ``(default: ...)`` unless the text states its default itself.
    """
    hints = _hints(cls)
    skipped = set(skip)
    for field in _cli_fields(cls):
        if field.name in skipped:
            continue
        inner, _ = _unwrap_optional(hints[field.name])
        if dataclasses.is_dataclass(inner):
            continue  # nested settings get their own group from the caller
        kwargs: dict[str, Any] = {"dest": field.name, "default": argparse.SUPPRESS}
        text = field_help(field)
        text += "" if _STATED_DEFAULT.search(text) else f" (default: {_default_text(field)})"
        if inner is bool:
            kwargs["action"] = argparse.BooleanOptionalAction
        elif typing.get_origin(inner) is tuple:
            nargs = field.metadata.get(_NARGS) or ("*" if field.default == () else "+")
            kwargs.update(type=typing.get_args(inner)[0], nargs=nargs, metavar=field.name[0].upper())
        else:
            kwargs.update(type=inner)
        if field.metadata.get(_METAVAR):
            kwargs["metavar"] = field.metadata[_METAVAR]
        choices = field_choices(field)
        if choices is not None:
            kwargs["choices"] = choices
        parser.add_argument(field_flag(field), help=text.replace("%", "%%"), **kwargs)  # one flag (pair) each


def options_table(cls: type, skip: Iterable[str] = ()) -> str:
    """A Markdown table ``| flag | default | meaning |`` (the choices end the meaning) of the fields of ``cls``."""
    skipped = set(skip)
    rows = ["| flag | default | meaning |", "| --- | --- | --- |"]
    for field in _cli_fields(cls):
        inner, _ = _unwrap_optional(_hints(cls)[field.name])
        if field.name in skipped or dataclasses.is_dataclass(inner):
            continue
        choices = field_choices(field)
        meaning = field_help(field) + (f" One of {', '.join(f'`{c}`' for c in choices)}." if choices else "")
        rows.append(f"| `{field_flag(field)}` | `{_default_text(field)}` | {meaning} |")
    return "\n".join(rows) + "\n"


def documented(cls: type[T]) -> type[T]:
    """Append an ``Attributes:`` section, built from the fields' help texts, to the class docstring."""
    lines = ["", "", "    Attributes:"]
    for field in dataclasses.fields(cls):
        if _HELP in field.metadata:
            lines.append(f"        {field.name}: {field_help(field)}")
    cls.__doc__ = (cls.__doc__ or cls.__name__).rstrip() + "\n".join(lines) + "\n"
    return cls
