"""MVSNet ``pair.txt`` view-selection files.

Format (blank lines and extra spaces are tolerated)::

    N
    ref_id
    num_src src_id score src_id score ...
    ... (N blocks of two lines)

All ids must lie in ``[0, N)``; every reference id appears once.
"""

from __future__ import annotations

from typing import Iterable, List, NamedTuple, Sequence, Tuple

from mvsblocks.data.io._common import PathLike, format_float, output_file, text_lines

__all__ = ["ViewPair", "read_pair", "write_pair"]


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


def _int(token: str, number: int, what: str, path: PathLike) -> int:
    try:
        value = float(token)
    except ValueError:
        value = float("nan")
    if value != value or value != int(value):
        raise ValueError(f"{path}: line {number}: expected an integer {what}, got {token!r}")
    return int(value)


def _view_id(token: str, number: int, what: str, num_views: int, path: PathLike) -> int:
    view = _int(token, number, what, path)
    if not 0 <= view < num_views:
        raise ValueError(f"{path}: line {number}: {what} {view} is out of range [0, {num_views})")
    return view


def read_pair(path: PathLike) -> List[ViewPair]:
    """Read an MVSNet ``pair.txt``.

    Args:
        path: the pair file.

    Returns:
        One :class:`ViewPair` per reference view, in file order (each is a ``(ref, [(src, score)])`` tuple).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: a malformed line, an id outside ``[0, N)``, a repeated reference or a wrong count,
            with the file path and line number.

    Example:
        >>> import tempfile, os
        >>> f = os.path.join(tempfile.mkdtemp(), "pair.txt")
        >>> write_pair(f, [(0, [(1, 2.5)]), (1, [(0, 2.5)])])
        >>> read_pair(f)[0].src_views
        [1]
    """
    lines = text_lines(path)
    if not lines:
        raise ValueError(f"{path}: empty pair file, expected the number of views on the first line")
    number, text = lines[0]
    if len(text.split()) != 1:
        raise ValueError(f"{path}: line {number}: expected the number of views alone, got {text!r}")
    num_views = _int(text, number, "number of views", path)
    body = lines[1:]
    if len(body) % 2:
        raise ValueError(f"{path}: line {body[-1][0]}: reference line without its source line")
    pairs: List[ViewPair] = []
    seen = set()
    for (ref_number, ref_text), (src_number, src_text) in zip(body[::2], body[1::2]):
        if len(ref_text.split()) != 1:
            raise ValueError(f"{path}: line {ref_number}: expected one reference view id, got {ref_text!r}")
        ref = _view_id(ref_text, ref_number, "reference view id", num_views, path)
        if ref in seen:
            raise ValueError(f"{path}: line {ref_number}: reference view {ref} listed twice")
        seen.add(ref)
        pairs.append(ViewPair(ref, _sources(src_text, src_number, num_views, path)))
    if len(pairs) != num_views:
        raise ValueError(f"{path}: line 1 declares {num_views} views but the file lists {len(pairs)}")
    return pairs


def _sources(text: str, number: int, num_views: int, path: PathLike) -> List[Tuple[int, float]]:
    tokens = text.split()
    count = _int(tokens[0], number, "number of source views", path)
    if count < 0 or len(tokens) != 1 + 2 * count:
        raise ValueError(
            f"{path}: line {number}: expected 'num_src' followed by {max(count, 0)} (id, score) pairs, got {text!r}"
        )
    sources = []
    for view_tok, score_tok in zip(tokens[1::2], tokens[2::2]):
        view = _view_id(view_tok, number, "source view id", num_views, path)
        try:
            score = float(score_tok)
        except ValueError:
            raise ValueError(f"{path}: line {number}: expected a float score, got {score_tok!r}") from None
        sources.append((view, score))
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
        ValueError: an id outside ``[0, N)`` or a repeated reference, naming the view.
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
        rows.append(str(int(ref)))
        rows.append(" ".join([str(len(sources))] + [f"{int(v)} {format_float(s)}" for v, s in sources]))
    output_file(path, overwrite).write_text("\n".join(rows) + "\n", encoding="utf-8")
