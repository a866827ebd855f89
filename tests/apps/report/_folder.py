"""Checks of a written report folder that need no browser: HTML, images, JSON."""

from __future__ import annotations

import json
import math
import struct
import zlib
from html.parser import HTMLParser
from pathlib import Path

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


class _Collector(HTMLParser):
    """Every tag, ``src`` and ``href`` of a page; raises on unbalanced block tags."""

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.tags: list[str] = []
        self.sources: list[str] = []
        self.links: list[str] = []
        self.open: list[str] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        values = dict(attrs)
        if tag == "img":
            self.sources.append(values["src"])
            assert values.get("alt"), "every image has alt text"
        if "href" in values:
            self.links.append(values["href"])
        if tag not in ("img", "meta", "br", "link"):
            self.open.append(tag)

    def handle_endtag(self, tag):
        assert self.open and self.open[-1] == tag, f"</{tag}> closes <{self.open[-1] if self.open else None}>"
        self.open.pop()

    def handle_data(self, data):
        self.text.append(data)


def check_png(path: Path) -> tuple[int, int]:
    """Assert ``path`` is a well-formed PNG (signature, chunk CRCs, IHDR, IEND); return (width, height)."""
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path} is not a PNG"
    offset, kinds, size = 8, [], None
    while offset < len(data):
        (length,) = struct.unpack(">I", data[offset : offset + 4])
        kind = data[offset + 4 : offset + 8]
        body = data[offset + 8 : offset + 8 + length]
        (crc,) = struct.unpack(">I", data[offset + 8 + length : offset + 12 + length])
        assert zlib.crc32(kind + body) == crc, f"{path}: bad CRC in chunk {kind!r}"
        if kind == b"IHDR":
            size = struct.unpack(">II", body[:8])
        kinds.append(kind)
        offset += 12 + length
    assert kinds[0] == b"IHDR" and kinds[-1] == b"IEND" and b"IDAT" in kinds, f"{path}: chunks {kinds}"
    assert size[0] > 0 and size[1] > 0
    return size


def check_page(folder: Path) -> _Collector:
    """Parse ``report.html``; every image is a PNG inside the folder; nothing is loaded from outside."""
    page = (folder / "report.html").read_text(encoding="utf-8")
    parser = _Collector()
    parser.feed(page)
    parser.close()
    assert parser.open == [], f"unclosed tags {parser.open}"
    assert "script" not in parser.tags and "link" not in parser.tags and "iframe" not in parser.tags
    assert "http://" not in page and "https://" not in page and "url(" not in page
    for reference in parser.sources + parser.links:
        assert not reference.startswith("/") and ":" not in reference, f"non-relative reference {reference}"
        target = (folder / reference).resolve()
        assert target.is_relative_to(folder.resolve()) and target.exists(), f"{reference} missing in {folder}"
    for source in parser.sources:
        check_png(folder / source)
    return parser


def _strict(value: str):
    raise ValueError(f"non-standard JSON constant {value}")


def check_numbers(value, where: str = "metrics") -> None:
    """Every number in a JSON value is finite (``None`` marks a missing value)."""
    if isinstance(value, dict):
        for key, item in value.items():
            check_numbers(item, f"{where}.{key}")
    elif isinstance(value, list):
        for i, item in enumerate(value):
            check_numbers(item, f"{where}[{i}]")
    elif isinstance(value, (int, float)) and not isinstance(value, bool):
        assert math.isfinite(value), f"{where} = {value}"


def load_metrics(folder: Path) -> dict:
    """``metrics.json`` read as strict JSON, every number checked finite."""
    metrics = json.loads((folder / "metrics.json").read_text(encoding="utf-8"), parse_constant=_strict)
    check_numbers(metrics)
    return metrics
