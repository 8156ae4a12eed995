"""Silhouettes: where a photo's pixels may mix in the background.

A pixel next to a depth discontinuity of the photo (the roof ridge against the sky, the edge of
an annex in front of a facade) mixes the surface with whatever lies behind it, and a sample read
there with a filter of a few pixels mixes more. The depth map (visibility.py) shows these
places: a depth-map pixel is at a discontinuity when the depths in its 3 x 3 neighbourhood differ
by more than a continuous surface can (``far > near * (1 + jump)``), background (no hit) counting
as infinitely far. ``jump`` follows from the depth map's pixel angle ``delta`` (radians) and the
most oblique surface a photo may paint (``min_angle_cos``): across the 2 pixels of the window a
plane at angle ``theta`` from the ray changes its depth by about ``2 delta tan(theta)``; twice that
is taken as the threshold.

:func:`edge_distance` gives, per depth-map pixel, the distance (in depth-map pixels) to the
nearest such pixel; baking prefers, for a texel whose sample falls within about a depth-map pixel
(plus its filter's radius) of one, another photo that sees it away from any.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..cameras.view import View
from .visibility import DepthMap

EDGE_MARGIN = 1.0  # depth-map pixels around a discontinuity where a sample counts as at the edge


def jump_threshold(view: View, depth_map: DepthMap, min_angle_cos: float) -> float:
    """Relative depth step across a 3 x 3 window above which it is a discontinuity."""
    focal = float(np.sqrt(view.K[0, 0] * view.K[1, 1]))
    delta = float(np.mean(depth_map.scale)) / max(focal, 1e-12)
    c = float(np.clip(min_angle_cos, 0.02, 1.0))
    return 4.0 * delta * np.sqrt(1.0 - c * c) / c


def edge_distance(view: View, depth_map: DepthMap, min_angle_cos: float = 0.1) -> np.ndarray:
    """(h, w) float32 distance, in depth-map pixels, from every depth-map pixel centre to the
    nearest pixel at a depth discontinuity (a large value where there is none)."""
    near = depth_map.near
    far = cv2.dilate(depth_map.depth, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REPLICATE)
    # 1 away from discontinuities, 0 at them (the transform's zeros): one comparison, its bools
    # read as uint8 (numpy: cv2.compare here woke OpenCV's thread pool, whose spinning cost more
    # CPU than the pass saves). Background (no hit) is +inf in both maps: far <= inf there, so
    # never an edge itself.
    away = np.less_equal(far, near * np.float32(1.0 + jump_threshold(view, depth_map, min_angle_cos)))
    if away.all():
        return np.full(near.shape, np.float32(1e9))
    return cv2.distanceTransform(away.view(np.uint8), cv2.DIST_L2, 3)
