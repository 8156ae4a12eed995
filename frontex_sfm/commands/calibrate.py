"""``frontex calibrate CORRESPONDENCES -o OUT_DIR``: cameras from hand-entered control points."""

from __future__ import annotations

import argparse
import typing
from pathlib import Path

from pydantic import ValidationError

from ..config.cli_flags import add_deprecated_flag, flag_problems
from ..config.options import CalibrateOptions, CameraModelName

_FLAGS = {"CalibrateOptions.camera_model": "--camera-model", "CalibrateOptions.robust": "--robust",
          "CalibrateOptions.outlier_threshold_px": "--outlier-threshold-px"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    defaults = CalibrateOptions()
    parser.add_argument("correspondences", metavar="CORRESPONDENCES",
                        help="control points and their pixel positions per photo (.yaml or .csv; "
                             "see docs/correspondences.md)")
    parser.add_argument("-o", "--output", required=True, metavar="OUT_DIR",
                        help="folder for the COLMAP model (cameras/images/points3D.bin) and "
                             "calibration.json")
    parser.add_argument("--overwrite", action="store_true",
                        help="write into an existing folder that holds files frontex did not write "
                             "(e.g. a COLMAP model: its files of the same names are replaced)")
    parser.add_argument("--camera-model", choices=typing.get_args(CameraModelName),
                        default=defaults.camera_model,
                        help="COLMAP camera model to fit (default %(default)s; SIMPLE_RADIAL needs "
                             ">= 8 points per photo, OPENCV >= 12)")
    parser.add_argument("--robust", action="store_true",
                        help="robust loss and rejection of points whose error exceeds "
                             "--outlier-threshold-px (the dropped points are named)")
    parser.add_argument("--outlier-threshold-px", dest="outlier_threshold_px",
                        default=defaults.outlier_threshold_px, metavar="PX",
                        help="with --robust: drop points above this reprojection error, pixels "
                             "(default %(default)s)")
    add_deprecated_flag(parser, "--outlier-threshold", "--outlier-threshold-px", "outlier_threshold_px",
                        metavar="PX")


def options_from_args(args: argparse.Namespace) -> CalibrateOptions:
    """The CalibrateOptions of the flags; a bad value gives the plain message naming the flag."""
    from ..errors import FrontexError

    given = {"camera_model": args.camera_model, "robust": args.robust,
             "outlier_threshold_px": args.outlier_threshold_px}
    try:
        return CalibrateOptions(**given)
    except ValidationError as exc:
        raise FrontexError(flag_problems(exc, CalibrateOptions, given, _FLAGS)) from None


def main(args: argparse.Namespace) -> int:
    from ..calibration import calibrate
    from ..calibration.output import write_outputs
    from ..outputs import prepare_output
    from ..progress import log

    options = options_from_args(args)
    # before any work; the photos the file names are checked too when the files are written
    prepare_output(args.output, {"correspondences file": Path(args.correspondences)}, overwrite=args.overwrite)
    result = calibrate(args.correspondences, options=options)
    write_outputs(result, args.output, overwrite=args.overwrite)
    print(result.table())
    log.info("wrote %s (COLMAP model + calibration.json)", args.output)
    return 0
