"""Camera calibration from hand-entered 2D-3D control points.

Normalised DLT (dlt.py) -> decomposition into A, R, t (decompose.py) -> Levenberg-Marquardt
refinement of a COLMAP camera model, chosen per photo by model_choice.py (refine.py, photo.py)
-> photos sharing a camera refined together (groups.py, shared.py) -> COLMAP model +
calibration.json, image names relative to the images folder (names.py, output.py).
"""

from .calibrate import (CalibrationResult, PhotoCalibration, PhotoFailure, SharedCamera, calibrate,
                        calibrate_photo, format_table)
from .decompose import LinearCamera, decompose_projection
from .dlt import dlt_projection

__all__ = ["CalibrationResult", "LinearCamera", "PhotoCalibration", "PhotoFailure", "SharedCamera",
           "calibrate", "calibrate_photo", "decompose_projection", "dlt_projection", "format_table"]
