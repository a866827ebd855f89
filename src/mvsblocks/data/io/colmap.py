"""Import a COLMAP sparse model (TEXT format) into the evaluation layout.

COLMAP writes binary models by default; convert with
``colmap model_converter --input_path sparse/0 --output_path sparse_txt --output_type TXT``.
Distorted camera models must be undistorted first with ``colmap image_undistorter`` (it writes
PINHOLE cameras and the matching undistorted images).

Convention:
    COLMAP puts the centre of the top-left pixel at ``(0.5, 0.5)``; this library puts it at
    ``(0, 0)``. :func:`colmap_intrinsics` therefore subtracts 0.5 from the principal point (turn
    this off with ``pixel_offset=0.0`` to copy COLMAP's numbers unchanged). ``images.txt`` stores the
    world→camera rotation as a unit quaternion ``qw qx qy qz`` (Hamilton convention) and the
    translation ``t``, which is exactly the library's extrinsic ``[R | t]`` with OpenCV axes.
"""

from __future__ import annotations

import logging
import shutil
from pathlib import Path
from typing import Dict, List, NamedTuple, Sequence, Tuple

import numpy as np

from mvsblocks.data.io._common import PathLike, existing_file, text_lines
from mvsblocks.data.io.cams import CamFile, write_cam
from mvsblocks.data.io.images import _pillow, read_image, write_image
from mvsblocks.data.io.layout import prepare_scan_dir
from mvsblocks.data.io.pair import ViewPair, write_pair

__all__ = [
    "ColmapCamera",
    "ColmapImage",
    "ColmapModel",
    "ColmapPoint3D",
    "colmap_intrinsics",
    "import_colmap",
    "qvec_to_rotmat",
    "read_cameras_text",
    "read_colmap_model",
    "read_images_text",
    "read_points3d_text",
    "view_selection_scores",
]

logger = logging.getLogger(__name__)

# Number of parameters of each supported model, and the indices of its distortion coefficients.
_MODELS: Dict[str, Tuple[int, Tuple[int, ...]]] = {
    "SIMPLE_PINHOLE": (3, ()),  # f cx cy
    "PINHOLE": (4, ()),  # fx fy cx cy
    "SIMPLE_RADIAL": (4, (3,)),  # f cx cy k
    "RADIAL": (5, (3, 4)),  # f cx cy k1 k2
    "OPENCV": (8, (4, 5, 6, 7)),  # fx fy cx cy k1 k2 p1 p2
}
_UNDISTORT_HINT = "undistort the images with `colmap image_undistorter`, which writes PINHOLE cameras"


class ColmapCamera(NamedTuple):
    """One line of ``cameras.txt``: ``CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]``."""

    camera_id: int
    model: str
    width: int
    height: int
    params: np.ndarray


class ColmapImage(NamedTuple):
    """One entry of ``images.txt``.

    Attributes:
        image_id, camera_id, name: as in the file.
        qvec: ``(4,)`` unit quaternion ``qw qx qy qz`` of the world→camera rotation.
        tvec: ``(3,)`` world→camera translation.
        xys: ``(N, 2)`` keypoints (COLMAP pixel convention).
        point3d_ids: ``(N,)`` int64, ``-1`` where the keypoint has no 3D point.
    """

    image_id: int
    qvec: np.ndarray
    tvec: np.ndarray
    camera_id: int
    name: str
    xys: np.ndarray
    point3d_ids: np.ndarray

    def extrinsic(self) -> np.ndarray:
        """World→camera ``(4, 4)`` float64."""
        extrinsic = np.eye(4)
        extrinsic[:3, :3] = qvec_to_rotmat(self.qvec)
        extrinsic[:3, 3] = self.tvec
        return extrinsic


class ColmapPoint3D(NamedTuple):
    """One line of ``points3D.txt``: ``POINT3D_ID X Y Z R G B ERROR TRACK[] as (IMAGE_ID, POINT2D_IDX)``."""

    point3d_id: int
    xyz: np.ndarray
    rgb: np.ndarray
    error: float
    image_ids: np.ndarray
    point2d_idxs: np.ndarray


