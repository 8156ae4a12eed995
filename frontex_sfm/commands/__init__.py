"""CLI sub-commands: each module has ``add_arguments(parser)`` and ``main(args) -> int``."""
