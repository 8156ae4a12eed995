"""Triangulating the control points with the COLMAP cameras (COLMAP frame).

Each clicked pixel becomes a ray through the full COLMAP camera model (distortion included,
``Camera.cam_from_img``). A point marked in two or more registered photos is placed where its rays
meet best: the ray midpoint solved for all points at once, re-weighted by 1 / depth^2 so that what
is minimised approaches the angular (reprojection) error. A bad camera or a mis-clicked pixel in
one photo would pull the point; when a point has three or more rays, the ray with the largest
reprojection error is dropped while it exceeds ``max_error_px``, one per point per round.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..cameras.view import View, project_points

#: Rays meeting at less than this angle do not fix a point's depth (COLMAP uses 1.5 degrees for
#: its own points; control points are clicked with care, so allow a little less).
MIN_TRIANGULATION_ANGLE_DEG = 1.0


@dataclass
class Observations:
    """Clicked pixels as flat arrays: observation k is point ``pid[k]`` seen in view ``vid[k]``.

    Attributes:
        point_ids: the control point ids, index space of ``pid``.
        views: the registered photos, index space of ``vid``.
        pid, vid: (M,) int indices.
        uv: (M, 2) clicked pixels, COLMAP convention.
    """

    point_ids: list[str]
    views: list[View]
    pid: np.ndarray
    vid: np.ndarray
    uv: np.ndarray

    @classmethod
    def from_marks(cls, point_ids: list[str], views: list[View],
                   marks: dict[str, dict[str, np.ndarray]]) -> "Observations":
        """Gather the marks of the registered photos (photos or ids not listed are skipped)."""
        index = {p: i for i, p in enumerate(point_ids)}
        pid, vid, uv = [], [], []
        for v, view in enumerate(views):
            for p, xy in marks.get(view.name, {}).items():
                if p in index:
                    pid.append(index[p])
                    vid.append(v)
                    uv.append(np.asarray(xy, dtype=np.float64).reshape(2))
        return cls(point_ids=list(point_ids), views=list(views), pid=np.asarray(pid, dtype=np.int64),
                   vid=np.asarray(vid, dtype=np.int64),
                   uv=np.asarray(uv, dtype=np.float64).reshape(-1, 2))

    def subset(self, keep: np.ndarray) -> "Observations":
        return Observations(self.point_ids, self.views, self.pid[keep], self.vid[keep], self.uv[keep])


@dataclass
class Triangulation:
    """Control points triangulated in the COLMAP frame.

    Attributes:
        point_ids: ids, in the order of the arrays.
        X: (N, 3) positions, COLMAP frame; NaN where the point could not be triangulated.
        n_marked: (N,) registered photos the point is marked in.
        n_views: (N,) rays used in the end.
        angle_deg: (N,) largest angle between two of the used rays.
        status: per point, "ok" or why it was not triangulated.
        used: (M,) bool, the observations (``Observations`` order) that were used.
        rejected: (point id, photo name, reprojection error px) of rays dropped as inconsistent.
    """

    point_ids: list[str]
    X: np.ndarray
    n_marked: np.ndarray
    n_views: np.ndarray
    angle_deg: np.ndarray
    status: list[str]
    used: np.ndarray
    rejected: list[tuple[str, str, float]] = field(default_factory=list)

    @property
    def ok(self) -> np.ndarray:
        """(N,) bool, points with a position."""
        return np.all(np.isfinite(self.X), axis=1)


def _rays(obs: Observations) -> tuple[np.ndarray, np.ndarray]:
    """World-frame ray origins (M, 3) and unit directions (M, 3) of the observations (COLMAP frame)."""
    M = len(obs.pid)
    origin = np.zeros((M, 3))
    direction = np.full((M, 3), np.nan)
    for v, view in enumerate(obs.views):  # one vectorised unprojection per photo
        sel = np.flatnonzero(obs.vid == v)
        if len(sel) == 0:
            continue
        xy = np.asarray(view.camera.cam_from_img(np.ascontiguousarray(obs.uv[sel])), dtype=np.float64)
        d = np.hstack([xy.reshape(-1, 2), np.ones((len(sel), 1))])
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        direction[sel] = d @ view.R  # R^T d, row-wise
        origin[sel] = view.center
    return origin, direction


def reprojection_errors(obs: Observations, X: np.ndarray) -> np.ndarray:
    """(M,) pixel distance between each click and the projection of its point ``X[pid]``
    (COLMAP frame) in its photo; inf behind the camera or for NaN points."""
    err = np.full(len(obs.pid), np.inf)
    for v, view in enumerate(obs.views):
        sel = np.flatnonzero(obs.vid == v)
        if len(sel) == 0:
            continue
        P = X[obs.pid[sel]]
        good = np.all(np.isfinite(P), axis=1)
        if not np.any(good):
            continue
        uv, in_front = project_points(view, P[good])
        e = np.linalg.norm(uv - obs.uv[sel[good]], axis=1)
        err[sel[good]] = np.where(in_front & np.isfinite(e), e, np.inf)
    return err


def _midpoints(n_points: int, pid: np.ndarray, origin: np.ndarray, direction: np.ndarray,
               active: np.ndarray, iterations: int = 3) -> np.ndarray:
    """(n_points, 3) weighted least-squares meeting points of the active rays; NaN where fewer
    than two rays or the normal matrix is singular."""
    X = np.full((n_points, 3), np.nan)
    weight = np.ones(len(pid))
    eye = np.eye(3)
    count = np.bincount(pid[active], minlength=n_points)
    for _ in range(iterations):
        proj = eye[None] - direction[:, :, None] * direction[:, None, :]   # (M, 3, 3) I - d d^T
        w = np.where(active, weight, 0.0)
        A = np.zeros((n_points, 3, 3))
        b = np.zeros((n_points, 3))
        np.add.at(A, pid, w[:, None, None] * proj)
        np.add.at(b, pid, w[:, None] * np.einsum("mij,mj->mi", proj, origin))
        solvable = count >= 2
        if np.any(solvable):
            cond = np.linalg.cond(A[solvable])
            ok = np.flatnonzero(solvable)[cond < 1e12]
            X[:] = np.nan
            X[ok] = np.linalg.solve(A[ok], b[ok][:, :, None])[:, :, 0]
        # 1/depth^2 turns the perpendicular distance into an angle (the reprojection error's unit).
        # Each point's system is solved on its own, so the weights' overall scale does not matter.
        solved = np.all(np.isfinite(X[pid]), axis=1)
        depth = np.einsum("mi,mi->m", np.where(solved[:, None], X[pid], 0.0) - origin, direction)
        weight = np.where(solved & (depth > 0), 1.0 / np.maximum(depth, 1e-12) ** 2, 1.0)
    return X


def _max_pair_angle_deg(n_points: int, pid: np.ndarray, direction: np.ndarray,
                        active: np.ndarray) -> np.ndarray:
    """(n_points,) largest angle between two active rays of the same point (0 with < 2 rays)."""
    idx = np.flatnonzero(active)
    same = pid[idx][:, None] == pid[idx][None, :]
    cos = np.clip(direction[idx] @ direction[idx].T, -1.0, 1.0)
    cos = np.where(same, cos, 1.0)
    min_cos = np.ones(n_points)
    np.minimum.at(min_cos, pid[idx], cos.min(axis=1) if len(idx) else np.ones(0))
    return np.degrees(np.arccos(min_cos))


def triangulate_control_points(obs: Observations, *, max_error_px: float,
                               min_angle_deg: float = MIN_TRIANGULATION_ANGLE_DEG) -> Triangulation:
    """Triangulate every control point marked in two or more registered photos.

    Args:
        obs: the clicks of the registered photos (COLMAP cameras).
        max_error_px: with three or more rays, rays whose reprojection error exceeds this are
            dropped one at a time (the worst first) and the point re-solved.
        min_angle_deg: points whose rays meet at less than this are not triangulated.
    """
    n = len(obs.point_ids)
    origin, direction = _rays(obs)
    active = np.all(np.isfinite(direction), axis=1)
    n_marked = np.bincount(obs.pid, minlength=n)
    rejected: list[tuple[str, str, float]] = []
    X = _midpoints(n, obs.pid, origin, direction, active)
    for _ in range(int(n_marked.max(initial=0))):
        err = reprojection_errors(obs, X)
        count = np.bincount(obs.pid[active], minlength=n)
        candidate = active & (count[obs.pid] >= 3) & (err > max_error_px)
        if not np.any(candidate):
            break
        # The worst candidate ray of each point: sort by (point, -error), keep the first per point.
        cand = np.flatnonzero(candidate)
        order = cand[np.lexsort((-err[cand], obs.pid[cand]))]
        first = order[np.r_[True, obs.pid[order][1:] != obs.pid[order][:-1]]]
        active[first] = False
        rejected += [(obs.point_ids[obs.pid[k]], obs.views[obs.vid[k]].name, float(err[k])) for k in first]
        X = _midpoints(n, obs.pid, origin, direction, active)

    n_views = np.bincount(obs.pid[active], minlength=n)
    angle = _max_pair_angle_deg(n, obs.pid, direction, active)
    err = reprojection_errors(obs, X)
    behind = np.zeros(n, dtype=bool)
    np.logical_or.at(behind, obs.pid[active], ~np.isfinite(err[active]))
    status = []
    for i in range(n):
        if n_marked[i] == 0:
            status.append("not marked in any registered photo")
        elif n_marked[i] == 1:
            status.append("marked in only 1 registered photo (2 are needed to triangulate)")
        elif n_views[i] < 2 or not np.all(np.isfinite(X[i])):
            status.append("rays could not be intersected")
        elif angle[i] < min_angle_deg:
            status.append(f"rays meet at {angle[i]:.2f} deg (< {min_angle_deg:g}): depth undetermined")
        elif behind[i]:
            status.append("triangulates behind one of its cameras")
        else:
            status.append("ok")
    ok = np.array([s == "ok" for s in status], dtype=bool)
    X[~ok] = np.nan
    return Triangulation(point_ids=list(obs.point_ids), X=X, n_marked=n_marked, n_views=n_views,
                         angle_deg=angle, status=status, used=active & ok[obs.pid], rejected=rejected)
