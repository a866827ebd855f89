"""Frozen dataclass settings: a setting lives in one field, from which JSON, flags and docs are derived.

A setting is a dataclass field made with :func:`setting`. Its help text, choices, flag and group sit in
the field's ``metadata``, and everything else is derived from it, for a settings class and the settings
classes nested in it (``TrainConfig.model``, ``ReconstructConfig.fusion``):

- :func:`to_plain` / :func:`from_plain`: JSON-safe dicts in the nested form (a nested dataclass as a dict
  under its field's name), read back with type checks naming the source and the key (:func:`check_plain`);
  a nested field's key at the top level is refused, naming the nested form to write;
- the command-line flags, and the dataclass back from them: :mod:`mvsblocks.apps.cli.options`;
- :func:`options_table`: the Markdown table of the options for the docs;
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
    >>> from_plain(Sweep, {"plans": [8]})
    Traceback (most recent call last):
    ...
    ValueError: config: unknown key(s) ['plans']; valid keys are ['mode', 'planes']
"""

from __future__ import annotations

import dataclasses
import json
import os
import types
import typing
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Callable, Optional, TypeVar, Union

__all__ = [
    "check_plain",
    "documented",
    "field_choices",
    "field_flag",
    "field_help",
    "from_plain",
    "options_table",
    "setting",
    "to_plain",
]

T = TypeVar("T")
_UNION_TYPES = (typing.Union,) + ((types.UnionType,) if hasattr(types, "UnionType") else ())

#: ``metadata`` keys that :func:`setting` understands
_HELP, _CHOICES, _FLAG, _CLI, _NARGS, _METAVAR, _GROUP = "help", "choices", "flag", "cli", "nargs", "metavar", "group"


def setting(
    default: Any,
    help: str,
    *,
    choices: Union[Iterable[Any], Callable[[], Iterable[Any]], None] = None,
    flag: Optional[str] = None,
    cli: bool = True,
    nargs: Union[int, str, None] = None,
    metavar: Union[str, tuple[str, ...], None] = None,
    group: Optional[str] = None,
) -> Any:
    """A dataclass field with its help text, choices and command-line flag.

    Args:
        default: the default value (immutable: tuples, numbers, strings, frozen dataclasses; a mapping is
            copied for each instance).
        help: one sentence for ``--help``, the docs and the class docstring. For a nested settings
            dataclass, the description of its group of flags.
        choices: allowed values, or a callable returning them (read when validating, so registries that
            grow after import are honoured).
        flag: the command-line flag (default ``--`` + the field name with ``-`` for ``_``).
        cli: ``False`` keeps the field off the command line.
        nargs: values a tuple field takes on the command line (default ``"+"``, ``"*"`` when the default is
            empty); e.g. ``"*"`` for a tuple that may be emptied, ``2`` for a pair.
        metavar: the value's name in ``--help`` (a tuple names each of ``nargs`` values).
        group: the title of the ``--help`` group the flag is listed in (default: the command's own).

    The ``metadata`` keys are the argument names (``"help"``, ``"nargs"``, ...), read by the options builder.
    """
    metadata = {_HELP: help, _CHOICES: choices, _FLAG: flag, _CLI: cli, _NARGS: nargs, _METAVAR: metavar}
    metadata[_GROUP] = group
    if dataclasses.is_dataclass(default) and not isinstance(default, type):
        return dataclasses.field(default_factory=lambda: default, metadata=metadata)
    if isinstance(default, Mapping):  # a fresh dict per instance
        return dataclasses.field(default_factory=lambda: dict(default), metadata=metadata)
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


def field_type(cls: type, name: str) -> tuple[Any, bool]:
    """The type of field ``name`` of ``cls`` without ``Optional``, and whether it is optional."""
    tp = typing.get_type_hints(cls)[name]
    if typing.get_origin(tp) in _UNION_TYPES:
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        return args[0], len(args) < len(typing.get_args(tp))
    return tp, False


