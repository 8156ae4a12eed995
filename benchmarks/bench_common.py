"""What the in-process benchmarks share: CPU seconds and a bench workspace loaded and checked as
the pipeline does before visibility."""

from __future__ import annotations

import resource
from pathlib import Path

import numpy as np


def cpu_seconds() -> float:
    """User + system CPU seconds of this process (all its threads)."""
    u = resource.getrusage(resource.RUSAGE_SELF)
    return u.ru_utime + u.ru_stime


def checked_mesh(ws: Path):
    """(scene, vertices (V, 3) float64, faces (F, 3) int64 kept by the mesh check, their areas
    (F,) and unit normals (F, 3)) of a bench workspace (COLMAP layout, meshed-poisson.ply)."""
    from frontex_sfm.mesh.clean import check_mesh
    from frontex_sfm.pipeline import load_scene

    scene = load_scene(mesh=ws / "meshed-poisson.ply", colmap=ws / "sparse" / "0", images=ws / "images")
    vertices = np.asarray(scene.vertices, dtype=np.float64)
    check = check_mesh(vertices, scene.faces, "mesh")
    kept = np.flatnonzero(check.keep)
    faces = np.asarray(scene.faces, dtype=np.int64)[kept]
    return scene, vertices, faces, check.areas[kept], check.normals[kept]
