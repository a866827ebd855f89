"""A griffe extension for the API pages: the library's docstring and settings idioms, read as griffe expects.

- ``Example:`` becomes ``Examples:`` (griffe's Google parser knows only the plural as the examples
  section), and the reStructuredText roles ``:class:`name``` / ``:func:`~name``` become code spans.
- Settings fields, ``name: T = setting(default, "help", ...)`` (possibly wrapped, e.g. ``_ruled(setting(...),
  ...)``), show their default as the value and their help text as their docstring, which is what
  :func:`mvsblocks.settings.documented` adds at run time and static analysis cannot see.

It runs before griffe parses a docstring; the source files stay as they are.
"""

from __future__ import annotations

import ast
import re
from typing import Any, Optional

from griffe import Docstring, ExprCall, ExprKeyword, Extension

ROLE = re.compile(r":(?:class|func|meth|mod|data|attr|exc|obj):`~?([^`]+)`")
EXAMPLE = re.compile(r"^(\s*)Example:\s*$", re.M)


def _setting_call(value: Any) -> Optional[ExprCall]:
    """The ``setting(...)`` call of a field's value, looking through wrappers whose first argument it is."""
    while isinstance(value, ExprCall):
        if str(value.function).split(".")[-1] == "setting":
            return value
        positional = [a for a in value.arguments if not isinstance(a, ExprKeyword)]
        value = positional[0] if positional else None
    return None


class RstTouches(Extension):
    """Rewrite docstrings and settings fields as the module docstring says."""

    def on_instance(self, *, obj: Any, **kwargs: Any) -> None:
        if obj.docstring is None:
            return
        text = ROLE.sub(lambda m: f"`{m.group(1)}`", obj.docstring.value)
        obj.docstring.value = EXAMPLE.sub(r"\1Examples:", text)

    def on_attribute_instance(self, *, attr: Any, **kwargs: Any) -> None:
        call = _setting_call(attr.value)
        if call is None:
            return
        positional = [a for a in call.arguments if not isinstance(a, ExprKeyword)]
        if positional:
            attr.value = positional[0]
        if len(positional) > 1 and attr.docstring is None:
            try:
                text = ast.literal_eval(str(positional[1]))
            except (ValueError, SyntaxError):
                return
            attr.docstring = Docstring(ROLE.sub(lambda m: f"`{m.group(1)}`", text), parent=attr)
