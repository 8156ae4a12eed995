"""``frontex calibrate CORRESPONDENCES -o OUT_DIR``: cameras from hand-entered control points."""

from __future__ import annotations

import argparse
import typing

from pydantic import ValidationError

from ..config.options import CalibrateOptions, CameraModelName
from ..errors import FrontexError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = CalibrateOptions()
    parser.add_argument("correspondences", metavar="CORRESPONDENCES",
                        help="control points and their pixel positions per photo (.yaml or .csv; "
                             "see docs/correspondences.md)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT_DIR",
                        help="folder for the COLMAP model (cameras/images/points3D.bin) and "
                             "calibration.json")
    parser.add_argument("--camera-model", choices=typing.get_args(CameraModelName),
                        default=defaults.camera_model,
                        help="COLMAP camera model to fit (default %(default)s; SIMPLE_RADIAL needs "
                             ">= 8 points per photo, OPENCV >= 12)")
    parser.add_argument("--robust", action="store_true",
                        help="robust loss and rejection of points whose error exceeds "
                             "--outlier-threshold (the dropped points are named)")
    parser.add_argument("--outlier-threshold", type=float, default=defaults.outlier_threshold_px,
                        metavar="PX", help="with --robust: drop points above this reprojection "
                                           "error, pixels (default %(default)s)")


def main(args: argparse.Namespace) -> int:
    from ..calibration import calibrate
    from ..progress import log

    try:
        options = CalibrateOptions(camera_model=args.camera_model, robust=args.robust,
                                   outlier_threshold_px=args.outlier_threshold)
    except ValidationError as exc:
        problem = "; ".join(f"{'.'.join(map(str, e['loc']))}: {e['msg']}" for e in exc.errors())
        raise FrontexError(f"invalid option ({problem}).") from None
    result = calibrate(args.correspondences, options=options, output_dir=args.output)
    print(result.table())
    log.info("wrote %s (COLMAP model + calibration.json)", args.output)
    return 0
