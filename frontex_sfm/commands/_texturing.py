"""What the texturing commands share: option flags, running the pipeline, the summary."""

from __future__ import annotations

import argparse
from pathlib import Path

from ..config.cli_flags import add_model_flags, model_from_flags
from ..config.options import CheckOptions, ExportOptions, TextureOptions
from ..progress import log


def add_texturing_flags(parser: argparse.ArgumentParser) -> None:
    add_model_flags(parser, TextureOptions, "texturing options")
    add_model_flags(parser, ExportOptions, "export options")
    parser.add_argument("--control", metavar="FILE",
                        help="control points (YAML/CSV): check the cameras against them first, leave out "
                             "failed photos; with --align-to-control bring the cameras into their frame")
    add_model_flags(parser, CheckOptions, "control-point check options (with --control)", prefix="check")
    parser.add_argument("--name", default="model", help="base name of the written files (default: model)")
    parser.add_argument("--timings", action="store_true",
                        help="also record the seconds per stage in report.json (they are always in the "
                             "summary; without this flag the same input gives the same bytes in every file)")


def scene_arguments(args: argparse.Namespace) -> dict:
    """The load_scene keywords that come from the shared flags (strict, control, check options)."""
    return {"strict": bool(getattr(args, "TextureOptions.strict", None)),
            "control": getattr(args, "control", None),
            "check_options": model_from_flags(args, CheckOptions)}


def run_texturing(scene, args: argparse.Namespace, output_dir: Path) -> int:
    """Texture ``scene`` with the options of ``args``, write the files and print the summary."""
    from ..pipeline import check_output_dir, summary_lines, texture, write_outputs

    check_output_dir(output_dir)  # before the run, not after it
    if "check" in scene.notes:
        written = scene.notes["check"].write(output_dir / "check")
        log.info("control-point check report: %s", ", ".join(str(p) for p in written.values()))

    texture_options = model_from_flags(args, TextureOptions)
    export_options = model_from_flags(args, ExportOptions)
    mesh = texture(scene, texture_options)
    written = write_outputs(mesh, output_dir, export_options, basename=args.name,
                            timings=bool(getattr(args, "timings", False)))
    for line in summary_lines(mesh.report):
        log.info(line)
    models = [str(p) for p in written if p.suffix in (".glb", ".wrl", ".obj")]
    reports = [str(p) for p in written if p.name in ("report.html", "preview.png", "report.json")]
    log.info("wrote %s (report: %s)", ", ".join(models), ", ".join(reports))
    return 0
