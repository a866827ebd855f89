"""What ``mvsblocks reconstruct INPUT`` was given: an evaluation-layout scan or a COLMAP model.

:func:`detect_input` recognises, in this order:

- an evaluation-layout scan folder: ``pair.txt``, ``cams/`` and ``images/`` (CasMVSNet / DTU test);
- a bare COLMAP sparse model folder (``cameras.txt`` or ``cameras.bin``), whose images are in the
  folder given as ``images`` (``--images DIR``);
- a COLMAP workspace as ``colmap image_undistorter`` or the mapper writes it: ``images/`` and
  ``sparse/`` holding a TEXT or BINARY model, or the mapper's numbered models ``sparse/0``, ``sparse/1``
  ...; ``images`` overrides the image folder. Of several numbered models the one with the most
  registered images is taken (the log says which), unless ``model`` (``--model N``) picks one;
- a folder of photos and nothing else (:data:`PHOTOS`): structure from motion runs first
  (:mod:`mvsblocks.apps.reconstruct.sfm`).
"""

from __future__ import annotations

import logging
import struct
from pathlib import Path
from typing import NamedTuple, Optional, Union

from mvsblocks.apps.reconstruct.sfm import find_photos
from mvsblocks.io import read_images_text

__all__ = ["COLMAP", "EVAL", "PHOTOS", "SceneInput", "detect_input", "numbered_models", "registered_images"]

logger = logging.getLogger(__name__)

#: The three kinds of input.
EVAL, COLMAP, PHOTOS = "eval", "colmap", "photos"

_MODEL_FILES = ("cameras.txt", "cameras.bin")


class SceneInput(NamedTuple):
    """A recognised input.

    Attributes:
        kind: :data:`EVAL`, :data:`COLMAP` or :data:`PHOTOS`.
        path: the scan folder (eval), the sparse model folder (COLMAP) or the photo folder (photos).
        images: the image folder of a COLMAP model or of the photos (``None`` for eval scans).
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


def registered_images(model_dir: Path) -> int:
    """How many images the COLMAP model in ``model_dir`` registers (``images.bin``'s header, or ``images.txt``).

    Raises:
        DataFormatError: a malformed ``images.txt`` (naming it); ValueError: a truncated ``images.bin``.
    """
    binary = model_dir / "images.bin"
    if binary.is_file() and not (model_dir / "cameras.txt").is_file():
        with binary.open("rb") as handle:
            header = handle.read(8)
        if len(header) < 8:
            raise ValueError(f"{binary} is truncated: it has no image count")
        return struct.unpack("<Q", header)[0]
    text = model_dir / "images.txt"
    return len(read_images_text(text)) if text.is_file() else 0


def numbered_models(sparse: Path) -> list[Path]:
    """The mapper's numbered model folders ``sparse/0``, ``sparse/1`` ... that hold a model, by number."""
    if not sparse.is_dir():
        return []
    numbered = [p for p in sparse.iterdir() if p.is_dir() and p.name.isdigit() and _has_model(p)]
    return sorted(numbered, key=lambda p: int(p.name))


def _pick_model(sparse: Path, model: Optional[int]) -> Optional[Path]:
    """The model of a workspace's ``sparse/`` folder (see the module docstring), or ``None`` if it has none."""
    numbered = numbered_models(sparse)
    if model is not None:
        chosen = sparse / str(model)
        if not _has_model(chosen):
            found = ", ".join(p.name for p in numbered) or "none"
            raise FileNotFoundError(f"{chosen} holds no COLMAP model (`model` {model}; numbered models: {found})")
        return chosen
    if _has_model(sparse):
        return sparse
    if not numbered:
        return None
    counts = {p: registered_images(p) for p in numbered}
    chosen = max(numbered, key=lambda p: counts[p])  # the lowest number among ties
    if len(numbered) > 1:
        listing = ", ".join(f"{p.name}: {counts[p]}" for p in numbered)
        logger.warning("%s holds %d models (registered images %s); using %s (pass --model N to choose)",
                       sparse, len(numbered), listing, chosen)  # fmt: skip
    return chosen


def detect_input(
    path: Union[str, Path], images: Union[str, Path, None] = None, model: Optional[int] = None
) -> SceneInput:
    """Recognise the kind of ``path`` (see the module docstring).

    Args:
        path: the INPUT folder.
        images: the image folder of a COLMAP model (required for a bare sparse model).
        model: the numbered model of a workspace's ``sparse/`` folder (default: the one with the most
            registered images).

    Raises:
        FileNotFoundError: ``path`` or a part the layout needs is missing (naming it), or ``model`` names
            no model.
        ValueError: ``path`` is none of the supported layouts, a bare model comes without ``images``, or
            ``model`` is given for an input without numbered models.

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
    if model is not None and not (path / "sparse").is_dir():
        raise ValueError(f"`model` picks a numbered model of a workspace's sparse/ folder, and {path} has no sparse/")
    if (path / "pair.txt").is_file():
        return _eval_scan(path)
    if _has_model(path):
        return SceneInput(COLMAP, path, _image_folder(image_dir, None, path))
    sparse = _pick_model(path / "sparse", model)
    if sparse is not None:
        return SceneInput(COLMAP, sparse, _image_folder(image_dir, path / "images", sparse))
    if not (path / "sparse").exists() and len(find_photos(path)) >= 2:
        return SceneInput(PHOTOS, path, path)
    raise ValueError(
        f"{path} is not a reconstruction input: expected an evaluation-layout scan (pair.txt, cams/, images/), "
        "a COLMAP workspace (images/ and sparse/ with cameras.txt or cameras.bin, or sparse/0, sparse/1 ...), "
        "a sparse model folder, or a folder of at least two photos"
    )
