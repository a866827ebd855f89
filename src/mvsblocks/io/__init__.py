"""File formats and folder layouts of the MVSNet/CasMVSNet ecosystem.

- :mod:`~mvsblocks.io.errors`: :class:`DataFormatError`, the one error of every reader.
- :mod:`~mvsblocks.io.paths`: every path read from a file or given as a name stays in its root.
- :mod:`~mvsblocks.io.atomic`: writes that never leave a half-written output.
- :mod:`~mvsblocks.io.pfm`: PFM depth maps (both byte orders, bottom-up rows).
- :mod:`~mvsblocks.io.cams`: ``cam.txt`` (extrinsic, intrinsic, depth range).
- :mod:`~mvsblocks.io.pair`: ``pair.txt`` view selection.
- :mod:`~mvsblocks.io.images`: PNG/JPEG images and masks (Pillow).
- :mod:`~mvsblocks.io.layout`: the DTU-training and evaluation folder layouts, and a writer.
- :mod:`~mvsblocks.io.colmap_model`: COLMAP sparse-model types, quaternions and intrinsics.
- :mod:`~mvsblocks.io.colmap_text`: readers for the COLMAP TEXT model files.
- :mod:`~mvsblocks.io.colmap_write`: a writer of COLMAP TEXT models, and models from the library's cameras.
- :mod:`~mvsblocks.io.view_selection`: default source-view selection (camera angles, MVSNet score).
- :mod:`~mvsblocks.io.colmap`: the COLMAP importer into the evaluation layout.
- :mod:`~mvsblocks.io.colmap_binary`: readers for the COLMAP BINARY model files.
- :mod:`~mvsblocks.io.undistort`: undistorting COLMAP cameras and images (kornia).
- :mod:`~mvsblocks.io.ply`: binary PLY point clouds (:class:`PointCloud`), an atomic writer and a strict reader.
- :mod:`~mvsblocks.io.checksum`: SHA-256 checksums stored inside checkpoint payloads.
"""

from mvsblocks.io.atomic import atomic_file, atomic_write_text, staged_dir
from mvsblocks.io.cams import CamFile, read_cam, write_cam
from mvsblocks.io.colmap import import_colmap, view_selection_scores
from mvsblocks.io.colmap_binary import (
    read_colmap_model_binary,
    read_images_binary,
    read_sparse_model,
)
from mvsblocks.io.colmap_model import (
    ColmapCamera,
    ColmapImage,
    ColmapModel,
    ColmapPoint3D,
    colmap_intrinsics,
    qvec_to_rotmat,
)
from mvsblocks.io.colmap_text import read_cameras_text, read_colmap_model, read_images_text, read_points3d_text
from mvsblocks.io.colmap_write import (
    COLMAP_TEXT_FILES,
    colmap_model_from_cameras,
    rotmat_to_qvec,
    write_colmap_text,
)
from mvsblocks.io.errors import DataFormatError
from mvsblocks.io.images import read_image, read_image_size, read_mask, write_image, write_mask
from mvsblocks.io.layout import (
    ViewFiles,
    camera_angle_pairs,
    dtu_pair_file,
    dtu_view_files,
    eval_pair_file,
    eval_view_files,
    write_eval_layout,
)
from mvsblocks.io.pair import ViewPair, read_pair, write_pair
from mvsblocks.io.paths import check_name, confined_path
from mvsblocks.io.pfm import read_pfm, write_pfm
from mvsblocks.io.ply import PLY_TYPES, PointCloud, check_cloud, empty_cloud, read_ply, write_ply

__all__ = [
    "COLMAP_TEXT_FILES",
    "PLY_TYPES",
    "CamFile",
    "ColmapCamera",
    "ColmapImage",
    "ColmapModel",
    "ColmapPoint3D",
    "DataFormatError",
    "PointCloud",
    "ViewFiles",
    "ViewPair",
    "atomic_file",
    "atomic_write_text",
    "camera_angle_pairs",
    "check_cloud",
    "check_name",
    "colmap_intrinsics",
    "colmap_model_from_cameras",
    "confined_path",
    "dtu_pair_file",
    "dtu_view_files",
    "empty_cloud",
    "eval_pair_file",
    "eval_view_files",
    "import_colmap",
    "qvec_to_rotmat",
    "read_cam",
    "read_cameras_text",
    "read_colmap_model",
    "read_colmap_model_binary",
    "read_image",
    "read_image_size",
    "read_images_binary",
    "read_images_text",
    "read_mask",
    "read_pair",
    "read_pfm",
    "read_ply",
    "read_points3d_text",
    "read_sparse_model",
    "rotmat_to_qvec",
    "staged_dir",
    "view_selection_scores",
    "write_cam",
    "write_colmap_text",
    "write_eval_layout",
    "write_image",
    "write_mask",
    "write_pair",
    "write_pfm",
    "write_ply",
]
