"""Binary PLY point clouds: an atomic writer and a strict reader.

:func:`write_ply` writes ``format binary_little_endian 1.0`` with one ``vertex`` element whose
properties are ``x y z`` (``float``), optionally ``nx ny nz`` (``float``), then ``red green blue``
(``uchar``) — the layout Open3D writes, read by Open3D, MeshLab, CloudCompare, plyfile and trimesh.
:func:`read_ply` parses the header itself and reads the vertex element into a numpy structured array
(binary little/big endian or ascii; scalar properties; other elements may follow the vertices). Every
malformed file raises :class:`~mvsblocks.io.errors.DataFormatError` naming it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple, Optional, Union

import numpy as np
import torch

from mvsblocks.io.atomic import atomic_file
from mvsblocks.io.errors import DataFormatError
from mvsblocks.validation import check_floating, check_shape

__all__ = [
    "PLY_TYPES",
    "PointCloud",
    "check_cloud",
    "empty_cloud",
    "ply_header",
    "read_ply",
    "vertex_records",
    "write_ply",
]


class PointCloud(NamedTuple):
    """A coloured point cloud.

    Attributes:
        points: ``(N, 3)`` float32 world points.
        colors: ``(N, 3)`` uint8 RGB.
        normals: ``(N, 3)`` float32 unit normals, or ``None``.

    Example:
        >>> cloud = empty_cloud()
        >>> cloud.points.shape, cloud.colors.dtype, cloud.normals
        (torch.Size([0, 3]), torch.uint8, None)
    """

    points: torch.Tensor
    colors: torch.Tensor
    normals: Optional[torch.Tensor] = None


def empty_cloud(normals: bool = False) -> PointCloud:
    """A cloud with no points (``normals=True``: with an empty ``(0, 3)`` normal array)."""
    return PointCloud(
        torch.zeros(0, 3, dtype=torch.float32),
        torch.zeros(0, 3, dtype=torch.uint8),
        torch.zeros(0, 3, dtype=torch.float32) if normals else None,
    )


def check_cloud(cloud: PointCloud) -> None:
    """Raise ``ValueError``/``TypeError`` unless ``cloud`` holds ``(N, 3)`` points, uint8 colours and normals."""
    if not isinstance(cloud, PointCloud):
        raise TypeError(f"`cloud` must be a PointCloud, got {type(cloud).__name__}")
    check_shape(cloud.points, "cloud.points", ["N", "3"])
    check_floating(cloud.points, "cloud.points")
    check_shape(cloud.colors, "cloud.colors", [str(len(cloud.points)), "3"])
    if cloud.colors.dtype != torch.uint8:
        raise TypeError(f"`cloud.colors` must be uint8, got dtype {cloud.colors.dtype}")
    if cloud.normals is not None:
        check_shape(cloud.normals, "cloud.normals", [str(len(cloud.points)), "3"])
        check_floating(cloud.normals, "cloud.normals")


#: PLY scalar type names (both spellings of the spec) → numpy type codes (without byte order)
PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
_FORMATS = {"binary_little_endian": "<", "binary_big_endian": ">", "ascii": "="}
_MAX_HEADER = 1 << 16
PathLike = Union[str, os.PathLike]


def ply_header(count: int, with_normals: bool) -> bytes:
    """The header :func:`write_ply` writes for ``count`` vertices (with ``nx ny nz`` when ``with_normals``).

    With :func:`vertex_records`, for writers that stream a cloud in parts: the file :func:`write_ply` writes
    is ``ply_header(N, normals) + vertex_records(cloud).tobytes()``.
    """
    names = ["x", "y", "z"] + (["nx", "ny", "nz"] if with_normals else [])
    lines = ["ply", "format binary_little_endian 1.0", "comment written by mvsblocks", f"element vertex {count}"]
    lines += [f"property float {name}" for name in names]
    lines += [f"property uchar {name}" for name in ("red", "green", "blue")]
    return ("\n".join([*lines, "end_header"]) + "\n").encode("ascii")


def vertex_records(cloud: PointCloud) -> np.ndarray:
    """``(N,)`` the vertex records :func:`write_ply` writes for ``cloud`` (a little-endian structured array)."""
    with_normals = cloud.normals is not None
    fields = [(n, "<f4") for n in ("x", "y", "z")] + [(n, "<f4") for n in ("nx", "ny", "nz")] * with_normals
    data = np.empty(cloud.points.shape[0], dtype=fields + [(n, "u1") for n in ("red", "green", "blue")])
    columns = [cloud.points] + ([cloud.normals] if with_normals else []) + [cloud.colors]
    names = iter(data.dtype.names)
    for column in columns:
        values = column.detach().cpu().numpy()
        for k in range(3):
            data[next(names)] = values[:, k]
    return data


def write_ply(path: PathLike, cloud: PointCloud, *, overwrite: bool = False) -> Path:
    """Write ``cloud`` as a binary little-endian PLY, atomically.

    Through :func:`mvsblocks.io.atomic_file`: a temporary sibling, fsynced and moved into place,
    so ``path`` never holds a partial file; on failure the temporary file is removed.

    Args:
        path: destination ``.ply``.
        cloud: :class:`PointCloud` (finite points).
        overwrite: replace an existing file (otherwise ``FileExistsError``).

    Returns:
        The written path.

    Example:
        >>> import tempfile, pathlib
        >>> cloud = PointCloud(torch.rand(4, 3), torch.zeros(4, 3, dtype=torch.uint8))
        >>> path = write_ply(pathlib.Path(tempfile.mkdtemp()) / "cloud.ply", cloud)
        >>> read_ply(path).points.equal(cloud.points)
        True
    """
    check_cloud(cloud)
    for name, tensor in (("cloud.points", cloud.points), ("cloud.normals", cloud.normals)):
        if tensor is not None and not bool(torch.isfinite(tensor).all()):
            raise ValueError(f"`{name}` must be finite, but it contains NaN or inf")
    data = vertex_records(cloud)
    with atomic_file(path, overwrite) as temporary:  # never a folder, FIFO, device node or socket
        _write(temporary, ply_header(len(data), cloud.normals is not None), data)
    return Path(path)


def _write(path: Path, header: bytes, data: np.ndarray) -> None:
    with open(path, "wb") as f:
        f.write(header)
        f.write(data.tobytes())


def _header_lines(path: Path, raw: bytes) -> tuple[list[str], int]:
    """The header lines after ``ply`` and the offset of the data."""
    end = raw.find(b"end_header")
    if not raw.startswith(b"ply") or end < 0:
        raise DataFormatError(path, "not a PLY file (no 'ply' magic or no 'end_header' in the first 64 KiB)")
    offset = raw.index(b"\n", end) + 1 if b"\n" in raw[end:] else len(raw)
    return raw[:end].decode("ascii", errors="replace").replace("\r", "").split("\n")[1:], offset


def _add_property(path: Path, element: tuple[str, int, list[tuple[str, str]]], name: str, kind: str, number: int):
    if any(name == known for known, _ in element[2]):
        raise DataFormatError(
            path, f"header line {number}: element {element[0]!r}: property {name!r} occurs more than once"
        )
    element[2].append((name, kind))


def _parse_header(path: Path, raw: bytes) -> tuple[str, list[tuple[str, int, list[tuple[str, str]]]], int]:
    """``(byte order, [(element, count, [(property, type code)])], data offset)`` of a PLY file."""
    lines, offset = _header_lines(path, raw)
    order, elements = None, []
    for number, line in enumerate(lines, start=2):
        words = line.split()
        if not words or words[0] in ("comment", "obj_info"):
            continue
        if words[0] == "format" and len(words) == 3 and words[1] in _FORMATS and words[2] == "1.0":
            order = _FORMATS[words[1]]
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            elements.append((words[1], int(words[2]), []))
        elif words[0] == "property" and len(words) == 3 and words[1] in PLY_TYPES and elements:
            _add_property(path, elements[-1], words[2], PLY_TYPES[words[1]], number)
        elif words[0] == "property" and len(words) == 5 and words[1] == "list" and elements:
            _add_property(path, elements[-1], words[4], "list", number)
        else:
            raise DataFormatError(path, f"malformed PLY header line {number}: {line!r}")
    if order is None:
        raise DataFormatError(path, "the PLY header has no valid 'format' line")
    return order, elements, offset


def _ascii_values(path: Path, words: list[bytes], names: tuple[str, ...]) -> np.ndarray:
    """The ascii values as float64 ``(count, len(names))``; a word that is no number is named with its vertex."""
    try:
        return np.array(words, dtype=np.float64).reshape(-1, len(names))
    except ValueError:
        pass
    for index, word in enumerate(words):
        try:
            float(word)
        except ValueError:
            vertex, column = divmod(index, len(names))
            text = word.decode("ascii", errors="replace")[:32]
            raise DataFormatError(
                path, f"vertex {vertex}: {text!r} is not a number (property {names[column]!r})"
            ) from None
    raise DataFormatError(path, "the ascii vertex values are not numbers")  # pragma: no cover - numpy agrees with float


def _check_integers(path: Path, values: np.ndarray, name: str, dtype: np.dtype) -> None:
    """Refuse ascii values that the integer property ``name`` cannot hold (instead of wrapping them)."""
    info = np.iinfo(dtype)
    bad = np.flatnonzero((values != np.round(values)) | (values < info.min) | (values > info.max))
    if bad.size:
        vertex = int(bad[0])
        limits = f"integers in [{info.min}, {info.max}]"
        raise DataFormatError(path, f"vertex {vertex}: {values[vertex]:g} does not fit property {name!r} ({limits})")


def _vertex_data(path: Path, raw: bytes) -> np.ndarray:
    order, elements, offset = _parse_header(path, raw)
    if not elements or elements[0][0] != "vertex":
        raise DataFormatError(path, f"the first PLY element must be 'vertex', got {[e[0] for e in elements]}")
    _, count, properties = elements[0]
    if any(kind == "list" for _, kind in properties):
        raise DataFormatError(path, "list properties in the 'vertex' element are not supported")
    dtype = np.dtype([(name, ("<" if order == "=" else order) + kind) for name, kind in properties])
    if order == "=":
        words = raw[offset:].split()
        if len(words) < count * len(properties):
            raise DataFormatError(path, f"truncated ascii PLY: {count} vertices declared")
        table = _ascii_values(path, words[: count * len(properties)], dtype.names)
        data = np.empty(count, dtype=dtype)
        for k, name in enumerate(dtype.names):
            if dtype[name].kind in "iu":
                _check_integers(path, table[:, k], name, dtype[name])
            data[name] = table[:, k]
        return data
    if len(raw) - offset < count * dtype.itemsize:
        raise DataFormatError(path, f"truncated PLY: {count} vertices of {dtype.itemsize} bytes declared")
    return np.frombuffer(raw, dtype=dtype, count=count, offset=offset)


def _columns(path: Path, data: np.ndarray, names: tuple[str, ...], kind: str) -> torch.Tensor:
    missing = [n for n in names if n not in data.dtype.names]
    if missing:
        raise DataFormatError(path, f"the PLY vertices have no {', '.join(missing)} properties")
    values = np.stack([data[n] for n in names], axis=-1)
    if kind == "color" and values.dtype.kind == "f":
        values = np.clip(np.rint(values * 255.0), 0, 255)
    elif kind == "color":
        values = np.clip(values, 0, 255)
    return torch.from_numpy(np.ascontiguousarray(values, dtype=np.uint8 if kind == "color" else np.float32))


def read_ply(path: PathLike) -> PointCloud:
    """Read the vertices of a PLY file as a :class:`PointCloud`.

    ``x y z`` are required; ``red green blue`` (or ``r g b``; float colours in ``[0, 1]`` are scaled)
    read as 0 when absent; ``nx ny nz`` give the normals when present.

    Args:
        path: a ``.ply`` file.

    Returns:
        :class:`PointCloud` (float32 points and normals, uint8 colours).

    Raises:
        DataFormatError: (a ``ValueError``) naming the file, when it is not a PLY file, its header is
            malformed (a property given twice in an element, too), it is truncated, it lacks ``x y z``, or an
            ascii value is no number or does not fit its integer property (naming the vertex).
    """
    path = Path(path)
    with open(path, "rb") as f:
        head = f.read(_MAX_HEADER)
        raw = head + f.read() if b"end_header" in head else head
    data = _vertex_data(path, raw)
    points = _columns(path, data, ("x", "y", "z"), "point")
    names = set(data.dtype.names)
    rgb = ("red", "green", "blue") if {"red", "green", "blue"} <= names else ("r", "g", "b")
    colors = _columns(path, data, rgb, "color") if set(rgb) <= names else torch.zeros(len(points), 3, dtype=torch.uint8)
    normals = _columns(path, data, ("nx", "ny", "nz"), "point") if {"nx", "ny", "nz"} <= names else None
    return PointCloud(points, colors, normals)
