"""File formats and folder layouts of the MVSNet/CasMVSNet ecosystem.

- :mod:`~mvsblocks.data.io.pfm`: PFM depth maps (both byte orders, bottom-up rows).
- :mod:`~mvsblocks.data.io.cams`: ``cam.txt`` (extrinsic, intrinsic, depth range).
- :mod:`~mvsblocks.data.io.pair`: ``pair.txt`` view selection.
- :mod:`~mvsblocks.data.io.images`: PNG/JPEG images and masks (Pillow).
- :mod:`~mvsblocks.data.io.layout`: the DTU-training and evaluation folder layouts, and a writer.
- :mod:`~mvsblocks.data.io.colmap_model`: COLMAP sparse-model types, quaternions and intrinsics.
- :mod:`~mvsblocks.data.io.colmap_text`: readers for the COLMAP TEXT model files.
- :mod:`~mvsblocks.data.io.colmap`: the COLMAP importer into the evaluation layout.
"""

from mvsblocks.data.io.cams import CamFile, read_cam, write_cam
from mvsblocks.data.io.colmap import import_colmap, view_selection_scores
from mvsblocks.data.io.colmap_model import (
    ColmapCamera,
    ColmapImage,
    ColmapModel,
    ColmapPoint3D,
    colmap_intrinsics,
    qvec_to_rotmat,
)
from mvsblocks.data.io.colmap_text import read_cameras_text, read_colmap_model, read_images_text, read_points3d_text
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
from mvsblocks.data.io.pfm import read_pfm, write_pfm

__all__ = [
    "CamFile",
    "ColmapCamera",
    "ColmapImage",
    "ColmapModel",
    "ColmapPoint3D",
    "ViewFiles",
    "ViewPair",
    "camera_angle_pairs",
    "colmap_intrinsics",
    "dtu_pair_file",
    "dtu_view_files",
    "eval_pair_file",
    "eval_view_files",
    "import_colmap",
    "qvec_to_rotmat",
    "read_cam",
    "read_cameras_text",
    "read_colmap_model",
    "read_image",
    "read_image_size",
    "read_images_text",
    "read_mask",
    "read_pair",
    "read_pfm",
    "read_points3d_text",
    "view_selection_scores",
    "write_cam",
    "write_eval_layout",
    "write_image",
    "write_mask",
    "write_pair",
    "write_pfm",
]
