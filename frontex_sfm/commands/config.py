"""``frontex config --example KIND``: print a commented example job file for ``frontex run``.

KIND: colmap (a COLMAP workspace), cad (hand-entered control points on a CAD model), survey (COLMAP
photos checked and aligned through control points onto a survey mesh), batch (several scenes).
Save it (``frontex config --example batch > street.yaml``), fill in the paths, run it.
"""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from ..batch.examples import KINDS

    parser.add_argument("--example", required=True, choices=list(KINDS), metavar="KIND",
                        help="; ".join(f"{k}: {v}" for k, v in KINDS.items()))


def main(args: argparse.Namespace) -> int:
    from ..batch.examples import example_yaml

    print(example_yaml(args.example), end="")
    return 0
