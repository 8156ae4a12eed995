"""Cameras from a COLMAP sparse reconstruction (binary or text), via pycolmap."""

from __future__ import annotations

from pathlib import Path

import pycolmap

from ..errors import InputFileError
from ..progress import log
from .colmap_files import FIX, check_binary_model, check_text_model
from .view import View


def read_reconstruction(sparse_dir: str | Path) -> pycolmap.Reconstruction:
    """Read a COLMAP sparse model folder (cameras/images/points3D as .bin or .txt)."""
    sparse_dir = Path(sparse_dir)
    if not sparse_dir.is_dir():
        raise InputFileError(sparse_dir, "is not a folder.",
                             "Give the folder that holds COLMAP's cameras.bin/images.bin "
                             "(or .txt), e.g. WORKSPACE/sparse/0.")
    has_bin = (sparse_dir / "cameras.bin").exists() and (sparse_dir / "images.bin").exists()
    has_txt = (sparse_dir / "cameras.txt").exists() and (sparse_dir / "images.txt").exists()
    if not (has_bin or has_txt):
        raise InputFileError(sparse_dir, "holds no COLMAP model (no cameras.bin/images.bin or "
                             "cameras.txt/images.txt).",
                             "Point to the model folder itself, e.g. WORKSPACE/sparse/0.")
    # pycolmap trusts the files (an empty points3D.bin hangs it): check them first
    if has_bin:
        check_binary_model(sparse_dir)
    else:
        check_text_model(sparse_dir)
    try:
        return pycolmap.Reconstruction(str(sparse_dir))
    except Exception as exc:  # pycolmap raises plain RuntimeError/ValueError with C++ text
        log.debug("pycolmap could not read %s: %s", sparse_dir, exc)
        kind = "binary (.bin)" if has_bin else "text (.txt)"
        raise InputFileError(sparse_dir, f"the COLMAP model's {kind} files are inconsistent and pycolmap "
                             "cannot read them (run with -v for its message).", FIX) from None


def views_from_reconstruction(rec: pycolmap.Reconstruction, images_dir: str | Path | None = None) -> list[View]:
    """One View per registered image, ordered by image id.

    ``image_path`` is ``images_dir / image.name`` when images_dir is given (COLMAP names may
    contain sub-folders), else None.
    """
    views = []
    for image_id in sorted(rec.images.keys()):
        image = rec.images[image_id]
        if not image.has_pose:
            continue
        camera = rec.cameras[image.camera_id]
        path = Path(images_dir) / image.name if images_dir is not None else None
        views.append(View(name=image.name, camera=camera, cam_from_world=image.cam_from_world(),
                          image_path=path, image_id=int(image_id)))
    return views


def load_colmap_views(sparse_dir: str | Path, images_dir: str | Path | None = None) -> list[View]:
    """Read a COLMAP model and return its registered photos as Views (see views_from_reconstruction)."""
    rec = read_reconstruction(sparse_dir)
    views = views_from_reconstruction(rec, images_dir)
    if not views:
        raise InputFileError(sparse_dir, "COLMAP model has no registered images.",
                             "Run COLMAP's mapper to completion, or choose another model folder.")
    log.info("COLMAP model %s: %d cameras, %d registered photos, %d points",
             sparse_dir, rec.num_cameras(), len(views), rec.num_points3D())
    return views
