"""Camera calibration from hand-entered 2D-3D control points.

Normalised DLT (dlt.py) -> decomposition into A, R, t (decompose.py) -> Levenberg-Marquardt
refinement of a COLMAP camera model (refine.py) -> COLMAP model + calibration.json (output.py).
"""

from .calibrate import CalibrationResult, PhotoCalibration, calibrate, calibrate_photo, format_table
from .decompose import LinearCamera, decompose_projection
from .dlt import dlt_projection

__all__ = ["CalibrationResult", "LinearCamera", "PhotoCalibration", "calibrate", "calibrate_photo",
           "decompose_projection", "dlt_projection", "format_table"]
