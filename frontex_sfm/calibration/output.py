"""Writing a calibration: the COLMAP sparse model and calibration.json, atomically.

Everything is built in a temporary folder next to the output folder and only then moved into
place, so a failure (or an interrupt) leaves either the previous output or nothing.
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pycolmap

from ..errors import FrontexError
from .camera_models import MODEL_PARAMS

if TYPE_CHECKING:
    from .calibrate import CalibrationResult

JSON_NAME = "calibration.json"
# Files this module owns in an output folder (pycolmap 4 writes rigs and frames too).
MODEL_FILES = ("cameras.bin", "images.bin", "points3D.bin", "rigs.bin", "frames.bin")
POINT_COLOR = np.array([255, 64, 0], dtype=np.uint8)  # control points show up orange in viewers


def point3d_ids(result: "CalibrationResult") -> dict[str, int]:
    """Control point id -> COLMAP point3D id (1-based, file order), for points kept in any photo."""
    used = {pid for photo in result.photos for pid in photo.used_ids}
    ordered = [pid for pid in result.correspondences.points if pid in used]
    return {pid: i for i, pid in enumerate(ordered, start=1)}


def build_reconstruction(result: "CalibrationResult") -> pycolmap.Reconstruction:
    """One camera per photo or shared camera (camera_id = the image id of its first photo;
    image_id = the photo's index in the file, 1-based), the photos with their poses and all
    their clicked points as points2D, and the control points kept in at least one photo as
    points3D whose tracks are those (kept) observations; a point's error is the RMS of its
    reprojection errors, pixels. Image names are relative to ``result.image_root``."""
    rec = pycolmap.Reconstruction()
    ids = point3d_ids(result)
    tracks: dict[str, list[tuple[int, int]]] = {pid: [] for pid in ids}
    added: set[int] = set()
    for photo in result.photos:
        view = photo.view
        if photo.camera_id not in added:
            camera = pycolmap.Camera(model=photo.model, width=view.width, height=view.height,
                                     params=np.asarray(view.camera.params), camera_id=photo.camera_id)
            rec.add_camera_with_trivial_rig(camera)
            added.add(photo.camera_id)
        obs = result.correspondences.photo(photo.source_name or photo.name).observations
        points2d = pycolmap.Point2DList([pycolmap.Point2D(np.asarray(obs[pid], dtype=np.float64))
                                         for pid in photo.point_ids])
        image = pycolmap.Image(name=photo.name, points2D=points2d, camera_id=photo.camera_id,
                               image_id=view.image_id)
        rec.add_image_with_trivial_frame(image, view.cam_from_world)
        kept = set(photo.used_ids)
        for index, pid in enumerate(photo.point_ids):
            if pid in kept:
                tracks[pid].append((view.image_id, index))
    by_photo = {p.view.image_id: p for p in result.photos}
    for pid, point3d_id in ids.items():
        new_id = rec.add_point3D(np.asarray(result.correspondences.points[pid], dtype=np.float64),
                                 pycolmap.Track(), POINT_COLOR)
        assert new_id == point3d_id  # ids are handed out in order from 1
        errors = []
        for image_id, index in tracks[pid]:
            rec.add_observation(new_id, pycolmap.TrackElement(image_id, index))
            errors.append(by_photo[image_id].residuals_px[pid])
        rec.points3D[new_id].error = float(np.sqrt(np.mean(np.square(errors))))
    return rec


def _floats(a) -> list:
    return np.asarray(a, dtype=np.float64).tolist()


def photo_json(photo) -> dict:
    """calibration.json's entry for one PhotoCalibration."""
    view, lin = photo.view, photo.linear
    return {
        "name": photo.name,
        "name_in_file": photo.source_name or photo.name,
        "image_id": view.image_id,
        "camera_id": photo.camera_id,
        "shared_camera": photo.camera,
        "image_path": str(view.image_path) if view.image_path is not None else None,
        "width": view.width,
        "height": view.height,
        "camera": {
            "model": photo.model,
            "params": photo.params,
            "params_std": photo.param_std,
            "K": _floats(view.K),
        },
        "R": _floats(view.R),
        "t": _floats(view.t),
        "camera_center": _floats(view.center),
        "num_points": photo.num_points,
        "rms_px": photo.rms_px,
        "max_px": photo.max_px,
        "noise_sigma_px": photo.noise_sigma_px,
        "dropped": list(photo.dropped),
        "model_choice": photo.model_choice,
        "principal_point_prior_px": photo.principal_point_prior_px,
        # A dropped point can fall behind the final camera: its error is then not a number (null).
        "residuals_px": {pid: (e if np.isfinite(e) else None) for pid, e in photo.residuals_px.items()},
        "residuals_uv_px": {pid: (_floats(r) if np.all(np.isfinite(r)) else None)
                            for pid, r in photo.residuals_uv.items()},
        "linear": {
            "fx": lin.fx, "fy": lin.fy, "cx": lin.u0, "cy": lin.v0,
            "skew": lin.skew, "theta_deg": float(np.degrees(lin.theta)), "skew_deg": lin.skew_deg,
            "rms_px": photo.linear_rms_px, "max_px": photo.linear_max_px,
            "A": _floats(lin.A), "R": _floats(lin.R), "t": _floats(lin.t),
            "camera_center": _floats(lin.center), "P": _floats(lin.P),
        },
    }


def result_json(result: "CalibrationResult") -> dict:
    """The whole calibration.json document."""
    return {
        "format": "frontex calibration 1",
        "source": str(result.correspondences.source),
        "pixel_convention": "COLMAP: u right, v down, centre of the top-left pixel at (0.5, 0.5)",
        "pose_convention": "cam_from_world: X_cam = R X + t; camera_center = -R^T t",
        "rms_definition": "sqrt(mean over kept points of |projected - clicked|^2), pixels",
        "options": result.options.model_dump(),
        "images": str(result.image_root) if result.image_root is not None else None,
        "model_params": {p.model: list(MODEL_PARAMS[p.model]) for p in result.photos},
        "points3D_ids": point3d_ids(result),
        "cameras": [camera_json(c) for c in result.cameras],
        "photos": [photo_json(p) for p in result.photos],
        "failed_photos": [{"name": f.name, "reason": f.reason} for f in result.failed],
    }


def camera_json(camera) -> dict:
    """calibration.json's entry for one COLMAP camera (a SharedCamera)."""
    return {
        "camera_id": camera.camera_id,
        "name": camera.name,
        "photos": list(camera.photos),
        "model": camera.model,
        "params": camera.params,
        "params_std": camera.param_std,
        "noise_sigma_px": camera.sigma_px,
        "principal_point_prior_px": camera.principal_point_prior_px,
        "model_choice": camera.model_choice,
    }


def write_outputs(result: "CalibrationResult", output_dir: str | Path, overwrite: bool = False) -> Path:
    """Write cameras/images/points3D(.bin, + rigs/frames) and calibration.json into output_dir.

    The files are written to a temporary folder beside output_dir first. A new output_dir is then
    that folder renamed; an existing one gets each file replaced by os.replace (other files the
    user keeps there are left alone). The output-folder rule of every command applies first
    (:func:`frontex_sfm.outputs.prepare_output`: never onto an input, a folder frontex did not
    write only with ``overwrite``).
    """
    from ..files import make_temp_dir
    from ..outputs import prepare_output, write_marker

    output_dir = prepare_output(output_dir, calibration_inputs(result), overwrite=overwrite)
    parent = output_dir.parent if str(output_dir.parent) else Path(".")
    try:
        parent.mkdir(parents=True, exist_ok=True)
        tmp = make_temp_dir(parent, f".{output_dir.name}.tmp-")
    except OSError as exc:
        raise FrontexError(f"{output_dir}: cannot create the output folder ({exc.strerror}). "
                           "Choose another -o/--output.") from None
    try:
        rec = build_reconstruction(result)
        rec.write(str(tmp))
        text = json.dumps(result_json(result), indent=2, allow_nan=False)
        (tmp / JSON_NAME).write_text(text + "\n", encoding="utf-8")
        write_marker(tmp)
        if not output_dir.exists():
            os.replace(tmp, output_dir)
        else:
            for name in sorted(os.listdir(tmp)):
                os.replace(tmp / name, output_dir / name)
            tmp.rmdir()
    except OSError as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        raise FrontexError(f"{output_dir}: writing the calibration failed ({exc.strerror or exc}); "
                           "nothing was written there. Check the folder's permissions and free space, "
                           "or choose another -o/--output.") from None
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return output_dir


def calibration_inputs(result: "CalibrationResult") -> dict[str, Path]:
    """What a calibration read (for the output-folder rule): the correspondences file and photos."""
    inputs: dict[str, Path] = {"correspondences file": Path(result.correspondences.source)}
    for photo in result.correspondences.photos:
        if photo.image_path is not None:
            inputs[f"photo {photo.name}"] = Path(photo.image_path)
    return inputs
