"""frontex: texture meshes from photos with front-texture maps (a thin layer over the pipeline functions).

Every sub-command lives in ``frontex_sfm.commands.<name>`` with ``add_arguments(parser)`` and
``main(args) -> int``. User mistakes (:class:`FrontexError`) print one paragraph, exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# One BLAS thread, set before numpy loads: the pipeline runs its own threads (--threads), and
# OpenBLAS's threads on the many small (N, 3) x (3, 3) products spin against them and against
# other processes (measured 10-50x slower per product on a loaded 2-core machine). The user's
# own setting wins.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from .errors import FrontexError
from .progress import setup_logging

COMMANDS = {
    "demo": "texture the built-in sample scene and say where to look",
    "calibrate": "calibrate photos from hand-entered 2D-3D control points (normalised DLT, refined)",
    "texture": "texture a mesh from calibrated photos (COLMAP model or calibrate output)",
    "colmap": "texture a COLMAP workspace (finds the sparse model, photos and mesh itself)",
    "check": "check COLMAP cameras against surveyed control points; align to their frame",
    "run": "run YAML-configured jobs (batch)",
    "config": "print a commented example configuration",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="frontex", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        module = _command_module(name)
        if module is None:
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("-q", "--quiet", action="store_true", help="print only warnings and errors")
        p.add_argument("-v", "--verbose", action="store_true", help="print debug messages")
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


def _command_module(name: str):
    try:
        return importlib.import_module(f"frontex_sfm.commands.{name}")
    except ModuleNotFoundError as exc:
        if exc.name == f"frontex_sfm.commands.{name}":
            return None
        raise


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("frontex_sfm")
    except Exception:  # pragma: no cover - not installed
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 1
    setup_logging(quiet=args.quiet, verbose=args.verbose)
    from .report.provenance import command_line

    from .config.cli_flags import deprecation_warnings
    from .progress import log

    for warning in deprecation_warnings(args):
        log.warning("%s", warning)
    try:
        with command_line(sys.argv[1:] if argv is None else argv):  # for report.json's provenance
            return int(args._module.main(args) or 0)
    except FrontexError as exc:
        print(f"frontex {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("frontex: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
