"""Shared fixtures of the texturing CLI tests: small synthetic COLMAP workspaces and a CLI runner.

The workspaces are built once per session from :func:`frontex_sfm.synthetic.building_scene`
(26 faces, 5 photos of 320 x 240), so one texturing run takes well under a second. Tests that
change files copy a workspace first (``copy_ws``); the session copies stay as built.
"""

from __future__ import annotations

import contextlib
import io
import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import settings

# Tests write only under tmp_path: hypothesis would keep its example database and caches in
# the working copy (.hypothesis/); without a database, every run draws fresh examples.
settings.register_profile("frontex", database=None)
settings.load_profile("frontex")


def pytest_configure(config):
    # Before collection: @given collects the test modules' constants into the home folder.
    from hypothesis.configuration import set_hypothesis_home_dir

    config._frontex_hypothesis_home = tempfile.mkdtemp(prefix="frontex-hypothesis-")
    set_hypothesis_home_dir(config._frontex_hypothesis_home)


def pytest_unconfigure(config):
    home = getattr(config, "_frontex_hypothesis_home", None)
    if home:
        shutil.rmtree(home, ignore_errors=True)


PHOTO_W, PHOTO_H, N_VIEWS = 320, 240, 5


@pytest.fixture(scope="session")
def pinhole_ws(tmp_path_factory):
    """(scene, root): PINHOLE cameras, COLMAP's sparse layout (root/sparse/0, root/images/*.png,
    root/meshed-poisson.ply)."""
    from frontex_sfm.synthetic import building_scene, write_colmap_workspace

    scene = building_scene(seed=0, n_views=N_VIEWS, width=PHOTO_W, height=PHOTO_H)
    root = tmp_path_factory.mktemp("pinhole_ws")
    write_colmap_workspace(scene, root)
    return scene, root


@pytest.fixture(scope="session")
def opencv_ws(tmp_path_factory):
    """(scene, root): OPENCV cameras (lens distortion) in a workspace holding both of COLMAP's
    layouts: the distorted one (root/sparse/0 + root/images + root/meshed-poisson.ply) and the
    undistorted one (root/dense/0/{images/*.jpg, sparse, meshed-poisson.ply})."""
    from frontex_sfm.synthetic import building_scene, write_colmap_workspace

    scene = building_scene(seed=0, n_views=N_VIEWS, width=PHOTO_W, height=PHOTO_H, camera_model="OPENCV")
    root = tmp_path_factory.mktemp("opencv_ws")
    write_colmap_workspace(scene, root, layout="sparse")
    write_colmap_workspace(scene, root, layout="dense", image_ext=".jpg")
    return scene, root


@pytest.fixture
def copy_ws(tmp_path):
    """``copy_ws(root, name="ws") -> Path``: a private copy of a session workspace, for tests
    that change or break files."""

    def copy(root: Path, name: str = "ws") -> Path:
        return Path(shutil.copytree(root, tmp_path / name))

    return copy


@pytest.fixture(autouse=True)
def _reset_frontex_logging():
    """cli.main sets up frontex's logger (no propagation): undo it after every test."""
    yield
    from frontex_sfm.progress import reset_logging

    reset_logging()


@pytest.fixture
def cli():
    """Run ``frontex ARGS`` in this process: ``cli(*args) -> (exit status, stderr text)``.

    A Python exception escaping the CLI (a traceback for the user) fails the test. frontex's
    log handler writes to the current sys.stderr, so each call's messages land in its buffer.
    """
    from frontex_sfm.cli import main

    def run(*args) -> tuple[int, str]:
        err = io.StringIO()
        with contextlib.redirect_stderr(err):
            try:
                code = main([str(a) for a in args])
            except SystemExit as exc:  # argparse's own errors (unknown flag, bad choice)
                code = exc.code
        return code, err.getvalue()

    return run