class ColmapModel(NamedTuple):
    """A sparse model: dicts keyed by the COLMAP ids."""

    cameras: Dict[int, ColmapCamera]
    images: Dict[int, ColmapImage]
    points3d: Dict[int, ColmapPoint3D]


def qvec_to_rotmat(qvec: Sequence[float]) -> np.ndarray:
    """The rotation matrix ``(3, 3)`` of a quaternion ``(qw, qx, qy, qz)`` (normalised first).

    Example:
        >>> s = np.sqrt(0.5)  # 90 degrees about z
        >>> (np.round(qvec_to_rotmat([s, 0, 0, s]), 6) + 0.0).tolist()
        [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
    """
    q = np.asarray(qvec, dtype=np.float64)
    norm = np.linalg.norm(q)
    if q.shape != (4,) or not np.isfinite(norm) or norm < 1e-12:
        raise ValueError(f"`qvec` must be a non-zero quaternion (qw, qx, qy, qz), got {qvec!r}")
    w, x, y, z = q / norm
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _floats(tokens: Sequence[str], number: int, what: str, path: Path) -> np.ndarray:
    try:
        return np.array([float(t) for t in tokens], dtype=np.float64)
    except ValueError:
        raise ValueError(f"{path}: line {number}: expected numbers for {what}, got {' '.join(tokens)!r}") from None


def _integer(token: str, number: int, what: str, path: Path) -> int:
    try:
        return int(token)
    except ValueError:
        raise ValueError(f"{path}: line {number}: expected an integer {what}, got {token!r}") from None


def _data_lines(path: PathLike) -> List[Tuple[int, str]]:
    return [(n, text) for n, text in text_lines(path) if not text.startswith("#")]


def read_cameras_text(path: PathLike) -> Dict[int, ColmapCamera]:
    """Read COLMAP ``cameras.txt`` (models SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV).

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: an unsupported model or a malformed line, with the path and line number.
    """
    path = existing_file(path)
    cameras = {}
    for number, text in _data_lines(path):
        tokens = text.split()
        if len(tokens) < 4:
            raise ValueError(f"{path}: line {number}: expected 'CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]', got {text!r}")
        model = tokens[1].upper()
        if model not in _MODELS:
            raise ValueError(
                f"{path}: line {number}: unsupported camera model {tokens[1]!r} "
                f"(supported: {', '.join(_MODELS)}); {_UNDISTORT_HINT}"
            )
        count = _MODELS[model][0]
        if len(tokens) != 4 + count:
            raise ValueError(f"{path}: line {number}: model {model} takes {count} parameters, got {len(tokens) - 4}")
        camera = ColmapCamera(
            camera_id=_integer(tokens[0], number, "CAMERA_ID", path),
            model=model,
            width=_integer(tokens[2], number, "WIDTH", path),
            height=_integer(tokens[3], number, "HEIGHT", path),
            params=_floats(tokens[4:], number, f"the {model} parameters", path),
        )
        cameras[camera.camera_id] = camera
    return cameras


