"""Every command and the Python example of the README run as written, from a repository root.

They run in a copy of the parts of the repository they use (README.md, configs/, benchmarks/),
made under pytest's temporary folder, never in the working copy: the commands write ``out/``
and ``frontex_demo/`` where they run, and a user's own ``out/`` must not be changed by the
tests (a rerun would then say "skipped (unchanged since its last run)"). The README's examples
use the demo's workspace (``frontex_demo/workspace``), which the README's set-up command writes;
the copy gets it first.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
SETUP_MARKERS = (".venv/bin/pip", "install-gltf-validator")
COPIED = ("README.md", "configs", "benchmarks")
#: What the tests may not look at in the working copy (tools' caches, the environment).
_IGNORED = {".git", ".venv", ".hypothesis", ".pytest_cache", "__pycache__", "node_modules", ".ci"}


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


def working_copy_state() -> dict[str, tuple[int, int]]:
    """(size, mtime) of every file of the working copy outside tool caches."""
    state = {}
    for root, dirs, files in os.walk(REPO):
        dirs[:] = [d for d in dirs if d not in _IGNORED and not d.endswith(".egg-info")]
        for name in files:
            p = Path(root) / name
            try:
                st = p.stat()
            except FileNotFoundError:
                continue
            state[str(p.relative_to(REPO))] = (st.st_size, st.st_mtime_ns)
    return state


@pytest.fixture(scope="module")
def repo_copy(tmp_path_factory):
    """(copy of the repository's README, configs and benchmarks; the working copy's state)."""
    before = working_copy_state()
    root = tmp_path_factory.mktemp("repo")
    for name in COPIED:
        src = REPO / name
        if src.is_dir():
            shutil.copytree(src, root / name, ignore=shutil.ignore_patterns("__pycache__"))
        else:
            shutil.copy2(src, root / name)
    done = _run([sys.executable, "-m", "frontex_sfm", "demo", "-q"], root)
    assert done.returncode == 0, done.stderr
    return root, before


def _run(argv: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=600)


def test_readme_has_examples():
    assert len(_commands()) >= 8 and len(_blocks("python")) == 1


@pytest.mark.parametrize("command", _commands())
def test_readme_command_runs(repo_copy, command):
    root, before = repo_copy
    argv = shlex.split(command)
    if argv[0] == "frontex":
        argv = [sys.executable, "-m", "frontex_sfm", *argv[1:]]
    else:
        argv = [sys.executable, *argv[1:]]
    result = _run(argv, root)
    # frontex check exits 1 when a photo fails, which the sample has on purpose.
    allowed = (0, 1) if command.startswith("frontex check") else (0,)
    assert result.returncode in allowed, f"{command}\n{result.stderr[-3000:]}"
    assert "Traceback" not in result.stderr


def test_readme_python_example_runs(repo_copy):
    root, _ = repo_copy
    result = _run([sys.executable, "-c", _blocks("python")[0]], root)
    assert result.returncode == 0, result.stderr[-3000:]


def test_readme_examples_leave_the_working_copy_alone(repo_copy):
    """After all the examples ran (this test comes last in the file): nothing of the working
    copy was written, in particular no ``out/`` and ``frontex_demo/`` files."""
    root, before = repo_copy
    assert (root / "out").is_dir() and (root / "frontex_demo" / "textured").is_dir()  # they wrote there
    after = working_copy_state()
    changed = sorted(k for k in set(before) | set(after) if before.get(k) != after.get(k))
    assert not [k for k in changed if k.split(os.sep)[0] in ("out", "frontex_demo", "configs", "README.md")], changed
