"""Runs the Khronos glTF-Validator (npm package gltf-validator) on a file, for the tests.

Installed by ``.ci/install-gltf-validator`` into ``.ci/node_modules``; ``.ci/validate-gltf.js``
calls its ``validateBytes`` and prints the JSON report. Set FRONTEX_GLTF_VALIDATOR_JS to use
another copy of that script.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
SCRIPT = Path(os.environ.get("FRONTEX_GLTF_VALIDATOR_JS", REPO / ".ci" / "validate-gltf.js"))


def validator_missing() -> str | None:
    """None when the validator can run, else why not (with the command that installs it)."""
    if shutil.which("node") is None:
        return "node is not installed"
    if not SCRIPT.is_file():
        return f"{SCRIPT} is missing"
    package = SCRIPT.parent / "node_modules" / "gltf-validator" / "package.json"
    if "FRONTEX_GLTF_VALIDATOR_JS" not in os.environ and not package.is_file():
        return "the npm package gltf-validator is not installed; run .ci/install-gltf-validator"
    return None


def validate(path: str | Path) -> dict:
    """The validator's report (a dict; ``report["issues"]["numErrors"]`` etc.) for ``path``."""
    result = subprocess.run(["node", str(SCRIPT), str(path)], capture_output=True, text=True, timeout=300)
    if result.returncode not in (0, 1):
        raise RuntimeError(f"glTF-Validator failed on {path}: {result.stderr.strip()}")
    return json.loads(result.stdout)


def error_messages(report: dict) -> list[str]:
    """'CODE at POINTER: message' of every error (severity 0) in a report."""
    return [f"{m['code']} at {m.get('pointer', '')}: {m['message']}"
            for m in report["issues"]["messages"] if m["severity"] == 0]
