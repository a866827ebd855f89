"""Analytic synthetic MVS scenes: world-space textures, exact ray casting, rigs, samples and a Dataset.

Everything here is exact by construction (analytic ray/primitive intersections), so it serves as an
oracle for the geometry, cost and model code: depth is the exact camera z of the closest hit at every
integer pixel centre, at every pyramid stage. :func:`write_synthetic_scenes` exports scenes in the
CasMVSNet evaluation layout.
"""

from mvsblocks.synthetic.capture_rigs import RIG_KINDS, capture_rig
from mvsblocks.synthetic.cluttered import RealisticScene, cluttered_scene
from mvsblocks.synthetic.dataset import SyntheticMVSDataset, item_seed, sample_to_casmvsnet
from mvsblocks.synthetic.export import write_synthetic_scenes
from mvsblocks.synthetic.patterns import (
    FAMILIES,
    PHOTOS,
    TEXTURE_SOURCES,
    dead_leaves,
    gradient_pattern,
    photo_raster,
    stripe_pattern,
    text_pattern,
    texture_raster,
)
from mvsblocks.synthetic.photometric import CameraEffects, apply_camera_effects, random_camera_effects
from mvsblocks.synthetic.primitives import Box, Plane, Primitive, Sphere
from mvsblocks.synthetic.raster import RasterTexture, mip_pyramid, texel_for_footprint
from mvsblocks.synthetic.raycast import camera_rays
from mvsblocks.synthetic.realism import CONDITIONS, SCENE_PRESETS, Realism, RealismMix, condition
from mvsblocks.synthetic.realistic import (
    PLANE_COUNTS,
    RealisticMVSDataset,
    make_realistic_sample,
    realistic_shape,
)
from mvsblocks.synthetic.render import (
    DEFAULT_WAVELENGTH_PX,
    cast_views,
    render_depth,
    render_plane_views,
    render_scene,
)
from mvsblocks.synthetic.rigs import dtu_like_rig, horizontal_rig, look_at, pinhole_intrinsics
from mvsblocks.synthetic.sample import (
    STAGE_SCALES,
    SyntheticSample,
    covering_depth_values,
    make_sample,
)
from mvsblocks.synthetic.scene import Difficulty, Scene, random_rotation, random_scene
from mvsblocks.synthetic.shading import Lighting, Material, ShadowBand, shade_view, shadow_factor
from mvsblocks.synthetic.textures import ConstantTexture, ProceduralTexture, Texture, make_texture

__all__ = [
    "CONDITIONS",
    "DEFAULT_WAVELENGTH_PX",
    "FAMILIES",
    "PHOTOS",
    "PLANE_COUNTS",
    "RIG_KINDS",
    "SCENE_PRESETS",
    "STAGE_SCALES",
    "TEXTURE_SOURCES",
    "Box",
    "CameraEffects",
    "ConstantTexture",
    "Difficulty",
    "Lighting",
    "Material",
    "Plane",
    "Primitive",
    "ProceduralTexture",
    "RasterTexture",
    "Realism",
    "RealismMix",
    "RealisticMVSDataset",
    "RealisticScene",
    "Scene",
    "ShadowBand",
    "Sphere",
    "SyntheticMVSDataset",
    "SyntheticSample",
    "Texture",
    "apply_camera_effects",
    "camera_rays",
    "capture_rig",
    "cast_views",
    "cluttered_scene",
    "condition",
    "covering_depth_values",
    "dead_leaves",
    "dtu_like_rig",
    "gradient_pattern",
    "horizontal_rig",
    "item_seed",
    "look_at",
    "make_realistic_sample",
    "make_sample",
    "make_texture",
    "mip_pyramid",
    "photo_raster",
    "pinhole_intrinsics",
    "random_camera_effects",
    "random_rotation",
    "random_scene",
    "realistic_shape",
    "render_depth",
    "render_plane_views",
    "render_scene",
    "sample_to_casmvsnet",
    "shade_view",
    "shadow_factor",
    "stripe_pattern",
    "texel_for_footprint",
    "text_pattern",
    "texture_raster",
    "write_synthetic_scenes",
]
