"""The report's static ``report.html``: one self-contained page (inline CSS, images by relative path).

The page has no scripts and loads nothing from outside its folder: every figure is an ``<img>`` whose
``src`` is a file name relative to the page, every text is HTML-escaped.

Example:
    >>> page = render_page("Demo", {"seed": 0}, [], [Figure("a.png", "A", "a caption")], {"cloud": "c.ply"})
    >>> '<img src="a.png"' in page, "<script" in page
    (True, False)
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

from mvsblocks.apps.report.tables import Table, html_table

__all__ = ["Figure", "render_page"]

_CSS = """
body { font-family: system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; margin: 0; color: #1d232a;
       background: #f4f5f7; line-height: 1.45; }
main { max-width: 1180px; margin: 0 auto; padding: 24px 28px 48px; background: #fff; }
h1 { font-size: 1.7em; margin: 0 0 4px; } h2 { font-size: 1.25em; margin: 32px 0 10px;
     border-bottom: 2px solid #e3e6ea; padding-bottom: 4px; }
.lead { color: #56606b; margin: 0 0 18px; }
table { border-collapse: collapse; margin: 10px 0 18px; font-size: 0.93em; }
caption { text-align: left; font-weight: 600; padding: 4px 0 6px; }
th, td { border: 1px solid #d9dde2; padding: 5px 10px; text-align: right; }
th { background: #eef1f4; } td:first-child, th:first-child { text-align: left; }
tbody tr:nth-child(even) { background: #fafbfc; }
dl.run { display: grid; grid-template-columns: max-content 1fr; gap: 3px 18px; margin: 8px 0; }
dl.run dt { font-weight: 600; color: #3b4652; } dl.run dd { margin: 0; font-family: ui-monospace, monospace; }
figure { margin: 18px 0 26px; } figure img { max-width: 100%; height: auto; border: 1px solid #e3e6ea; }
figcaption { color: #3b4652; font-size: 0.93em; margin-top: 6px; max-width: 980px; }
figcaption b { color: #1d232a; }
ul.files li { font-family: ui-monospace, monospace; }
"""


class Figure(NamedTuple):
    """One figure of the page.

    Attributes:
        file: the PNG, relative to the page's folder.
        title: its bold heading.
        caption: what it shows (plain text).
    """

    file: str
    title: str
    caption: str


def _run_list(run: Mapping[str, Any]) -> str:
    items = "".join(f"<dt>{html.escape(str(k))}</dt><dd>{html.escape(str(v))}</dd>" for k, v in run.items())
    return f'<dl class="run">{items}</dl>'


def _figure(figure: Figure) -> str:
    src = html.escape(figure.file, quote=True)
    alt = html.escape(figure.title, quote=True)
    caption = f"<b>{html.escape(figure.title)}.</b> {html.escape(figure.caption)}"
    return f'<figure><img src="{src}" alt="{alt}"><figcaption>{caption}</figcaption></figure>'


def render_page(
    title: str,
    run: Mapping[str, Any],
    tables: Sequence[Table],
    figures: Sequence[Figure],
    files: Mapping[str, str],
    lead: str = "",
) -> str:
    """The HTML of the report page.

    Args:
        title: the page's title and heading.
        run: what was run (``{label: value}``), shown as a list.
        tables: the metric tables.
        figures: the figures, in order.
        files: ``{label: relative path}`` of the other outputs (cloud, JSON), shown as links.
        lead: one sentence under the title.
    """
    links = "".join(
        f'<li><a href="{html.escape(path, quote=True)}">{html.escape(path)}</a> - {html.escape(label)}</li>'
        for label, path in files.items()
    )
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body><main>",
        f"<h1>{html.escape(title)}</h1>",
        f'<p class="lead">{html.escape(lead)}</p>' if lead else "",
        "<h2>What was run</h2>",
        _run_list(run),
        "<h2>Metrics</h2>",
        *(html_table(t) for t in tables),
        "<h2>Figures</h2>",
        *(_figure(f) for f in figures),
        "<h2>Files</h2>",
        f'<ul class="files">{links}</ul>',
        "</main></body></html>",
    ]
    return "\n".join(p for p in parts if p) + "\n"
