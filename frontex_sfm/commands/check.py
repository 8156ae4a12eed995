"""``frontex check --colmap SPARSE --control FILE [-o REPORT_DIR] [--write-aligned OUT]``.

Checks every COLMAP camera against surveyed control points and prints a table; exit status 0 when
no photo failed, 1 when one did (so scripts can stop), 2 on bad input.
"""

from __future__ import annotations

import argparse

from ..config.cli_flags import add_model_flags, model_from_flags
from ..config.options import CheckOptions

#: Options of the texturing pipeline, not of the check itself.
_PIPELINE_ONLY = ("on_failed", "align_to_control")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--colmap", required=True, metavar="SPARSE",
                        help="COLMAP sparse model folder (cameras/images/points3D .bin or .txt)")
    parser.add_argument("--control", required=True, metavar="FILE",
                        help="control points and their marks (.yaml or .csv, as for frontex calibrate); "
                             "photos named as in the COLMAP model")
    parser.add_argument("-o", "--output", metavar="REPORT_DIR",
                        help="write check.json and report.html there")
    parser.add_argument("--write-aligned", metavar="OUT",
                        help="write the COLMAP model transformed into the control frame (binary) there")
    parser.add_argument("--overwrite", action="store_true",
                        help="write -o / --write-aligned into existing folders that hold files frontex "
                             "did not write (files of the same names are replaced)")
    # One flag per CheckOptions field, so the CLI cannot drift from the options model.
    add_model_flags(parser, CheckOptions, "thresholds (see docs/check.md)", skip=_PIPELINE_ONLY)


def main(args: argparse.Namespace) -> int:
    from ..check import check
    from ..check.report import format_table
    from ..outputs import prepare_output
    from ..progress import log

    options = model_from_flags(args, CheckOptions)
    inputs = {"COLMAP model": args.colmap, "control points": args.control}
    if args.output:
        prepare_output(args.output, inputs, overwrite=args.overwrite)
    if args.write_aligned:
        prepare_output(args.write_aligned, inputs, overwrite=args.overwrite, flag="--write-aligned")
    result = check(args.colmap, args.control, options=options,
                   output_dir=args.output, write_aligned=args.write_aligned)
    print(format_table(result))
    if args.output:
        log.info("wrote %s/check.json and %s/report.html", args.output, args.output)
    if result.any_failed:
        log.warning("%d photo(s) failed: %s", len(result.failed), ", ".join(result.failed))
        return 1
    return 0
