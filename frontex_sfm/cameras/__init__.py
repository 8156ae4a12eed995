"""Camera sources: COLMAP reconstructions and hand-entered control-point correspondences."""

from .view import View, project_points, world_to_cam

__all__ = ["View", "project_points", "world_to_cam"]
