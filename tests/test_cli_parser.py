"""The CLI parser built lazily (only the command being run gets its flags; ``frontex --help``
none) parses exactly as the full parser: the same flags, defaults, choices and help text, for
every command. Ground truth: ``build_parser()``, the parser with every command's flags."""

from __future__ import annotations

import argparse
import subprocess
import sys

import pytest

from frontex_sfm.cli import COMMANDS, build_parser


def _sub(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices[name]


def _signature(parser: argparse.ArgumentParser) -> list[tuple]:
    return [(tuple(a.option_strings), a.dest, repr(a.default), a.nargs, repr(a.choices), a.required,
             type(a).__name__, a.help, a.metavar) for a in parser._actions]


@pytest.mark.parametrize("name", list(COMMANDS))
def test_command_parser_is_the_full_parsers(name):
    full, own = _sub(build_parser(), name), _sub(build_parser(name), name)
    assert _signature(own) == _signature(full)
    assert len(_signature(own)) > 2  # the command's own flags, not only -q / -v
    assert own.format_help() == full.format_help()


def test_top_level_help_needs_no_command_flags():
    light, full = build_parser(flags=False), build_parser()
    assert light.format_help() == full.format_help()
    assert set(_sub(light, "colmap")._option_string_actions) == {"-h", "--help"}
    # and it imports no command module (their option models pull pydantic and numpy)
    code = ("import sys; from frontex_sfm.cli import main\n"
            "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
            "print(sorted(m for m in sys.modules if m.startswith(('frontex_sfm.commands.', 'pydantic', 'numpy'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"
