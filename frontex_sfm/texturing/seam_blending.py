"""Local seam blending: after global levelling, what colour step is left where two photos meet
is spread out smoothly, so no step is visible.

Every face corner belongs to a node (vertex, photo of the face). At a seam vertex (faces of two
or more photos meet there) each of its photos is read at the same few points around the vertex
(one per incident face, 4 texels from the vertex inside the face, footprint 1 texel),
while baking has that photo in memory. Each node's colour is the mean over the points all the
vertex's photos see; the vertex's target is the mean over its photos, and the node's offset is
``target - colour``, so both sides of the seam reach the same colour at the vertex. Offsets of
the other nodes follow from a screened Laplace equation over the nodes' mesh edges (Dirichlet at
the seam nodes): ``(L + I / rings^2) o = 0``, so the correction fades over about ``rings`` rings
of faces away from the seam. The offsets are added to the painted texels (interpolated inside a
face from its corner nodes; only texels painted by the face's own photo), before the gutter fill.
This is a vertex-based variant of mvs-texturing's local seam levelling.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import cg

from ..cameras.view import View, project_points
from ..progress import log
from .sampling import sample_trilinear
from .visibility import DepthMap, points_visible


class SeamBlend:
    """Collects seam colours during baking, then solves and applies the local offsets.

    Args:
        vertices: (V, 3) scene frame; faces: (F, 3); label: (F,) photo per face (-1 none).
        n_views: number of photos.
        texel_size: scene units per texel (sets the sampling distance and footprint).
        rings: decay length of the correction, in rings of faces.
        max_offset: offsets are clipped to +-this (levels, 0-255).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, label: np.ndarray, n_views: int,
                 texel_size: float, *, rings: float = 6.0, max_offset: float = 60.0,
                 depth_tolerance: float = 0.01):
        self.faces, self.label = faces, label.astype(np.int64)
        self.n_views, self.rings, self.max_offset = n_views, rings, max_offset
        self.depth_tolerance = depth_tolerance
        self.radius = 4.0 * texel_size
        labelled = np.flatnonzero(self.label >= 0)
        key = faces[labelled].astype(np.int64) * n_views + self.label[labelled, None]  # (Fl, 3)
        self.node_key, corner = np.unique(key.ravel(), return_inverse=True)
        self.corner_node = np.full((len(faces), 3), -1, dtype=np.int64)
        self.corner_node[labelled] = corner.reshape(-1, 3)
        self.node_vertex = self.node_key // n_views
        self.node_label = self.node_key % n_views
        n_nodes = len(self.node_key)
        labels_at_vertex = np.bincount(self.node_vertex, minlength=len(vertices))
        seam_vertex = labels_at_vertex >= 2
        self.seam_node = seam_vertex[self.node_vertex]
        # Sample points: for every labelled face corner at a seam vertex, a point a few texels
        # inside the face; read in every photo of that vertex.
        f_idx, c_idx = np.nonzero(seam_vertex[faces] & (self.label >= 0)[:, None])
        vert = faces[f_idx, c_idx]
        centroid = vertices[faces[f_idx]].mean(axis=1)
        d = centroid - vertices[vert]
        dist = np.linalg.norm(d, axis=1)
        step = np.minimum(1.0, 8.0 * texel_size / np.maximum(dist, 1e-300))
        points = vertices[vert] + step[:, None] * d
        # Two unit tangents of each point's face: the footprint is measured along both.
        X = vertices[faces[f_idx]]
        t1 = X[:, 1] - X[:, 0]
        t1 /= np.maximum(np.linalg.norm(t1, axis=1, keepdims=True), 1e-300)
        n = np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
        t2 = np.cross(n, t1)
        t2 /= np.maximum(np.linalg.norm(t2, axis=1, keepdims=True), 1e-300)
        self.tangents = np.stack([t1, t2], axis=1)  # (P, 2, 3)
        # (point, node) pairs: each point against every node of its vertex.
        order = np.argsort(self.node_vertex, kind="stable")
        start = np.searchsorted(self.node_vertex[order], vert)
        count = labels_at_vertex[vert]
        rep = np.repeat(np.arange(len(vert)), count)
        offset_in = np.arange(len(rep)) - np.repeat(np.cumsum(count) - count, count)
        self.pair_point = rep
        self.pair_node = order[np.repeat(start, count) + offset_in]
        self.points = points
        self.point_vertex = vert
        self.pair_colour = np.full((len(rep), 3), np.nan, dtype=np.float32)
        self.pair_quality = np.zeros(len(rep), dtype=np.float32)
        self.n_nodes = n_nodes
        self.offsets: np.ndarray | None = None
        self.vertices_blended = 0
        self.mean_offset = 0.0
        log.debug("seam blending: %d nodes, %d at seams, %d sample points", n_nodes, int(self.seam_node.sum()),
                  len(points))

    def sample(self, view_index: int, view: View, pyramid: list[np.ndarray], depth_map: DepthMap,
               correct) -> None:
        """Read the seam points in photo ``view_index`` (its pyramid, full resolution) for the
        nodes of that photo; ``correct(view_index, rgb)`` is the global levelling (or None)."""

        sel = np.flatnonzero(self.node_label[self.pair_node] == view_index)
        if len(sel) == 0:
            return
        X = self.points[self.pair_point[sel]]
        vis, uv = points_visible(view, depth_map, X, self.depth_tolerance)
        sel, X, uv = sel[vis], X[vis], uv[vis]
        if len(sel) == 0:
            return
        tang = self.tangents[self.pair_point[sel]]
        axes = []
        for a in range(2):
            uv_a, _ = project_points(view, X + self.radius * tang[:, a])
            axes.append(np.nan_to_num(np.linalg.norm(uv_a - uv, axis=1), nan=0.0))
        # Filtered along the short axis of the footprint: at a grazing view the long axis would
        # blur in the neighbouring surface; how grazing the view is sets the point's weight.
        foot = np.maximum(np.minimum(axes[0], axes[1]), 1e-3)
        self.pair_quality[sel] = np.minimum(axes[0], axes[1]) / np.maximum(np.maximum(axes[0], axes[1]), 1e-12)
        colour = sample_trilinear(pyramid, uv, foot)
        if correct is not None:
            colour = correct(view_index, colour)
        self.pair_colour[sel] = colour

    def solve(self) -> np.ndarray:
        """(n_nodes, 3) offsets (levels); also kept in ``self.offsets``.

        Least squares over all nodes: at every seam vertex, for every two of its photos i, j,
        ``w (o_i + c_i - o_j - c_j)^2`` (the colours agree after the offsets; w a Cauchy weight
        that discounts steps far beyond ``max_offset``), plus ``sum (o_a - o_b)^2`` over the mesh
        edges between nodes of one photo (offsets vary smoothly, and single noisy seam
        measurements are averaged with their neighbours along the seam), plus
        ``|o|^2 / rings^2`` (offsets fade away from the seam). Solved by conjugate gradients.
        """
        n = self.n_nodes
        # A point counts only where every photo of its vertex sees it (same points on both sides).
        ok_pair = np.isfinite(self.pair_colour[:, 0])
        pairs_per_point = np.bincount(self.pair_point, minlength=len(self.points))
        ok_per_point = np.bincount(self.pair_point, weights=ok_pair, minlength=len(self.points))
        good = (ok_per_point == pairs_per_point)[self.pair_point] & ok_pair
        # A point's weight: how squarely the most oblique of the vertex's photos sees it.
        q = np.where(good, self.pair_quality, np.inf)
        point_q = np.full(len(self.points), np.inf)
        np.minimum.at(point_q, self.pair_point, q)
        pw = np.where(np.isfinite(point_q) & (point_q > 0.3), point_q, 0.0)[self.pair_point] * good
        cnt = np.bincount(self.pair_node, weights=pw, minlength=n)
        colour = np.zeros((n, 3))
        for c in range(3):
            colour[:, c] = np.bincount(self.pair_node, weights=pw * np.nan_to_num(self.pair_colour[:, c]), minlength=n)
        has = cnt > 0
        colour[has] /= cnt[has, None]
        # Mean point weight of each node: a vertex only oblique photos measure counts less.
        node_q = cnt / np.maximum(np.bincount(self.pair_node, minlength=n), 1)
        measured = np.flatnonzero(self.seam_node & has)
        # Pairs of measured nodes at the same vertex (nodes are sorted by vertex).
        vert = self.node_vertex[measured]
        i_idx, j_idx = [], []
        for shift in range(1, 8):  # a vertex has at most a few photos
            same = vert[shift:] == vert[:-shift] if len(vert) > shift else np.zeros(0, bool)
            i_idx.append(measured[:-shift][same])
            j_idx.append(measured[shift:][same])
        si, sj = np.concatenate(i_idx), np.concatenate(j_idx)
        offsets = np.zeros((n, 3))
        self.offsets = offsets
        self.vertices_blended = int(np.unique(self.node_vertex[si]).size) if len(si) else 0
        if len(si) == 0:
            return offsets
        d = colour[sj] - colour[si]  # want o_i - o_j = d
        w = 4.0 * np.minimum(node_q[si], node_q[sj]) / (1.0 + (np.abs(d).max(axis=1) / self.max_offset) ** 2)
        cn = self.corner_node[self.label >= 0]
        e = np.concatenate([cn[:, [0, 1]], cn[:, [1, 2]], cn[:, [2, 0]]])
        e = np.unique(np.sort(e, axis=1), axis=0)
        rows = np.concatenate([si, e[:, 0]])
        cols = np.concatenate([sj, e[:, 1]])
        weight = np.concatenate([w, np.ones(len(e))])
        W = sp.coo_matrix((weight, (rows, cols)), shape=(n, n)).tocsr()
        W = W + W.T
        degree = np.asarray(W.sum(axis=1)).ravel()
        mu = 1.0 / max(self.rings, 1e-3) ** 2
        M = (sp.diags(degree + mu) - W).tocsr()
        B = np.zeros((n, 3))
        np.add.at(B, si, w[:, None] * d)
        np.add.at(B, sj, -w[:, None] * d)
        pre = sp.diags(1.0 / (degree + mu))
        for c in range(3):
            offsets[:, c], _ = cg(M, B[:, c], M=pre, rtol=1e-5, atol=1e-4, maxiter=1000)
        np.clip(offsets, -self.max_offset, self.max_offset, out=offsets)
        touched = np.unique(np.concatenate([si, sj]))
        self.mean_offset = float(np.abs(offsets[touched]).mean())
        log.info("seam blending: %d seam vertices, mean |offset| %.2f levels, mean step before %.2f levels",
                 self.vertices_blended, self.mean_offset, float(np.abs(d).mean()))
        return offsets

    def face_corner_offsets(self) -> np.ndarray:
        """(F, 3, 3) offset at each face corner for the face's own photo (0 for unlabelled faces)."""
        out = np.zeros((len(self.faces), 3, 3), dtype=np.float32)
        if self.offsets is None:
            return out
        has = self.corner_node[:, 0] >= 0
        out[has] = self.offsets[self.corner_node[has]]
        return out


#END
