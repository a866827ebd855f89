"""MkDocs hooks that keep the site readable from disk (``file://``) with no network.

- :func:`on_page_content`: every equation pymdownx.arithmatex marked (its ``generic`` output, ``\\(...\\)`` in a
  ``span.arithmatex`` and ``\\[...\\]`` in a ``div.arithmatex``) becomes MathML at build time through
  latex2mathml, which browsers render themselves, so no script renders TeX in the browser. TeX that does
  not convert (an unknown command survives as text) stops the build with the page and the equation.
- :func:`on_post_build`: the built site is checked for what breaks offline (:func:`site_problems`): a script
  or stylesheet from another host, a link to a folder (under ``file://`` a folder shows as a directory
  listing, not its ``index.html``), no search index that works without a server, and TeX left unrendered.
  Any problem stops the build.

The module is listed under ``hooks:`` in ``mkdocs.yml``; ``tests/test_docs_site.py`` imports it by path.
"""

from __future__ import annotations

import html
import re
from pathlib import Path

from latex2mathml.converter import convert
from latex2mathml.symbols_parser import convert_symbol
from mkdocs.exceptions import PluginError
from mkdocs.plugins import event_priority

#: the generic output of pymdownx.arithmatex: inline ``\(...\)`` in a span, display ``\[...\]`` in a div
ARITHMATEX = re.compile(
    r'<(?P<tag>span|div) class="arithmatex">\s*\\(?P<open>[\(\[])(?P<tex>.*?)\\[\)\]]\s*</(?P=tag)>', re.S
)
#: a sized delimiter written as a command (``\Big\lfloor``): latex2mathml keeps the command's name as text
SIZED_COMMAND = re.compile(r"(\\[Bb]igg?[lrm]?)\s*(\\[A-Za-z]+)")
#: MathML Core (what Chromium renders) has no named spaces: the TeX widths in em; negative spaces are dropped
NAMED_SPACES = {"thinmathspace": "0.167em", "mediummathspace": "0.222em", "thickmathspace": "0.278em"}
NEGATIVE_SPACE = re.compile(r'<mspace width="negative\w+mathspace"\s*/>')
NAMED_SPACE = re.compile(r'width="(\w+mathspace)"')
#: a text node of the MathML that still holds a TeX command
LEFTOVER = re.compile(r">([^<]*\\[^<]*)<")

EXTERNAL_ASSET = re.compile(r"<(?:script|link)\b[^>]*\b(?:src|href)=\"((?:https?:)?//[^\"]*)\"", re.I)
ANCHOR = re.compile(r"<a\b[^>]*\bhref=\"([^\"]*)\"", re.I)


class MathError(ValueError):
    """TeX that latex2mathml does not convert to MathML in full."""


def tex_to_mathml(tex: str, display: bool) -> str:
    """MathML for one equation (``display``: a block of its own), or :class:`MathError` if any TeX remains."""

    def unicode_delimiter(match: re.Match) -> str:
        code = convert_symbol(match[2])
        return f"{match[1]}{chr(int(code, 16))}" if code else match[0]

    prepared = SIZED_COMMAND.sub(unicode_delimiter, tex.strip())
    try:
        mathml = convert(prepared, display="block" if display else "inline")
    except Exception as error:  # latex2mathml raises its own exceptions and plain ones (IndexError, ...)
        raise MathError(f"latex2mathml cannot convert {tex.strip()!r}: {type(error).__name__}: {error}") from error
    mathml = NEGATIVE_SPACE.sub("", mathml)
    mathml = NAMED_SPACE.sub(lambda m: f'width="{NAMED_SPACES.get(m[1], m[1])}"', mathml)
    leftover = [text for text in LEFTOVER.findall(mathml) if "\\" in text]
    if leftover or "mathspace" in mathml:
        raise MathError(f"TeX left in the MathML of {tex.strip()!r}: {leftover or 'a named space'}")
    return mathml


def render_math(content: str) -> str:
    """``content`` (a page's HTML) with every arithmatex equation replaced by its MathML."""

    def replace(match: re.Match) -> str:
        display = match["open"] == "["
        mathml = tex_to_mathml(html.unescape(match["tex"]), display)
        return f'<{match["tag"]} class="arithmatex">{mathml}</{match["tag"]}>'

    return ARITHMATEX.sub(replace, content)


def on_page_content(html: str, page, config, files) -> str:
    """MkDocs event: the page's equations rendered to MathML (a :class:`PluginError` names a failing one)."""
    try:
        return render_math(html)
    except MathError as error:
        raise PluginError(f"{page.file.src_uri}: {error}") from error


def _folder_link(href: str) -> bool:
    """Whether ``href`` is a link inside the site to a folder (``blocks/``, ``..``) rather than to a file."""
    if re.match(r"^[a-z][a-z0-9+.-]*:|^//", href, re.I) or href.startswith("#"):
        return False
    path = href.split("#", 1)[0].split("?", 1)[0]
    return path.endswith("/") or path.split("/")[-1] in (".", "..")


def site_problems(site_dir: Path) -> list[str]:
    """What stops the site in ``site_dir`` from working offline from disk, one line each (empty: nothing)."""
    problems = []
    if not (site_dir / "search" / "search_index.js").is_file():
        problems.append("search/search_index.js is missing: search from file:// needs the offline plugin")
    for page in sorted(site_dir.rglob("*.html")):
        name, text = page.relative_to(site_dir).as_posix(), page.read_text(encoding="utf-8")
        problems += [f"{name}: a script or stylesheet from another host: {url}" for url in EXTERNAL_ASSET.findall(text)]
        folders = [href for href in ANCHOR.findall(text) if _folder_link(href)]
        if folders:
            problems.append(f"{name}: {len(folders)} links to folders, e.g. {folders[:3]}")
        unrendered = [m[0] for m in re.finditer(r'class="arithmatex">(?!<math)', text)]
        if unrendered or "\\(" in re.sub(r"<(pre|code)\b.*?</\1>", "", text, flags=re.S):
            problems.append(f"{name}: TeX left unrendered")
    return problems


@event_priority(-200)  # after the offline plugin (-100) has written search/search_index.js
def on_post_build(config) -> None:
    """MkDocs event: stop the build if the site would not work offline (:func:`site_problems`)."""
    problems = site_problems(Path(config["site_dir"]))
    if problems:
        raise PluginError("the site would not work offline from disk:\n  " + "\n  ".join(problems[:20]))
