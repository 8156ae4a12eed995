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

from __future__ import annotations

import importlib

# Names -> submodule, imported on first use (PEP 562): the report imports .render and .metrics,
# and must not pay for .scenes (trimesh, scipy.spatial/optimize: ~0.3 s) on every run.
_NAMES = {
    "metrics": ("psnr", "sharpness", "ssim"),
    "perturb": ("carried_truth", "displace_along_normals", "perturb_views", "pixel_footprint",
                "reprojection_shift", "seam_misregistration", "subdivide_scene"),
    "render": ("DEFAULT_BACKGROUND", "MeshCaster", "Photometric", "RayHits", "bilinear", "camera_rays",
               "cast_pixels", "empty_pixel_hits", "pixel_samples", "rescaled_view", "render_photo",
               "render_photos", "render_projective", "render_textured", "render_truth"),
    "scenes": ("SyntheticScene", "benchmark_scene", "relief_scene", "building_scene", "curved_scene",
               "demo_scene", "look_at", "occlusion_scene", "telephoto_scene"),
    "texture_fields": ("FaceFrames", "FacadeTexture", "SolidTexture", "TextureField", "bake_atlas"),
    "workspace": ("undistort_photo", "write_colmap_workspace", "write_scene_mesh"),
}
_MODULE_OF = {name: module for module, names in _NAMES.items() for name in names}


def __getattr__(name: str):
    if name in _NAMES:  # a submodule itself (frontex_sfm.synthetic.scenes)
        return importlib.import_module(f".{name}", __name__)
    module = _MODULE_OF.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # once
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_MODULE_OF) | set(_NAMES))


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
