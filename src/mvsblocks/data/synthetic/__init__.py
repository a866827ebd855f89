"""Analytic synthetic MVS scenes: world-space textures, exact ray casting, rigs, samples and a Dataset.

Everything here is exact by construction (analytic ray/primitive intersections), so it serves as an
oracle for the geometry, cost and model code: depth is the exact camera z of the closest hit at every
integer pixel centre, at every pyramid stage. :func:`write_synthetic_scenes` exports scenes in the
CasMVSNet evaluation layout.
"""

from mvsblocks.data.synthetic.dataset import SyntheticMVSDataset, item_seed, sample_to_casmvsnet
from mvsblocks.data.synthetic.export import write_synthetic_scenes
from mvsblocks.data.synthetic.primitives import Box, Plane, Primitive, Sphere
from mvsblocks.data.synthetic.raycast import Hits, RayBundle, camera_rays, closest_hit
from mvsblocks.data.synthetic.render import (
    DEFAULT_WAVELENGTH_PX,
    RenderedViews,
    render_depth,
    render_plane_views,
    render_scene,
)
from mvsblocks.data.synthetic.rigs import dtu_like_rig, horizontal_rig, look_at, pinhole_intrinsics
from mvsblocks.data.synthetic.sample import (
    STAGE_SCALES,
    SyntheticSample,
    covering_depth_values,
    make_depth_values,  # deprecated alias of covering_depth_values
    make_sample,
)
from mvsblocks.data.synthetic.scene import Difficulty, Scene, random_rotation, random_scene
from mvsblocks.data.synthetic.textures import ConstantTexture, ProceduralTexture, Texture, make_texture

__all__ = [
    "DEFAULT_WAVELENGTH_PX",
    "STAGE_SCALES",
    "Box",
    "ConstantTexture",
    "Difficulty",
    "Hits",
    "Plane",
    "Primitive",
    "ProceduralTexture",
    "RayBundle",
    "RenderedViews",
    "Scene",
    "Sphere",
    "SyntheticMVSDataset",
    "SyntheticSample",
    "Texture",
    "camera_rays",
    "closest_hit",
    "covering_depth_values",
    "dtu_like_rig",
    "horizontal_rig",
    "item_seed",
    "look_at",
    "make_depth_values",  # deprecated alias of covering_depth_values
    "make_sample",
    "make_texture",
    "pinhole_intrinsics",
    "random_rotation",
    "random_scene",
    "render_depth",
    "render_plane_views",
    "render_scene",
    "sample_to_casmvsnet",
    "write_synthetic_scenes",
]