def read_images_text(path: PathLike) -> Dict[int, ColmapImage]:
    """Read COLMAP ``images.txt``: per image a pose line and a (possibly empty) 2D-points line.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: a malformed line, with the path and line number.
    """
    path = existing_file(path)
    with open(path, encoding="utf-8") as handle:
        raw = [(i + 1, line.strip()) for i, line in enumerate(handle) if not line.lstrip().startswith("#")]
    images = {}
    index = 0
    while index < len(raw):
        number, text = raw[index]
        index += 1
        if not text:
            continue
        tokens = text.split()
        if len(tokens) < 10:
            raise ValueError(
                f"{path}: line {number}: expected 'IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME', got {text!r}"
            )
        points_number, points_text = raw[index] if index < len(raw) else (number + 1, "")
        index += 1
        point_tokens = points_text.split()
        if len(point_tokens) % 3:
            raise ValueError(
                f"{path}: line {points_number}: expected 'X Y POINT3D_ID' triples, got {len(point_tokens)} values"
            )
        points = _floats(point_tokens, points_number, "the 2D points", path).reshape(-1, 3)
        image = ColmapImage(
            image_id=_integer(tokens[0], number, "IMAGE_ID", path),
            qvec=_floats(tokens[1:5], number, "the quaternion", path),
            tvec=_floats(tokens[5:8], number, "the translation", path),
            camera_id=_integer(tokens[8], number, "CAMERA_ID", path),
            name=" ".join(tokens[9:]),
            xys=points[:, :2],
            point3d_ids=points[:, 2].astype(np.int64),
        )
        qvec_to_rotmat(image.qvec)  # validates the quaternion
        images[image.image_id] = image
    return images


def read_points3d_text(path: PathLike) -> Dict[int, ColmapPoint3D]:
    """Read COLMAP ``points3D.txt``.

    Raises:
        FileNotFoundError: ``path`` does not exist.
        ValueError: a malformed line, with the path and line number.
    """
    path = existing_file(path)
    points = {}
    for number, text in _data_lines(path):
        tokens = text.split()
        if len(tokens) < 8 or (len(tokens) - 8) % 2:
            raise ValueError(
                f"{path}: line {number}: expected 'POINT3D_ID X Y Z R G B ERROR (IMAGE_ID POINT2D_IDX)*', got {text!r}"
            )
        track = np.array([_integer(t, number, "track entry", path) for t in tokens[8:]], dtype=np.int64)
        point = ColmapPoint3D(
            point3d_id=_integer(tokens[0], number, "POINT3D_ID", path),
            xyz=_floats(tokens[1:4], number, "XYZ", path),
            rgb=_floats(tokens[4:7], number, "RGB", path).astype(np.uint8),
            error=float(_floats(tokens[7:8], number, "ERROR", path)[0]),
            image_ids=track[0::2],
            point2d_idxs=track[1::2],
        )
        points[point.point3d_id] = point
    return points


def read_colmap_model(sparse_dir: PathLike) -> ColmapModel:
    """Read ``cameras.txt``, ``images.txt`` and ``points3D.txt`` from ``sparse_dir``.

    Raises:
        FileNotFoundError: a missing file (with a hint when only the binary ``.bin`` model exists).

    Example:
        >>> model = read_colmap_model("dense/sparse_txt")  # doctest: +SKIP
    """
    sparse_dir = Path(sparse_dir)
    files = {}
    for name in ("cameras", "images", "points3D"):
        path = sparse_dir / f"{name}.txt"
        if not path.is_file():
            hint = ""
            if (sparse_dir / f"{name}.bin").is_file():
                hint = " (only the binary model exists: run `colmap model_converter --output_type TXT`)"
            raise FileNotFoundError(f"{path} does not exist{hint}")
        files[name] = path
    return ColmapModel(
        read_cameras_text(files["cameras"]),
        read_images_text(files["images"]),
        read_points3d_text(files["points3D"]),
    )