def nested_class(cls: type, name: str) -> Optional[type]:
    """The settings dataclass of field ``name`` of ``cls``, or ``None`` when it holds a plain value."""
    inner, _ = field_type(cls, name)
    return inner if dataclasses.is_dataclass(inner) else None


def is_mapping(tp: Any) -> bool:
    """Whether the field type ``tp`` is a mapping (``dict[str, Any]``, ``Mapping[...]``)."""
    origin = typing.get_origin(tp) or tp
    return isinstance(origin, type) and issubclass(origin, Mapping)


def cli_fields(cls: type) -> list[dataclasses.Field]:
    """The fields of ``cls`` made with :func:`setting` that are on the command line (``cli=True``)."""
    return [f for f in dataclasses.fields(cls) if f.metadata.get(_CLI, True) and _HELP in f.metadata]


def default_config(cls: type) -> Any:
    """``cls()``, or ``None`` when ``cls`` needs a value to be built (e.g. an output path without default)."""
    try:
        return cls()
    except (ValueError, TypeError):
        return None


def default_text(field: dataclasses.Field, config: Any = None) -> str:
    """A field's default as ``--help`` and the docs show it: its value in ``config`` (else its declaration)."""
    if config is not None:
        value = getattr(config, field.name)
    elif field.default is not dataclasses.MISSING:
        value = field.default
    elif field.default_factory is not dataclasses.MISSING:
        value = field.default_factory()
    else:  # pragma: no cover - every setting has a default
        return ""
    if isinstance(value, tuple):
        return " ".join(str(v) for v in value) if value else "none"
    if isinstance(value, Mapping):
        return json.dumps(dict(value)) if value else "none"
    return str(value)


# ----------------------------------------------------------------------------------------- to / from plain


def to_plain(config: Any) -> dict[str, Any]:
    """A dataclass as a plain dict: tuples as lists, nested dataclasses as dicts (JSON-safe)."""

    def plain(value: Any) -> Any:
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
        if isinstance(value, (tuple, list)):
            return [plain(v) for v in value]
        if isinstance(value, Mapping):
            return {str(k): plain(v) for k, v in value.items()}
        return value

    return plain(config)


def _coerce(name: str, value: Any, tp: tuple[Any, bool], source: str) -> Any:
    """``value`` of field ``name`` converted to ``tp`` (a nested settings class: a dict of its given fields)."""
    inner, optional = tp
    if value is None:
        if optional:
            return None
        raise ValueError(f"{source}: `{name}` must not be null")
    if dataclasses.is_dataclass(inner):
        if isinstance(value, inner):  # a dict of every field: merged and built like the rest
            return check_plain(inner, to_plain(value), f"{source}, `{name}`")
        if not isinstance(value, Mapping):
            raise ValueError(f"{source}: `{name}` must be an object of {inner.__name__} fields, got {value!r}")
        return check_plain(inner, value, f"{source}, `{name}`")
    if is_mapping(inner):
        if not isinstance(value, Mapping):
            raise ValueError(f"{source}: `{name}` must be an object (a mapping), got {value!r}")
        return dict(value)
    if typing.get_origin(inner) is tuple:
        item_type = typing.get_args(inner)[0]
        if isinstance(value, str) and item_type is str:
            return (value,)
        if isinstance(value, (str, bytes)) or not isinstance(value, Sequence):
            raise ValueError(f"{source}: `{name}` must be a list, got {value!r}")
        return tuple(_coerce(f"{name}[{i}]", v, (item_type, False), source) for i, v in enumerate(value))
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


