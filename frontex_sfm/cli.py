"""frontex: texture meshes from photos with front-texture maps (a thin layer over the pipeline functions).

Every sub-command lives in ``frontex_sfm.commands.<name>`` with ``add_arguments(parser)`` and
``main(args) -> int``. User mistakes (:class:`FrontexError`) print one paragraph, exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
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


def build_parser(command: str | None = None, *, flags: bool = True) -> argparse.ArgumentParser:
    """The ``frontex`` parser. With ``command``, only that sub-command gets its flags (the others
    are listed with their help, as in the full parser), so a run imports its own command's
    module and not the six others (their option models, the batch loader, YAML). With
    ``flags=False`` no sub-command gets them: enough for ``frontex --help`` and ``--version``,
    whose text is the full parser's, without importing any command (pydantic, numpy)."""
    parser = argparse.ArgumentParser(prog="frontex", description=__doc__.splitlines()[0])
    parser.add_argument("--version", action=_LazyVersion)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, help_text in COMMANDS.items():
        if not flags or (command is not None and name != command):
            if importlib.util.find_spec(f"frontex_sfm.commands.{name}") is not None:
                sub.add_parser(name, help=help_text, description=help_text)
            continue
        module = _command_module(name)
        if module is None:
            continue
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.add_argument("-q", "--quiet", action="store_true", help="print only warnings and errors")
        p.add_argument("-v", "--verbose", action="store_true", help="print debug messages")
        module.add_arguments(p)
        p.set_defaults(_module=module)
    return parser


class _LazyVersion(argparse._VersionAction):
    """``--version``, looking the version up only when asked (importlib.metadata is slow to load)."""

    def __call__(self, parser, namespace, values, option_string=None):
        self.version = _version()
        super().__call__(parser, namespace, values, option_string)


def _command_in(argv: list[str]) -> str | None:
    """The sub-command named in ``argv`` (its first word that is not an option), if it is one."""
    for i, arg in enumerate(argv):
        if arg == "--":
            return argv[i + 1] if i + 1 < len(argv) and argv[i + 1] in COMMANDS else None
        if not arg.startswith("-"):
            return arg if arg in COMMANDS else None
    return None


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
    argv = sys.argv[1:] if argv is None else argv
    command = _command_in(argv)
    # no command named: the top-level help, --version or an argparse error, none of which
    # needs any command's flags
    parser = build_parser(command) if command is not None else build_parser(flags=False)
    args = parser.parse_args(argv)
    if getattr(args, "command", None) and not hasattr(args, "_module"):  # not the command guessed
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
        with command_line(argv):  # for report.json's provenance
            return int(args._module.main(args) or 0)
    except FrontexError as exc:
        print(f"frontex {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("frontex: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
