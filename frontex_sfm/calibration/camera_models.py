"""COLMAP camera models as vectorised numpy formulas with analytic derivatives.

Every supported model is a special case of COLMAP's FULL_OPENCV model, whose twelve parameters
``g = (fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6)`` map a normalised camera-plane point
(x, y) = (X/Z, Y/Z) to pixels as

    r2 = x^2 + y^2,  radial = (1 + k1 r2 + k2 r2^2 + k3 r2^3) / (1 + k4 r2 + k5 r2^2 + k6 r2^3)
    xd = x radial + 2 p1 x y + p2 (r2 + 2 x^2),  yd = y radial + 2 p2 x y + p1 (r2 + 2 y^2)
    u = fx xd + cx,  v = fy yd + cy.

A model's own parameter vector q maps linearly onto g (``g = M q``; e.g. SIMPLE_RADIAL's f feeds
both fx and fy and its k is k1), so one formula and one Jacobian serve all models. The formulas
are tested against ``pycolmap.Camera.img_from_cam``.
"""

from __future__ import annotations

import numpy as np

GENERAL_PARAMS = ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")

MODEL_PARAMS: dict[str, tuple[str, ...]] = {
    "SIMPLE_PINHOLE": ("f", "cx", "cy"),
    "PINHOLE": ("fx", "fy", "cx", "cy"),
    "SIMPLE_RADIAL": ("f", "cx", "cy", "k"),
    "RADIAL": ("f", "cx", "cy", "k1", "k2"),
    "OPENCV": ("fx", "fy", "cx", "cy", "k1", "k2", "p1", "p2"),
    "FULL_OPENCV": GENERAL_PARAMS,
}

_FEEDS = {"f": ("fx", "fy"), "k": ("k1",)}


def model_matrix(model: str) -> np.ndarray:
    """(12, n) matrix M with ``g = M q`` for the model's parameter vector q (n parameters)."""
    names = MODEL_PARAMS[model]
    M = np.zeros((len(GENERAL_PARAMS), len(names)))
    for j, name in enumerate(names):
        for general in _FEEDS.get(name, (name,)):
            M[GENERAL_PARAMS.index(general), j] = 1.0
    return M


def project_normalised(g: np.ndarray, xy: np.ndarray, derivatives: bool = False):
    """Pixels of (N, 2) normalised camera-plane points under the general model ``g`` (12,).

    Returns:
        uv (N, 2) pixels; with ``derivatives`` also d(uv)/d(xy) (N, 2, 2) and d(uv)/d(g) (N, 2, 12).
    """
    fx, fy, cx, cy, k1, k2, p1, p2, k3, k4, k5, k6 = g
    x = xy[:, 0]
    y = xy[:, 1]
    r2 = x * x + y * y
    r4 = r2 * r2
    r6 = r4 * r2
    num = 1.0 + k1 * r2 + k2 * r4 + k3 * r6
    den = 1.0 + k4 * r2 + k5 * r4 + k6 * r6
    radial = num / den
    xy_ = x * y
    xd = x * radial + 2.0 * p1 * xy_ + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + 2.0 * p2 * xy_ + p1 * (r2 + 2.0 * y * y)
    uv = np.stack([fx * xd + cx, fy * yd + cy], axis=1)
    if not derivatives:
        return uv
    n = len(xy)
    # d(radial)/d(r2)
    dnum = k1 + 2.0 * k2 * r2 + 3.0 * k3 * r4
    dden = k4 + 2.0 * k5 * r2 + 3.0 * k6 * r4
    dradial = (dnum * den - num * dden) / (den * den)
    dxd_dx = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
    dxd_dy = 2.0 * xy_ * dradial + 2.0 * p1 * x + 2.0 * p2 * y
    dyd_dx = 2.0 * xy_ * dradial + 2.0 * p2 * y + 2.0 * p1 * x
    dyd_dy = radial + 2.0 * y * y * dradial + 2.0 * p2 * x + 6.0 * p1 * y
    d_xy = np.empty((n, 2, 2))
    d_xy[:, 0, 0] = fx * dxd_dx
    d_xy[:, 0, 1] = fx * dxd_dy
    d_xy[:, 1, 0] = fy * dyd_dx
    d_xy[:, 1, 1] = fy * dyd_dy
    d_g = np.zeros((n, 2, 12))
    d_g[:, 0, 0] = xd
    d_g[:, 1, 1] = yd
    d_g[:, 0, 2] = 1.0
    d_g[:, 1, 3] = 1.0
    # radial coefficients: d(radial)/dk for k1, k2, k3 (numerator) and k4, k5, k6 (denominator)
    powers = np.stack([r2, r4, r6], axis=1)
    d_rad_num = powers / den[:, None]
    d_rad_den = -powers * (num / (den * den))[:, None]
    for col, d_rad in zip((4, 5, 8), d_rad_num.T):
        d_g[:, 0, col] = fx * x * d_rad
        d_g[:, 1, col] = fy * y * d_rad
    for col, d_rad in zip((9, 10, 11), d_rad_den.T):
        d_g[:, 0, col] = fx * x * d_rad
        d_g[:, 1, col] = fy * y * d_rad
    d_g[:, 0, 6] = fx * 2.0 * xy_
    d_g[:, 1, 6] = fy * (r2 + 2.0 * y * y)
    d_g[:, 0, 7] = fx * (r2 + 2.0 * x * x)
    d_g[:, 1, 7] = fy * 2.0 * xy_
    return uv, d_xy, d_g


def project_camera_points(model: str, params: np.ndarray, cam_points: np.ndarray) -> np.ndarray:
    """(N, 2) pixels of (N, 3) camera-frame points (z > 0) for a COLMAP model and its params."""
    g = model_matrix(model) @ np.asarray(params, dtype=np.float64)
    cam_points = np.asarray(cam_points, dtype=np.float64)
    return project_normalised(g, cam_points[:, :2] / cam_points[:, 2:3])