def colmap_intrinsics(
    camera: ColmapCamera, *, ignore_distortion: bool = False, pixel_offset: float = 0.5
) -> np.ndarray:
    """``K (3, 3)`` of a COLMAP camera in the library's pixel convention.

    Args:
        camera: a pinhole or radial camera.
        ignore_distortion: accept non-zero distortion coefficients (with a warning) and drop them.
            Otherwise they raise, since depth maps of distorted images do not fit a pinhole model.
        pixel_offset: subtracted from the principal point (COLMAP pixel centres are at +0.5).

    Raises:
        ValueError: non-zero distortion without ``ignore_distortion``.

    Example:
        >>> cam = ColmapCamera(1, "SIMPLE_RADIAL", 64, 48, np.array([50.0, 32.0, 24.0, 0.0]))
        >>> colmap_intrinsics(cam)[:2, 2].tolist()
        [31.5, 23.5]
    """
    params = np.asarray(camera.params, dtype=np.float64)
    if camera.model not in _MODELS:
        raise ValueError(f"camera {camera.camera_id}: unsupported model {camera.model!r}; {_UNDISTORT_HINT}")
    distortion = params[list(_MODELS[camera.model][1])]
    if np.any(distortion != 0):
        message = (
            f"camera {camera.camera_id} ({camera.model}) has non-zero distortion {distortion.tolist()}; "
            f"{_UNDISTORT_HINT}"
        )
        if not ignore_distortion:
            raise ValueError(message + ", or pass ignore_distortion=True to drop it")
        logger.warning("%s; ignoring it because ignore_distortion=True", message)
    if camera.model in ("PINHOLE", "OPENCV"):
        fx, fy, cx, cy = params[:4]
    else:
        fx, cx, cy = params[:3]
        fy = fx
    return np.array([[fx, 0.0, cx - pixel_offset], [0.0, fy, cy - pixel_offset], [0.0, 0.0, 1.0]])


def _gaussian_weight(theta: np.ndarray, theta0: float, sigma_low: float, sigma_high: float) -> np.ndarray:
    sigma = np.where(theta <= theta0, sigma_low, sigma_high)
    return np.exp(-((theta - theta0) ** 2) / (2.0 * sigma**2))


def view_selection_scores(
    centres: np.ndarray,
    points: np.ndarray,
    visibility: np.ndarray,
    theta0: float = 5.0,
    sigma_low: float = 1.0,
    sigma_high: float = 10.0,
    chunk: int = 4096,
) -> np.ndarray:
    """MVSNet's pairwise view-selection score from shared sparse points.

    ``score(i, j) = Σ_p G(θ_ij(p))`` over the points ``p`` seen by both views, where ``θ_ij(p)`` is the
    angle (degrees) between the rays from ``p`` to the two camera centres and
    ``G(θ) = exp(−(θ − θ0)² / (2σ²))`` with ``σ = sigma_low`` for ``θ ≤ θ0`` and ``sigma_high`` above.

    Args:
        centres: camera centres ``(V, 3)``.
        points: sparse points ``(P, 3)``.
        visibility: ``(V, P)`` bool, whether view ``v`` observes point ``p``.
        theta0, sigma_low, sigma_high: the Gaussian's peak and widths in degrees.
        chunk: points processed at once (bounds the memory to ``chunk × V``).

    Returns:
        ``(V, V)`` float64, symmetric, zero on the diagonal.

    Example:
        >>> C = np.array([[0.0, 0, 0], [np.tan(np.radians(5.0)), 0, 0]])
        >>> round(float(view_selection_scores(C, np.array([[0.0, 0, 1]]), np.ones((2, 1), bool))[0, 1]), 4)
        1.0
    """
    centres = np.asarray(centres, dtype=np.float64)
    points = np.asarray(points, dtype=np.float64)
    visibility = np.asarray(visibility, dtype=bool)
    num_views = centres.shape[0]
    if visibility.shape != (num_views, points.shape[0]):
        raise ValueError(f"`visibility` must have shape (V, P)={(num_views, points.shape[0])}, got {visibility.shape}")
    scores = np.zeros((num_views, num_views))
    for ref in range(num_views):
        seen = np.flatnonzero(visibility[ref])
        for start in range(0, seen.size, chunk):
            index = seen[start : start + chunk]
            rays = centres[None, :, :] - points[index, None, :]  # (n, V, 3)
            rays /= np.maximum(np.linalg.norm(rays, axis=-1, keepdims=True), 1e-12)
            cosines = np.einsum("nvc,nc->nv", rays, rays[:, ref])
            theta = np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0)))
            weight = _gaussian_weight(theta, theta0, sigma_low, sigma_high) * visibility[:, index].T
            scores[ref] += weight.sum(axis=0)
        scores[ref, ref] = 0.0
    return scores


