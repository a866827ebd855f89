"""The metric tables and the page: escaped, self-contained, every section present."""

from __future__ import annotations

from html.parser import HTMLParser

from mvsblocks.apps.report import Figure, metric_tables, render_page
from mvsblocks.apps.report.tables import html_table, markdown

_ROW = {"mae": None, "rmse": 2.0, "median": 1.0, "thresholds": [1.0, 2.0], "within": [0.25, 0.5], "count": 4}


def test_tables_show_missing_values_and_every_section():
    cloud = {"points": 7, "tau": 1.0, "accuracy": None, "completeness": None, "overall": None, "fscore": 0.0}
    ranges = {"stage1": {"coverage": 0.5, "mean_length": 3.0, "median_length": 2.0, "resolution": [2, 3]}}
    tables = metric_tables({"depth": {"a|b": _ROW}, "ranges": ranges, "cloud": cloud})
    assert [t.title.split()[0] for t in tables] == ["Depth", "Depth", "Fused"]
    text = markdown(tables[0])
    assert "| a\\|b | n/a | 2.00 | 1.00 | 25.0% | 50.0% | 4 |" in text
    assert "| stage1 | 2x3 | 50.0% | 3.00 | 2.00 |" in markdown(tables[1])
    assert markdown(tables[2]).splitlines()[-1] == "| 7 | n/a | n/a | n/a | n/a | n/a | 0.0% |"
    assert metric_tables({"depth": {}, "cloud": None}) == []


def test_page_escapes_text_and_loads_nothing_from_outside():
    tables = metric_tables({"depth": {"<script>": _ROW}})
    figure = Figure('a "b".png', "<i>t</i>", "x & y")
    page = render_page("T <1>", {"seed": "<0>"}, tables, [figure], {"c": "c.ply"}, lead="lead & more")
    assert "<script>" not in page and "&lt;script&gt;" in page and 'src="a &quot;b&quot;.png"' in page
    assert "T &lt;1&gt;" in page and "&lt;0&gt;" in page and "lead &amp; more" in page
    tags = []

    class Tags(HTMLParser):
        def handle_starttag(self, tag, attrs):
            tags.append(tag)

    Tags().feed(page)
    assert {"html", "head", "style", "body", "main", "table", "figure", "img", "figcaption", "a"} <= set(tags)
    assert "script" not in tags and "link" not in tags
    assert html_table(tables[0]).startswith("<table><caption>Depth of the reference view</caption>")
