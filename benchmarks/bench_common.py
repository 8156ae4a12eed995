"""What the in-process benchmarks share: CPU seconds, a bench workspace loaded and checked as
the pipeline does before visibility, its depth maps and view candidates, and a pickled cache of
a stage's inputs."""

from __future__ import annotations

import pickle
import resource
from pathlib import Path
from typing import Callable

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


def front_state(ws: Path, threads: int | None) -> dict:
    """What texture() has before the seam steps, with default options: ``views``,
    ``depth_maps``, ``vertices``, ``faces``, ``areas``, ``normals``, ``candidates``."""
    from frontex_sfm.config.options import TextureOptions
    from frontex_sfm.texturing.view_selection import select_views
    from frontex_sfm.texturing.visibility import render_depth_maps

    scene, vertices, faces, areas, normals = checked_mesh(ws)
    options = TextureOptions()
    views = scene.views
    maps = render_depth_maps(vertices, faces, views, options.visibility_resolution, threads=threads)
    candidates = select_views(views, maps, vertices, faces, normals, areas, score=options.score,
                              min_angle_cos=options.min_angle_cos, depth_tolerance=options.depth_tolerance,
                              threads=threads)
    return dict(views=views, depth_maps=maps, vertices=vertices, faces=faces, areas=areas, normals=normals,
                candidates=candidates)


def cached(path: Path, make: Callable[[], dict]) -> dict:
    """``make()``'s result, pickled at ``path`` on the first call (written to a temporary file,
    then renamed, so an interrupted run leaves no half-written cache) and read back after."""
    if path.is_file():
        with open(path, "rb") as fh:
            return pickle.load(fh)
    state = make()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    with open(tmp, "wb") as fh:
        pickle.dump(state, fh, protocol=pickle.HIGHEST_PROTOCOL)
    tmp.rename(path)
    return state