def _depth_range(depths: np.ndarray, percentiles: Tuple[float, float], margin: float, name: str) -> Tuple[float, float]:
    """Robust ``[lo, hi]`` of the positive ``depths``, widened by ``margin × (hi − lo)`` on each side."""
    depths = depths[depths > 0]
    if depths.size == 0:
        raise ValueError(f"image {name!r}: no sparse point lies in front of the camera; cannot set a depth range")
    lo, hi = np.percentile(depths, percentiles)
    width = max(hi - lo, 1e-2 * hi)
    return max(lo - margin * width, 0.5 * lo), hi + margin * width


def _check_image_size(source: Path, camera: ColmapCamera) -> None:
    image_module = _pillow()
    source = existing_file(source)
    try:
        with image_module.open(source) as image:
            size = image.size
    except (OSError, SyntaxError) as error:
        raise ValueError(f"{source}: not a readable image ({error})") from error
    if size != (camera.width, camera.height):
        raise ValueError(
            f"{source} is {size[0]}x{size[1]} but camera {camera.camera_id} is "
            f"{camera.width}x{camera.height}; use the images that belong to this model "
            "(e.g. the undistorted images written by `colmap image_undistorter`)"
        )


def _copy_image(source: Path, target_stem: Path) -> None:
    target_stem.parent.mkdir(parents=True, exist_ok=True)
    suffix = source.suffix.lower()
    if suffix in (".jpg", ".jpeg", ".png"):
        shutil.copyfile(source, target_stem.with_suffix(".png" if suffix == ".png" else ".jpg"))
    else:
        write_image(target_stem.with_suffix(".png"), read_image(source))


