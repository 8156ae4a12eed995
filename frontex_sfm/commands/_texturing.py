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
    parser.add_argument("--overwrite", action="store_true",
                        help="write into an existing output folder that holds files frontex did not write "
                             "(files of the same names are replaced, others kept); an output that is, "
                             "holds or sits inside an input is refused even so")
    parser.add_argument("--timings", action="store_true",
                        help="also record the seconds per stage in report.json (they are always in the "
                             "summary; without this flag the same input gives the same bytes in every file)")


def validate_flags(args: argparse.Namespace) -> None:
    """Every option flag valid, before any work (one plain line per bad flag)."""
    for model in (TextureOptions, ExportOptions, CheckOptions):
        model_from_flags(args, model)


def preflight(args: argparse.Namespace, output_dir: Path, inputs: dict, overwrite: bool | None = None) -> None:
    """Before any work: every option flag valid (plain messages), and the output folder allowed
    (:func:`frontex_sfm.outputs.prepare_output`: writable, apart from the ``inputs``, and new,
    empty, frontex's own or ``--overwrite``)."""
    from ..outputs import prepare_output

    validate_flags(args)
    prepare_output(output_dir, {**inputs, "control points": getattr(args, "control", None)},
                   overwrite=bool(getattr(args, "overwrite", False)) if overwrite is None else overwrite)


def scene_arguments(args: argparse.Namespace) -> dict:
    """The load_scene keywords that come from the shared flags (strict, photos outside the
    photos folder, control, check options)."""
    return {"strict": bool(getattr(args, "TextureOptions.strict", None)),
            "allow_photos_outside": bool(getattr(args, "TextureOptions.allow_photos_outside", None)),
            "control": getattr(args, "control", None),
            "check_options": model_from_flags(args, CheckOptions)}


def run_texturing(scene, args: argparse.Namespace, output_dir: Path) -> int:
    """Texture ``scene`` with the options of ``args``, write the files and print the summary.
    The caller has checked the options and the output folder first (:func:`preflight`)."""
    from ..pipeline import check_output_dir, summary_lines, texture, write_outputs

    check_output_dir(output_dir)  # still writable, before the run, not after it
    if "check" in scene.notes:
        from ..outputs import write_marker

        written = scene.notes["check"].write(output_dir / "check")
        write_marker(output_dir)  # frontex's folder from now on, also if texturing then fails
        log.info("control-point check report: %s", ", ".join(str(p) for p in written.values()))

    texture_options = model_from_flags(args, TextureOptions)
    export_options = model_from_flags(args, ExportOptions)
    mesh = texture(scene, texture_options)
    # overwrite: preflight applied the output rule (the check report may be there by now)
    written = write_outputs(mesh, output_dir, export_options, basename=args.name,
                            timings=bool(getattr(args, "timings", False)), overwrite=True)
    for line in summary_lines(mesh.report):
        log.info(line)
    models = [str(p) for p in written if p.suffix in (".glb", ".wrl", ".obj")]
    reports = [str(p) for p in written if p.name in ("report.html", "preview.png", "report.json")]
    log.info("wrote %s (report: %s)", ", ".join(models), ", ".join(reports))
    return 0
