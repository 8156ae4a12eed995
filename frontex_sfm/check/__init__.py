"""Checking COLMAP cameras against surveyed control points, and aligning the model to their frame.

``check(colmap, control)`` triangulates the control points with the COLMAP cameras, fits the
similarity control_from_colmap robustly, and judges every marked photo (reprojection of the control
points, and the photo's own DLT calibration when it has 6+ marks). ``apply_to_views`` applies the
verdicts (and optionally the frame) to the views of a texturing run.
"""

import sys
import types

from .api import CheckResult, ControlPointResult, apply_to_views, check, write_aligned_model
from .compare import PhotoCheck

__all__ = ["CheckResult", "ControlPointResult", "PhotoCheck", "apply_to_views", "check", "write_aligned_model"]


class _CallableModule(types.ModuleType):
    """``frontex_sfm.check`` is both this package and the API function: once the package is
    imported, the attribute ``frontex_sfm.check`` is the package, so calling it calls ``check``."""

    def __call__(self, *args, **kwargs):
        return check(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
