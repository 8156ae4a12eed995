"""Every command and the Python example of the README run as written (from the repository root).

The README's examples use the demo's workspace (``frontex_demo/workspace``), which the README's
set-up command writes; the test writes it first when it is not there.
"""

from __future__ import annotations

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
SETUP_MARKERS = (".venv/bin/pip", "install-gltf-validator")


def _blocks(language: str) -> list[str]:
    return re.findall(rf"```{language}\n(.*?)```", README, flags=re.S)


def _commands() -> list[str]:
    commands = []
    for block in _blocks("sh"):
        if any(m in block for m in SETUP_MARKERS):
            continue
        for line in block.replace("\\\n", " ").splitlines():
            line = line.strip()
            if line.startswith(("frontex ", "python ")):
                commands.append(line)
    return commands


def _run(argv: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def demo_workspace():
    if not (REPO / "frontex_demo" / "workspace" / ".frontex-demo-v1").is_file():
        done = _run([sys.executable, "-m", "frontex_sfm", "demo", "-q"])
        assert done.returncode == 0, done.stderr
    return REPO / "frontex_demo" / "workspace"


def test_readme_has_examples():
    assert len(_commands()) >= 8 and len(_blocks("python")) == 1


@pytest.mark.parametrize("command", _commands())
def test_readme_command_runs(demo_workspace, command):
    argv = shlex.split(command)
    if argv[0] == "frontex":
        argv = [sys.executable, "-m", "frontex_sfm", *argv[1:]]
    else:
        argv = [sys.executable, *argv[1:]]
    result = _run(argv)
    # frontex check exits 1 when a photo fails, which the sample has on purpose.
    allowed = (0, 1) if command.startswith("frontex check") else (0,)
    assert result.returncode in allowed, f"{command}\n{result.stderr[-3000:]}"
    assert "Traceback" not in result.stderr


def test_readme_python_example_runs(demo_workspace):
    result = _run([sys.executable, "-c", _blocks("python")[0]])
    assert result.returncode == 0, result.stderr[-3000:]
