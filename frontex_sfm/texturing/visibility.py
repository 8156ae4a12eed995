"""Visibility: which points of the mesh each photo really sees.

For every photo a depth map is ray cast (Embree, through trimesh + embreex) at a reduced
resolution, through the full COLMAP camera model (lens distortion included). A 3D point is seen
by the photo when it projects inside the image, lies in front of the camera, and nothing in the
depth map's 3x3 neighbourhood of its pixel is nearer than ``(1 - depth_tolerance)`` times its
depth. The 3x3 minimum keeps points just behind an occluder's silhouette from counting as seen
(their photo pixels mix in the occluder). Depth is the camera-frame z (not the ray length).
Points are tested one by one (texels, face samples), so half a facade hidden behind a pillar is
hidden while its other half is not.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..cameras.view import View, cam_to_img, world_to_cam

from embreex import rtcore_scene
from embreex.mesh_construction import TriangleMesh


class RayCaster:
    """First-hit ray casting against the mesh with Embree (embreex, the engine behind trimesh's
    RayMeshIntersector, called directly: trimesh's wrapper copies and rescales every batch,
    which costs more than the casting itself).

    The mesh is shifted to its centroid first: Embree works in float32, and survey
    coordinates (1e5-1e6 units) would otherwise lose the precision occlusion needs. Hit
    distances are recomputed in float64 on the hit triangle.

    Args:
        vertices: (V, 3) float64, scene frame.
        faces: (F, 3) int, all faces of the mesh (every face occludes).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray):
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        self.offset = vertices.mean(axis=0)
        local = vertices - self.offset
        self._scene = rtcore_scene.EmbreeScene()
        TriangleMesh(scene=self._scene, vertices=local.astype(np.float32), indices=faces.astype(np.int32))
        tri = local[faces]
        self._v0 = tri[:, 0]
        self._n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])

    def first_hit(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Cast rays ``origin + s * direction`` (scene frame, (N, 3) each, or one (3,) origin).

        Returns:
            face: (N,) int64 index of the first face hit, -1 for none.
            s: (N,) float64 ray parameter of the hit in units of ``direction`` (inf for none).
        """
        directions = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        origins = np.broadcast_to(np.asarray(origins, dtype=np.float64) - self.offset, directions.shape)
        face = np.asarray(self._scene.run(np.ascontiguousarray(origins, dtype=np.float32),
                                          np.ascontiguousarray(directions, dtype=np.float32)), dtype=np.int64)
        s = np.full(len(directions), np.inf)
        hit = np.flatnonzero(face >= 0)
        if len(hit):
            n = self._n[face[hit]]
            num = np.einsum("ij,ij->i", n, self._v0[face[hit]] - origins[hit])
            den = np.einsum("ij,ij->i", n, directions[hit])
            with np.errstate(divide="ignore", invalid="ignore"):
                s[hit] = np.where(np.abs(den) > 0, num / den, np.inf)
        return face, s


@dataclass
class DepthMap:
    """A photo's depth map at reduced resolution.

    Attributes:
        depth: (h, w) float32 camera-frame z of the first hit per buffer pixel, inf where none.
        near: (h, w) float32 3x3 minimum of depth (what the visibility test compares against).
        scale: (2,) full-resolution pixels per buffer pixel along u and v.
    """

    depth: np.ndarray
    near: np.ndarray
    scale: np.ndarray


def buffer_shape(view: View, max_side: int) -> tuple[int, int]:
    """(h, w) of the depth map: the photo scaled so its long side is at most ``max_side``."""
    f = min(1.0, max_side / max(view.width, view.height))
    return max(1, int(round(view.height * f))), max(1, int(round(view.width * f)))


def render_depth(caster: RayCaster, view: View, max_side: int = 1024) -> DepthMap:
    """Ray cast the depth map of one photo through its full camera model."""
    h, w = buffer_shape(view, max_side)
    scale = np.array([view.width / w, view.height / h])
    cols, rows = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    pixels = np.stack([cols.ravel() * scale[0], rows.ravel() * scale[1]], axis=1)
    normalized = np.asarray(view.camera.cam_from_img(pixels), dtype=np.float64).reshape(-1, 2)
    valid = np.isfinite(normalized).all(axis=1)
    # Direction R^T (x, y, 1) has camera-frame z = 1, so the hit parameter is the depth z.
    dirs_cam = np.concatenate([normalized, np.ones((len(normalized), 1))], axis=1)[valid]
    dirs = dirs_cam @ view.R
    depth = np.full(h * w, np.inf)
    _, s = caster.first_hit(view.center, dirs)
    depth[valid] = s
    depth = depth.reshape(h, w).astype(np.float32)
    near = cv2.erode(depth, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    return DepthMap(depth=depth, near=near, scale=scale)


def points_visible(
    view: View,
    depth_map: DepthMap,
    points: np.ndarray,
    depth_tolerance: float = 0.01,
    uv: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Which of (N, 3) scene-frame points the photo sees (see module docstring).

    Args:
        uv: optional (N, 2) projections already computed (COLMAP pixel convention).

    Returns:
        visible: (N,) bool.
        uv: (N, 2) pixel coordinates in the photo (NaN behind the camera).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if uv is None:
        cam = world_to_cam(view, points)
        z = cam[:, 2]
        uv, _ = cam_to_img(view.camera, cam)
    else:
        z = points @ view.R[2] + view.t[2]
    h, w = depth_map.depth.shape
    with np.errstate(invalid="ignore"):
        inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < view.width) & (uv[:, 1] >= 0) & (uv[:, 1] < view.height)
    visible = np.zeros(len(points), dtype=bool)
    if inside.any():
        col = np.clip((uv[inside, 0] / depth_map.scale[0]).astype(np.int64), 0, w - 1)
        row = np.clip((uv[inside, 1] / depth_map.scale[1]).astype(np.int64), 0, h - 1)
        near = depth_map.near[row, col]
        visible[inside] = z[inside] * (1.0 - depth_tolerance) <= near
    return visible, uv
