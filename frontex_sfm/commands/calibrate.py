"""``frontex calibrate CORRESPONDENCES -o OUT_DIR``: cameras from hand-entered control points.

Exit status 0 when every photo was calibrated, 1 when some could not be (the others are written
and the failed ones listed), 2 on bad input or, with --strict, when any photo fails (nothing
written).
"""

from __future__ import annotations

import argparse
import typing
from pathlib import Path

from pydantic import ValidationError

from ..config.cli_flags import add_deprecated_flag, flag_problems
from ..config.options import CalibrateModelName, CalibrateOptions

_FLAGS = {"CalibrateOptions.camera_model": "--camera-model", "CalibrateOptions.robust": "--robust",
          "CalibrateOptions.outlier_threshold_px": "--outlier-threshold-px",
          "CalibrateOptions.share_camera": "--share-camera", "CalibrateOptions.strict": "--strict",
          "CalibrateOptions.principal_point_prior_px": "--principal-point-prior",
          "CalibrateOptions.principal_point_prior_points": "--principal-point-prior-points"}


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
    parser.add_argument("--camera-model", choices=typing.get_args(CalibrateModelName),
                        default=defaults.camera_model,
                        help="COLMAP camera model to fit (default %(default)s: per photo or shared "
                             "camera the richest of PINHOLE, SIMPLE_RADIAL (>= 8 points), OPENCV "
                             "(>= 12 well-spread points) that predicts left-out points best)")
    parser.add_argument("--robust", action="store_true",
                        help="robust loss and rejection of points whose error exceeds "
                             "--outlier-threshold-px (the dropped points are named)")
    parser.add_argument("--outlier-threshold-px", dest="outlier_threshold_px",
                        default=defaults.outlier_threshold_px, metavar="PX",
                        help="with --robust: drop points above this reprojection error, pixels "
                             "(default %(default)s)")
    add_deprecated_flag(parser, "--outlier-threshold", "--outlier-threshold-px", "outlier_threshold_px",
                        metavar="PX")
    parser.add_argument("--images", metavar="DIR",
                        help="images folder: COLMAP image names are the photos' paths relative to "
                             "it (default: the correspondence file's folder, or the photos' common "
                             "folder when they are not all inside it)")
    parser.add_argument("--share-camera", action="store_true",
                        help="all photos were taken with one camera and lens: one set of "
                             "intrinsics refined jointly (photos' 'camera' keys give finer groups)")
    parser.add_argument("--principal-point-prior", metavar="PX",
                        default=defaults.principal_point_prior_px,
                        help="standard deviation (px) of the principal point about the photo's "
                             "centre, for photos or cameras with fewer than "
                             f"{defaults.principal_point_prior_points} points (default: 2%% of the "
                             "photo's longer side)")
    parser.add_argument("--principal-point-prior-points", metavar="N",
                        default=defaults.principal_point_prior_points,
                        help="apply that prior below this many points (default %(default)s; 0: never)")
    parser.add_argument("--strict", action="store_true",
                        help="a photo that cannot be calibrated stops the run and nothing is "
                             "written (default: the others are written, exit status 1)")


def options_from_args(args: argparse.Namespace) -> CalibrateOptions:
    """The CalibrateOptions of the flags; a bad value gives the plain message naming the flag."""
    from ..errors import FrontexError

    given = {"camera_model": args.camera_model, "robust": args.robust,
             "outlier_threshold_px": args.outlier_threshold_px, "share_camera": args.share_camera,
             "strict": args.strict, "principal_point_prior_px": args.principal_point_prior,
             "principal_point_prior_points": args.principal_point_prior_points}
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
    result = calibrate(args.correspondences, options=options, images=args.images)
    write_outputs(result, args.output, overwrite=args.overwrite)
    print(result.table())
    log.info("wrote %s (COLMAP model + calibration.json; image names relative to %s)",
             args.output, result.image_root)
    if result.failed:
        log.error("%d photo(s) could not be calibrated and are not in the model: %s",
                  len(result.failed), ", ".join(f.name for f in result.failed))
        return 1
    return 0
