"""The report's metric tables, built once from ``metrics.json``'s dict and written as Markdown or HTML.

The metrics dict has the keys ``"depth"`` (``{method: depth row}``), ``"ranges"`` (``{stage: range
row}``) and ``"cloud"`` (a cloud row or ``None``), with the rows of :mod:`mvsblocks.apps.report.analysis`.
A missing value (``None``, e.g. an infinite MAE) shows as ``n/a``.

Example:
    >>> row = {"mae": 1.5, "rmse": 2.0, "median": 1.0, "thresholds": [2.5], "within": [0.9], "count": 10}
    >>> print(markdown(metric_tables({"depth": {"plane sweep": row}})[0]))
    | method | MAE (mm) | RMSE (mm) | median (mm) | <= 2.50 mm | valid px |
    | --- | --- | --- | --- | --- | --- |
    | plane sweep | 1.50 | 2.00 | 1.00 | 90.0% | 10 |
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple, Optional

__all__ = ["Table", "html_table", "markdown", "metric_tables"]


class Table(NamedTuple):
    """A titled table of already formatted cells.

    Attributes:
        title: the table's heading.
        header: the column names.
        rows: the cells, one list per row.
    """

    title: str
    header: list[str]
    rows: list[list[str]]


def _num(value: Optional[float], digits: int = 2) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _percent(value: Optional[float]) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}%"


def _depth_table(rows: Mapping[str, Mapping[str, Any]]) -> Table:
    thresholds: Sequence[float] = next(iter(rows.values()))["thresholds"] if rows else []
    header = ["method", "MAE (mm)", "RMSE (mm)", "median (mm)"]
    header += [f"<= {t:.2f} mm" for t in thresholds] + ["valid px"]
    body = []
    for name, row in rows.items():
        cells = [name, _num(row["mae"]), _num(row["rmse"]), _num(row["median"])]
        body.append(cells + [_percent(w) for w in row["within"]] + [str(row["count"])])
    return Table("Depth of the reference view", header, body)


def _range_table(rows: Mapping[str, Mapping[str, Any]]) -> Table:
    header = ["stage", "resolution", "coverage", "mean hi - lo (mm)", "median hi - lo (mm)"]
    body = [
        [name, "x".join(str(s) for s in row.get("resolution", [])), _percent(row["coverage"]),
         _num(row["mean_length"]), _num(row.get("median_length"))]
        for name, row in rows.items()
    ]  # fmt: skip
    return Table("Depth ranges searched by each stage (DDRNet)", header, body)


def _cloud_table(row: Mapping[str, Any]) -> Table:
    tau = row.get("tau")
    header = ["points", "accuracy (mm)", "completeness (mm)", "overall (mm)", "precision", "recall"]
    header.append(f"F-score (tau = {_num(tau)} mm)")
    cells = [str(row["points"]), _num(row.get("accuracy")), _num(row.get("completeness")), _num(row.get("overall"))]
    cells += [_percent(row.get("precision")), _percent(row.get("recall")), _percent(row.get("fscore"))]
    return Table("Fused point cloud against the exact surface", header, [cells])


def metric_tables(metrics: Mapping[str, Any]) -> list[Table]:
    """The tables of the sections present in ``metrics`` (depth, ranges, cloud), in that order."""
    tables = []
    if metrics.get("depth"):
        tables.append(_depth_table(metrics["depth"]))
    if metrics.get("ranges"):
        tables.append(_range_table(metrics["ranges"]))
    if metrics.get("cloud"):
        tables.append(_cloud_table(metrics["cloud"]))
    return tables


def markdown(table: Table) -> str:
    """``table`` as a GitHub Markdown table (no title line)."""
    lines = ["| " + " | ".join(table.header) + " |", "| " + " | ".join("---" for _ in table.header) + " |"]
    lines += ["| " + " | ".join(cell.replace("|", "\\|") for cell in row) + " |" for row in table.rows]
    return "\n".join(lines)


def html_table(table: Table) -> str:
    """``table`` as an escaped HTML ``<table>`` with its title as a caption."""
    head = "".join(f"<th>{html.escape(h)}</th>" for h in table.header)
    rows = "".join("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>" for row in table.rows)
    caption = html.escape(table.title)
    return f"<table><caption>{caption}</caption><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>"
