"""Synthetic ground truth: scenes with a known true texture, photos rendered from them by ray
casting, renderers to evaluate textured results from new viewpoints, and quality metrics.

Used by the tests, the benchmarks and ``frontex demo``. Modules:

* :mod:`.texture_fields` - procedural true textures (facade in per-face front frames; solid),
  and :func:`bake_atlas` (the truth baked into an ideal atlas).
* :mod:`.scenes` - scene builders returning :class:`SyntheticScene`.
* :mod:`.render` - ray-cast photos (:func:`render_photo`), truth, textured-mesh and
  projective-baseline renders.
* :mod:`.metrics` - PSNR, SSIM, sharpness.
* :mod:`.workspace` - write a scene as a COLMAP workspace.
* :mod:`.perturb` - mesh and pose errors of a real reconstruction, and their ground truth.
"""

from .metrics import psnr, sharpness, ssim
from .perturb import (
    carried_truth,
    displace_along_normals,
    perturb_views,
    pixel_footprint,
    reprojection_shift,
    seam_misregistration,
    subdivide_scene,
)
from .render import (
    DEFAULT_BACKGROUND,
    MeshCaster,
    Photometric,
    RayHits,
    bilinear,
    camera_rays,
    cast_pixels,
    empty_pixel_hits,
    pixel_samples,
    rescaled_view,
    render_photo,
    render_photos,
    render_projective,
    render_textured,
    render_truth,
)
from .scenes import (
    SyntheticScene,
    benchmark_scene,
    relief_scene,
    building_scene,
    curved_scene,
    demo_scene,
    look_at,
    occlusion_scene,
    telephoto_scene,
)
from .texture_fields import FaceFrames, FacadeTexture, SolidTexture, TextureField, bake_atlas
from .workspace import undistort_photo, write_colmap_workspace, write_scene_mesh

__all__ = [
    "DEFAULT_BACKGROUND", "FaceFrames", "FacadeTexture", "MeshCaster", "Photometric", "RayHits",
    "SolidTexture", "SyntheticScene", "TextureField", "bake_atlas", "benchmark_scene", "bilinear",
    "building_scene", "camera_rays", "carried_truth", "cast_pixels", "curved_scene", "demo_scene",
    "displace_along_normals", "empty_pixel_hits", "look_at", "occlusion_scene", "relief_scene",
    "perturb_views", "pixel_footprint", "pixel_samples", "psnr", "reprojection_shift", "seam_misregistration",
    "subdivide_scene", "render_photo", "render_photos", "render_projective", "render_textured",
    "render_truth", "rescaled_view", "sharpness", "ssim", "telephoto_scene", "undistort_photo",
    "write_colmap_workspace",
    "write_scene_mesh",
]