def _unknown_keys(cls: type, keys: Sequence[str], source: str) -> str:
    """The message for keys that are no fields of ``cls``: the nested form when a nested class has one."""
    for key in keys:
        for field in dataclasses.fields(cls):
            inner = nested_class(cls, field.name)
            if inner is not None and key.replace("-", "_") in {f.name for f in dataclasses.fields(inner)}:
                return (
                    f"{source}: `{key}` is a field of `{field.name}` ({inner.__name__}), not of {cls.__name__}; "
                    f'write it in the nested form, {{"{field.name}": {{"{key}": ...}}}}'
                )
    valid = sorted(f.name for f in dataclasses.fields(cls))
    return f"{source}: unknown key(s) {sorted(keys)}; valid keys are {valid}"


def check_plain(cls: type, values: Any, source: str = "config") -> dict[str, Any]:
    """Check and convert ``values`` (the nested form) into a nested dict of the given fields of ``cls``.

    Nothing is built (values valid only with another source's pass); ``-`` may stand for ``_`` in keys.

    Raises:
        ValueError: not an object, an unknown key (a nested field's key at the top level names the nested
            form to write), or a value of the wrong type; the message names ``source`` and the key.
    """
    if not isinstance(values, Mapping):
        raise ValueError(f"{source} must be an object of {cls.__name__} fields, got {type(values).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = [str(key) for key in values if str(key).replace("-", "_") not in names]
    if unknown:
        raise ValueError(_unknown_keys(cls, unknown, source))
    out: dict[str, Any] = {}
    for key, value in values.items():
        name = str(key).replace("-", "_")
        out[name] = _coerce(name, value, field_type(cls, name), source)
    return out


def _kwargs(cls: type, values: Mapping[str, Any]) -> dict[str, Any]:
    """The keyword arguments of ``cls`` for a nested dict of checked values, nested classes built."""
    kwargs = {}
    for name, value in values.items():
        inner = nested_class(cls, name)
        kwargs[name] = inner(**_kwargs(inner, value)) if inner is not None and isinstance(value, Mapping) else value
    return kwargs


def coerce_fields(cls: type, values: Mapping[str, Any], source: str = "config") -> dict[str, Any]:
    """:func:`check_plain`'s values as keyword arguments of ``cls`` (nested settings classes built)."""
    return _kwargs(cls, check_plain(cls, values, source))


def from_plain(cls: type[T], values: Mapping[str, Any], source: str = "config") -> T:
    """The dataclass ``cls`` built from a plain dict in the nested form (the inverse of :func:`to_plain`).

    Raises:
        ValueError: not an object, unknown keys (a nested field's key at the top level names the nested
            form to write), wrong types, or values the dataclass itself rejects.
    """
    return cls(**_kwargs(cls, check_plain(cls, values, source)))


# ----------------------------------------------------------------------------------------- docs


def options_table(cls: type, skip: Iterable[str] = (), group: Optional[str] = None) -> str:
    """The Markdown table ``| flag | default | meaning |`` of ``cls``'s fields (choices end the meaning).

    Args:
        cls: the settings dataclass (its nested settings classes have tables of their own).
        skip: field names left out.
        group: only the fields of this ``group`` (default: every field).
    """
    skipped, config = set(skip), default_config(cls)
    rows = ["| flag | default | meaning |", "| --- | --- | --- |"]
    for field in cli_fields(cls):
        if field.name in skipped or nested_class(cls, field.name) is not None:
            continue
        if group is not None and field.metadata.get(_GROUP) != group:
            continue
        choices = field_choices(field)
        meaning = field_help(field) + (f" One of {', '.join(f'`{c}`' for c in choices)}." if choices else "")
        rows.append(f"| `{field_flag(field)}` | `{default_text(field, config)}` | {meaning} |")
    return "\n".join(rows) + "\n"


def documented(cls: type[T]) -> type[T]:
    """Append an ``Attributes:`` section, built from the fields' help texts, to the class docstring."""
    lines = ["", "", "    Attributes:"]
    for field in dataclasses.fields(cls):
        if _HELP in field.metadata:
            lines.append(f"        {field.name}: {field_help(field)}")
    cls.__doc__ = (cls.__doc__ or cls.__name__).rstrip() + "\n".join(lines) + "\n"
    return cls
