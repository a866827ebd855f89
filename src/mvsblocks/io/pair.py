"""MVSNet ``pair.txt`` view-selection files.

Format (blank lines and extra spaces are tolerated)::

    N
    ref_id
    num_src src_id score src_id score ...
    ... (N blocks of two lines)

All ids are integers in ``[0, N)``; every reference id appears once; no view is its own source and
no source appears twice in one block; scores are finite numbers.
"""

from __future__ import annotations

import math
from typing import Iterable, List, NamedTuple, Sequence, Tuple

from mvsblocks.io._common import PathLike, format_float
from mvsblocks.io.atomic import atomic_file
from mvsblocks.io.errors import DataFormatError, parse_float, parse_int, read_text_lines

__all__ = ["MAX_VIEWS", "ViewPair", "read_pair", "write_pair"]

#: The largest view count a ``pair.txt`` may declare.
MAX_VIEWS = 1_000_000


class ViewPair(NamedTuple):
    """One block of a ``pair.txt``: a reference view and its scored source views, best first.

    Attributes:
        ref_view: the reference view id.
        sources: ``[(src_view, score), ...]`` in file order.
    """

    ref_view: int
    sources: List[Tuple[int, float]]

    @property
    def src_views(self) -> List[int]:
        """The source view ids in file order."""
        return [view for view, _ in self.sources]


def _count_line(lines: List[Tuple[int, str]], path: PathLike) -> int:
    if not lines:
        raise DataFormatError(path, "empty pair file, expected the number of views on the first line")
    number, text = lines[0]
    if len(text.split()) != 1:
        raise DataFormatError(path, f"expected the number of views alone, got {text[:80]!r}", line=number)
    return parse_int(text, path, number, "number of views", low=0, high=MAX_VIEWS + 1)


def read_pair(path: PathLike) -> List[ViewPair]:
    """Read an MVSNet ``pair.txt``.

    Args:
        path: the pair file.

    Returns:
        One :class:`ViewPair` per reference view, in file order (each is a ``(ref, [(src, score)])`` tuple).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        DataFormatError: (a ``ValueError``) a malformed line, an id that is not an integer or lies
            outside ``[0, N)``, a repeated reference, a view paired with itself or twice with the same
            reference, a score that is not a finite number, counts that do not match, or text that is
            not UTF-8, with the file path and line number.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "pair.txt")
        >>> write_pair(f, [(0, [(1, 2.5)]), (1, [(0, 2.5)])])
        >>> read_pair(f)[0].src_views
        [1]
    """
    lines = read_text_lines(path)
    num_views = _count_line(lines, path)
    body = lines[1:]
    if len(body) % 2:
        raise DataFormatError(path, "reference line without its source line", line=body[-1][0])
    if len(body) // 2 != num_views:
        raise DataFormatError(path, f"line 1 declares {num_views} views but the file lists {len(body) // 2}")
    pairs: List[ViewPair] = []
    seen = set()
    for (ref_number, ref_text), (src_number, src_text) in zip(body[::2], body[1::2]):
        if len(ref_text.split()) != 1:
            raise DataFormatError(path, f"expected one reference view id, got {ref_text[:80]!r}", line=ref_number)
        ref = parse_int(ref_text, path, ref_number, "reference view id", low=0, high=num_views)
        if ref in seen:
            raise DataFormatError(path, f"reference view {ref} listed twice", line=ref_number)
        seen.add(ref)
        pairs.append(ViewPair(ref, _sources(src_text, src_number, ref, num_views, path)))
    return pairs


def _sources(text: str, number: int, ref: int, num_views: int, path: PathLike) -> List[Tuple[int, float]]:
    tokens = text.split()
    count = parse_int(tokens[0], path, number, "number of source views", low=0)
    if len(tokens) != 1 + 2 * count:
        raise DataFormatError(
            path, f"expected 'num_src' followed by {count} (id, score) pairs, got {text[:80]!r}", line=number
        )
    sources: List[Tuple[int, float]] = []
    for view_tok, score_tok in zip(tokens[1::2], tokens[2::2]):
        view = parse_int(view_tok, path, number, "source view id", low=0, high=num_views)
        if view == ref or view in (v for v, _ in sources):
            what = "paired with itself" if view == ref else "listed twice"
            raise DataFormatError(path, f"source view {view} of reference {ref} is {what}", line=number)
        sources.append((view, parse_float(score_tok, path, number, "score")))
    return sources


def write_pair(
    path: PathLike,
    pairs: Iterable[Tuple[int, Sequence[Tuple[int, float]]]],
    overwrite: bool = False,
) -> None:
    """Write an MVSNet ``pair.txt``; ``N`` is the number of entries.

    Args:
        path: the file to create (parent folders are created).
        pairs: ``[(ref_view, [(src_view, score), ...]), ...]`` (e.g. :class:`ViewPair` s), one per view.
        overwrite: replace an existing file.

    Raises:
        ValueError: an id outside ``[0, N)``, a repeated reference, a view paired with itself or twice,
            or a score that is not finite, naming the view.
        FileExistsError: ``path`` exists and ``overwrite`` is False.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "pair.txt")
        >>> write_pair(f, [(0, [(1, 1.0)]), (1, [])])
        >>> [p.ref_view for p in read_pair(f)]
        [0, 1]
    """
    pairs = [(ref, list(sources)) for ref, sources in pairs]
    num_views = len(pairs)
    rows = [str(num_views)]
    seen = set()
    for ref, sources in pairs:
        for view, what in [(ref, "reference view"), *((src, f"source view of {ref}") for src, _ in sources)]:
            if int(view) != view or not 0 <= view < num_views:
                raise ValueError(f"`pairs`: {what} id {view} is out of range [0, {num_views})")
        if ref in seen:
            raise ValueError(f"`pairs`: reference view {ref} listed twice")
        seen.add(ref)
        views = [int(v) for v, _ in sources]
        if ref in views or len(set(views)) != len(views):
            raise ValueError(f"`pairs`: the sources of view {ref} must be distinct views other than {ref}, got {views}")
        if not all(math.isfinite(float(score)) for _, score in sources):
            raise ValueError(f"`pairs`: the scores of view {ref} must be finite")
        rows.append(str(int(ref)))
        rows.append(" ".join([str(len(sources))] + [f"{int(v)} {format_float(s)}" for v, s in sources]))
    with atomic_file(path, overwrite) as temporary:
        temporary.write_text("\n".join(rows) + "\n", encoding="utf-8")
