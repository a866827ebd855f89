"""File formats and folder layouts of the MVSNet/CasMVSNet ecosystem.

- :mod:`~mvsblocks.data.io.errors`: :class:`DataFormatError`, the one error of every reader.
- :mod:`~mvsblocks.data.io.paths`: every path read from a file or given as a name stays in its root.
- :mod:`~mvsblocks.data.io.atomic`: writes that never leave a half-written output.
- :mod:`~mvsblocks.data.io.pfm`: PFM depth maps (both byte orders, bottom-up rows).
- :mod:`~mvsblocks.data.io.cams`: ``cam.txt`` (extrinsic, intrinsic, depth range).
- :mod:`~mvsblocks.data.io.pair`: ``pair.txt`` view selection.
- :mod:`~mvsblocks.data.io.images`: PNG/JPEG images and masks (Pillow).
- :mod:`~mvsblocks.data.io.layout`: the DTU-training and evaluation folder layouts, and a writer.
- :mod:`~mvsblocks.data.io.colmap_model`: COLMAP sparse-model types, quaternions and intrinsics.
- :mod:`~mvsblocks.data.io.colmap_text`: readers for the COLMAP TEXT model files.
- :mod:`~mvsblocks.data.io.colmap_write`: a writer of COLMAP TEXT models, and models from the library's cameras.
- :mod:`~mvsblocks.data.io.view_selection`: default source-view selection (camera angles, MVSNet score).
- :mod:`~mvsblocks.data.io.colmap`: the COLMAP importer into the evaluation layout.
- :mod:`~mvsblocks.data.io.colmap_binary`: readers for the COLMAP BINARY model files.
- :mod:`~mvsblocks.data.io.undistort`: undistorting COLMAP cameras and images (kornia).
"""

from mvsblocks.data.io.atomic import atomic_file, atomic_write_text, staged_dir
from mvsblocks.data.io.cams import CamFile, read_cam, write_cam
from mvsblocks.data.io.colmap import import_colmap, view_selection_scores
from mvsblocks.data.io.colmap_binary import (
    read_colmap_model_binary,
    read_images_binary,
    read_sparse_model,
)
from mvsblocks.data.io.colmap_model import (
    ColmapCamera,
    ColmapImage,
    ColmapModel,
    ColmapPoint3D,
    colmap_intrinsics,
    qvec_to_rotmat,
)
from mvsblocks.data.io.colmap_text import read_cameras_text, read_colmap_model, read_images_text, read_points3d_text
from mvsblocks.data.io.colmap_write import (
    COLMAP_TEXT_FILES,
    colmap_model_from_cameras,
    rotmat_to_qvec,
    write_colmap_text,
)
from mvsblocks.data.io.errors import DataFormatError
from mvsblocks.data.io.images import read_image, read_image_size, read_mask, write_image, write_mask
from mvsblocks.data.io.layout import (
    ViewFiles,
    camera_angle_pairs,
    dtu_pair_file,
    dtu_view_files,
    eval_pair_file,
    eval_view_files,
    write_eval_layout,
)
from mvsblocks.data.io.pair import ViewPair, read_pair, write_pair
from mvsblocks.data.io.paths import check_name, confined_path
from mvsblocks.data.io.pfm import read_pfm, write_pfm

__all__ = [
    "COLMAP_TEXT_FILES",
    "CamFile",
    "ColmapCamera",
    "ColmapImage",
    "ColmapModel",
    "ColmapPoint3D",
    "DataFormatError",
    "ViewFiles",
    "ViewPair",
    "atomic_file",
    "atomic_write_text",
    "camera_angle_pairs",
    "check_name",
    "colmap_intrinsics",
    "colmap_model_from_cameras",
    "confined_path",
    "dtu_pair_file",
    "dtu_view_files",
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
]
