"""What ``mvsblocks reconstruct INPUT`` was given: an evaluation-layout scan or a COLMAP model.

:func:`detect_input` recognises, in this order:

- an evaluation-layout scan folder: ``pair.txt``, ``cams/`` and ``images/`` (CasMVSNet / DTU test);
- a bare COLMAP sparse model folder (``cameras.txt`` or ``cameras.bin``), whose images are in the
  folder given as ``images`` (``--images DIR``);
- a COLMAP workspace as ``colmap image_undistorter`` (or the mapper) writes it: ``images/`` and
  ``sparse/`` (or ``sparse/0``) holding a TEXT or BINARY model; ``images`` overrides the image folder.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple, Optional, Union

__all__ = ["COLMAP", "EVAL", "SceneInput", "detect_input"]

#: The two kinds of input.
EVAL, COLMAP = "eval", "colmap"

_MODEL_FILES = ("cameras.txt", "cameras.bin")


class SceneInput(NamedTuple):
    """A recognised input.

    Attributes:
        kind: :data:`EVAL` or :data:`COLMAP`.
        path: the scan folder (eval) or the sparse model folder (COLMAP).
        images: the image folder of a COLMAP model (``None`` for eval scans).
    """

    kind: str
    path: Path
    images: Optional[Path]


def _has_model(folder: Path) -> bool:
    return any((folder / name).is_file() for name in _MODEL_FILES)


def _eval_scan(path: Path) -> SceneInput:
    for name in ("cams", "images"):
        if not (path / name).is_dir():
            raise FileNotFoundError(
                f"{path / name} is missing: an evaluation-layout scan needs pair.txt, cams/, images/"
            )
    return SceneInput(EVAL, path, None)


def _image_folder(images: Optional[Path], default: Optional[Path], model: Path) -> Path:
    folder = images if images is not None else default
    if folder is None:
        raise ValueError(f"{model} is a bare COLMAP sparse model: pass its image folder as `images` (--images DIR)")
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder} is not a folder of images (the images of the COLMAP model {model})")
    return folder


def detect_input(path: Union[str, Path], images: Union[str, Path, None] = None) -> SceneInput:
    """Recognise the kind of ``path`` (see the module docstring).

    Args:
        path: the INPUT folder.
        images: the image folder of a COLMAP model (required for a bare sparse model).

    Raises:
        FileNotFoundError: ``path`` or a part the layout needs is missing (naming it).
        ValueError: ``path`` is none of the supported layouts, or a bare model comes without ``images``.

    Example:
        >>> import tempfile, pathlib
        >>> scan = pathlib.Path(tempfile.mkdtemp())
        >>> for name in ("cams", "images"): (scan / name).mkdir()
        >>> _ = (scan / "pair.txt").write_text("0\\n")
        >>> detect_input(scan).kind
        'eval'
    """
    path = Path(path)
    image_dir = None if images is None else Path(images)
    if not path.is_dir():
        raise FileNotFoundError(f"{path} does not exist or is not a folder")
    if (path / "pair.txt").is_file():
        return _eval_scan(path)
    if _has_model(path):
        return SceneInput(COLMAP, path, _image_folder(image_dir, None, path))
    for sparse in (path / "sparse", path / "sparse" / "0"):
        if _has_model(sparse):
            return SceneInput(COLMAP, sparse, _image_folder(image_dir, path / "images", sparse))
    raise ValueError(
        f"{path} is not a reconstruction input: expected an evaluation-layout scan (pair.txt, cams/, images/), "
        "a COLMAP workspace (images/ and sparse/ with cameras.txt or cameras.bin) or a sparse model folder"
    )