def import_colmap(
    sparse_dir: PathLike,
    image_dir: PathLike,
    out_root: PathLike,
    scan: str = "scan1",
    num_src: int = 10,
    depth_percentiles: Tuple[float, float] = (1.0, 99.0),
    margin: float = 0.1,
    num_depth: int = 192,
    overwrite: bool = False,
    *,
    ignore_distortion: bool = False,
    pixel_offset: float = 0.5,
    theta0: float = 5.0,
    sigma_low: float = 1.0,
    sigma_high: float = 10.0,
) -> Path:
    """Convert a COLMAP TEXT model and its images into the evaluation layout ``{out_root}/{scan}``.

    Views are numbered ``0..V−1`` in the order of the image names; ``image_names.txt`` records the
    original name of each view. Per view:

    - cam: the COLMAP pose and intrinsics (:func:`colmap_intrinsics`) at the image resolution; the
      depth range is the ``depth_percentiles`` of the camera-z of the sparse points the view
      observes, widened by ``margin × (hi − lo)`` on each side (never below half the low percentile),
      written as ``depth_min interval num_depth depth_max`` with
      ``interval = (depth_max − depth_min) / (num_depth − 1)``;
    - pair: the ``num_src`` views with the highest :func:`view_selection_scores` (only views sharing
      points);
    - image: JPEG/PNG files are copied byte for byte, other formats converted to PNG.

    Args:
        sparse_dir: folder with ``cameras.txt``, ``images.txt`` and ``points3D.txt``.
        image_dir: folder the image names in ``images.txt`` are relative to.
        out_root: the dataset root to write into.
        scan: the scene folder name.
        num_src: source views per reference.
        depth_percentiles: the robust low/high percentiles of the sparse depths.
        margin: the range widening, as a fraction of ``hi − lo``.
        num_depth: ``depth_num`` written to the cams.
        overwrite: replace an existing scene.
        ignore_distortion: see :func:`colmap_intrinsics`.
        pixel_offset: see :func:`colmap_intrinsics`.
        theta0, sigma_low, sigma_high: see :func:`view_selection_scores`.

    Returns:
        The scene folder.

    Raises:
        FileNotFoundError: a missing model file or image (naming the path).
        ValueError: malformed model files, unknown/distorted camera models, image sizes that do not
            match their camera, or a view without sparse points in front of it.

    Example:
        >>> import_colmap("dense/sparse_txt", "dense/images", "mvs_data", scan="garden")  # doctest: +SKIP
    """
    if isinstance(num_depth, bool) or not isinstance(num_depth, int) or num_depth < 2:
        raise ValueError(f"`num_depth` must be an integer >= 2, got {num_depth!r}")
    if isinstance(num_src, bool) or not isinstance(num_src, int) or num_src < 0:
        raise ValueError(f"`num_src` must be an integer >= 0, got {num_src!r}")
    lo_pct, hi_pct = depth_percentiles
    if not 0 <= lo_pct <= hi_pct <= 100:
        raise ValueError(f"`depth_percentiles` must satisfy 0 <= low <= high <= 100, got {depth_percentiles!r}")
    if margin < 0:
        raise ValueError(f"`margin` must be >= 0, got {margin!r}")
    model = read_colmap_model(sparse_dir)
    image_dir = Path(image_dir)
    if not image_dir.is_dir():
        raise FileNotFoundError(f"{image_dir} is not a folder of images")
    images = sorted(model.images.values(), key=lambda im: im.name)
    if not images:
        raise ValueError(f"{Path(sparse_dir) / 'images.txt'} lists no images")
    cameras, intrinsics, extrinsics = [], [], []
    for image in images:
        if image.camera_id not in model.cameras:
            raise ValueError(f"image {image.name!r} uses camera {image.camera_id}, which cameras.txt does not define")
        cameras.append(model.cameras[image.camera_id])
        intrinsics.append(
            colmap_intrinsics(cameras[-1], ignore_distortion=ignore_distortion, pixel_offset=pixel_offset)
        )
        extrinsics.append(image.extrinsic())
    point_ids = sorted(model.points3d)
    column = {pid: i for i, pid in enumerate(point_ids)}
    xyz = np.array([model.points3d[pid].xyz for pid in point_ids]).reshape(-1, 3)
    visibility = np.zeros((len(images), len(point_ids)), dtype=bool)
    for view, image in enumerate(images):
        cols = [column[pid] for pid in image.point3d_ids.tolist() if pid in column]
        visibility[view, cols] = True

    extrinsics_arr = np.stack(extrinsics)
    centres = -np.einsum("vji,vj->vi", extrinsics_arr[:, :3, :3], extrinsics_arr[:, :3, 3])
    scores = view_selection_scores(centres, xyz, visibility, theta0, sigma_low, sigma_high)
    pairs = []
    for view in range(len(images)):
        order = [int(j) for j in np.argsort(-scores[view], kind="stable") if j != view and scores[view, j] > 0]
        if not order:
            logger.warning("image %r shares no sparse points with any other view", images[view].name)
        pairs.append(ViewPair(view, [(j, float(scores[view, j])) for j in order[:num_src]]))

    cams = []
    for view, image in enumerate(images):
        depths = xyz[visibility[view]] @ extrinsics[view][2, :3] + extrinsics[view][2, 3]
        d_min, d_max = _depth_range(depths, (lo_pct, hi_pct), margin, image.name)
        interval = (d_max - d_min) / (num_depth - 1)
        cams.append(CamFile(extrinsics[view], intrinsics[view], d_min, interval, num_depth, d_max))
        _check_image_size(image_dir / image.name, cameras[view])

    scan_dir = prepare_scan_dir(out_root, scan, overwrite)
    write_pair(scan_dir / "pair.txt", pairs)
    for view, image in enumerate(images):
        write_cam(scan_dir / "cams" / f"{view:08d}_cam.txt", cams[view])
        _copy_image(image_dir / image.name, scan_dir / "images" / f"{view:08d}")
    (scan_dir / "image_names.txt").write_text(
        "".join(f"{v:08d} {im.name}\n" for v, im in enumerate(images)), encoding="utf-8"
    )
    logger.info("imported %d COLMAP images into %s", len(images), scan_dir)
    return scan_dir
