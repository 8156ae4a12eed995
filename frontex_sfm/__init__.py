"""frontex_sfm: front-texture maps for 3D meshes from calibrated photos.

Python API (each is the same function the CLI and the batch runner call):

* ``calibrate(correspondences, ...)``: cameras from hand-entered 2D-3D control points.
* ``texture(scene, options)``: a TexturedMesh, ``.save(path)`` picks the format by suffix.
* ``check(colmap, control, ...)``: COLMAP cameras checked against control points.
"""

from __future__ import annotations

__version__ = "0.1.0"

_API = {
    "calibrate": ("frontex_sfm.calibration", "calibrate"),
    "texture": ("frontex_sfm.pipeline", "texture"),
    "load_scene": ("frontex_sfm.pipeline", "load_scene"),
    "check": ("frontex_sfm.check", "check"),
    "run_batch": ("frontex_sfm.batch", "run_batch"),
    "TexturedMesh": ("frontex_sfm.textured_mesh", "TexturedMesh"),
    "View": ("frontex_sfm.cameras.view", "View"),
}


def __getattr__(name: str):
    # Lazy so that `import frontex_sfm` stays cheap and the CLI starts fast.
    if name in _API:
        import importlib

        module, attr = _API[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'frontex_sfm' has no attribute {name!r}")


__all__ = list(_API)
