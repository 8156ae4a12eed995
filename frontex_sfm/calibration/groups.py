"""Photos that share a camera: grouped by their ``camera`` key (or all, with ``share_camera``),
refined together (one set of intrinsics, a pose per photo; shared.py) and written as one COLMAP
camera.

Each photo is first calibrated on its own (calibrate.py: its DLT, its outliers dropped in robust
mode, its own model); the joint refinement starts from those poses and from the median of the
photos' focal lengths and principal points, over the points each photo kept. With
``camera_model: auto`` the candidates follow the group's points (all photos' together: the lens
is the same, so their clicks cover its field together), judged by the joint fit's leave-one-out
error, as for a single photo.
"""

from __future__ import annotations

import numpy as np

from ..cameras.correspondences import Correspondences
from ..config.options import CalibrateOptions
from ..errors import FrontexError
from ..progress import log
from .photo import (CRITERION, PhotoCalibration, PhotoFailure, SharedCamera, _ids_text,
                        _photo_result, convert_params, principal_point_prior)
from .model_choice import candidates, loo_rms, pick, spread
from .refine import Refinement
from .shared import SharedRefinement, refine_shared

#: The camera name of ``share_camera`` (all photos, one camera).
ALL_PHOTOS = "all"


def camera_groups(corr: Correspondences, options: CalibrateOptions,
                  sizes: dict[str, tuple[int, int]]) -> dict[str, list[str]]:
    """Camera name -> names (as in the file) of its photos, file order. Photos without a
    ``camera`` are in no group (each its own camera), unless ``share_camera``.

    Raises:
        FrontexError: photos of one camera with different sizes (naming them).
    """
    groups: dict[str, list[str]] = {}
    for photo in corr.photos:
        key = ALL_PHOTOS if options.share_camera else photo.camera
        if key is not None:
            groups.setdefault(key, []).append(photo.name)
    for key, names in groups.items():
        known = {n: sizes[n] for n in names if n in sizes}
        if len(set(known.values())) > 1:
            shown = ", ".join(f"{n} ({w} x {h})" for n, (w, h) in list(known.items())[:6])
            what = "--share-camera puts all photos on one camera" if key == ALL_PHOTOS else \
                f"photos with camera {key!r} share one camera"
            raise FrontexError(
                f"{corr.source}: {what}, but they differ in size: {shown}. A camera has one "
                "image size: give photos of another camera (or cropped or rotated photos) their "
                "own 'camera' name" + (" and drop --share-camera." if key == ALL_PHOTOS else "."))
    return groups


def refine_groups(photos: list[PhotoCalibration], groups: dict[str, list[str]],
                  corr: Correspondences, options: CalibrateOptions
                  ) -> tuple[list[PhotoCalibration], list[SharedCamera], list[PhotoFailure]]:
    """Replace the per-photo results of grouped photos by their joint refinement.

    Returns (photos, file order; the COLMAP cameras; photos that failed in a joint fit).
    """
    by_source = {p.source_name or p.name: p for p in photos}
    replaced: dict[str, PhotoCalibration] = {}
    cameras: dict[int, SharedCamera] = {}
    failures: list[PhotoFailure] = []
    for key, names in groups.items():
        members = [by_source[n] for n in names if n in by_source]
        if not members:
            continue
        if len(members) == 1:
            only = members[0]
            only.camera = key
            cameras[only.camera_id] = _camera_entry(key, [only])
            continue
        done, lost = _refine_group(key, members, corr, options)
        failures += lost
        for p in done:
            replaced[p.source_name or p.name] = p
        if done:
            cameras[done[0].camera_id] = _camera_entry(key, done)
    out = []
    lost_names = {f.name for f in failures}
    for p in photos:
        source = p.source_name or p.name
        if source in lost_names:
            continue
        q = replaced.get(source, p)
        out.append(q)
        if q.camera is None:
            cameras[q.camera_id] = _camera_entry(None, [q])
    return out, [cameras[k] for k in sorted(cameras)], failures


def _camera_entry(name: str | None, members: list[PhotoCalibration]) -> SharedCamera:
    first = members[0]
    return SharedCamera(camera_id=first.camera_id, name=name, photos=[p.name for p in members],
                        model=first.model, params=first.params, param_std=first.param_std,
                        model_choice=first.model_choice, sigma_px=first.noise_sigma_px,
                        principal_point_prior_px=first.principal_point_prior_px)


def _member_data(corr: Correspondences, member: PhotoCalibration):
    photo = corr.photo(member.source_name or member.name)
    ids, X, uv = corr.arrays(photo)
    keep = np.array([i in set(member.used_ids) for i in ids], dtype=bool)
    return ids, X, uv, keep


def _refine_group(key: str, members: list[PhotoCalibration], corr: Correspondences,
                  options: CalibrateOptions) -> tuple[list[PhotoCalibration], list[PhotoFailure]]:
    """Joint fit of one camera's photos; a photo whose points fall behind its camera in the joint
    fit is left out (listed) and the rest refitted."""
    failures: list[PhotoFailure] = []
    while len(members) >= 2:
        try:
            return _joint(key, members, corr, options), failures
        except _BehindError as exc:
            failures.append(PhotoFailure(exc.member.source_name or exc.member.name, str(exc)))
            log.warning("camera %s: %s", key, exc)
            members = [m for m in members if m is not exc.member]
    if members:
        members[0].camera = key
    return members, failures


class _BehindError(FrontexError):
    def __init__(self, message: str, member: PhotoCalibration):
        super().__init__(message)
        self.member = member


def _joint(key: str, members: list[PhotoCalibration], corr: Correspondences,
           options: CalibrateOptions) -> list[PhotoCalibration]:
    data = [_member_data(corr, m) for m in members]
    photos = [(X[keep], uv[keep]) for _, X, uv, keep in data]
    n_points = sum(len(X) for X, _ in photos)
    width, height = members[0].view.width, members[0].view.height
    prior = principal_point_prior(options, n_points, width, height)
    spread_ = spread(np.vstack([uv for _, uv in photos]), width, height)
    requested = options.camera_model
    models, skipped = candidates(n_points, spread_) if requested == "auto" else ([requested], {})
    K = np.median(np.stack([m.view.K for m in members]), axis=0)
    previous = ("PINHOLE", np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]]),
                [(m.view.R, m.view.t) for m in members])
    fits: dict[str, SharedRefinement] = {}
    behind: dict[str, _BehindError] = {}
    for model in models:
        fit = refine_shared(photos, model, start_params=convert_params(previous[0], previous[1], model),
                            start_poses=previous[2], prior=prior)
        bad = [(m, np.flatnonzero(~(d > 0))) for m, d in zip(members, fit.depths)]
        bad = [(m, idx) for m, idx in bad if len(idx)]
        if bad:
            m, idx = bad[0]
            ids = [m.used_ids[i] for i in idx]
            behind[model] = _BehindError(
                f"photo {m.name!r}: point(s) {_ids_text(ids)} are behind its camera when refined "
                f"together with the other photos of camera {key!r} ({model}); the photo does not "
                "fit that camera (another camera or lens, or wrong points).", m)
            continue
        fits[model] = fit
        previous = (model, fit.params, fit.poses)
    if not fits:
        raise behind[models[0]]
    scores = {m: loo_rms(f.jacobian, f.all_residuals, n_points) for m, f in fits.items()}
    chosen = pick(scores)
    fit = fits[chosen]
    choice = {"requested": requested, "chosen": chosen, "criterion": CRITERION,
              "loo_rms_px": {m: (s if np.isfinite(s) else None) for m, s in scores.items()},
              "skipped": skipped, "failed": {m: str(e) for m, e in behind.items()},
              "spread": spread_.to_json(), "shared_by": [m.name for m in members]}
    camera_id = members[0].camera_id
    out = []
    for member, (ids, X, uv, keep), (R, t) in zip(members, data, fit.poses):
        ref = Refinement(model=chosen, params=fit.params, R=R, t=t, residuals=np.zeros((0, 2)),
                         depths=np.zeros(0))
        p = _photo_result(member.name, X, uv, ids, keep, member.dropped, ref, member.linear,
                          width, height, member.view.image_path, member.view.image_id, camera_id,
                          sigma=fit.sigma_px, param_std=fit.param_std)
        p.model_choice = choice
        p.principal_point_prior_px = prior.sigma_px if prior is not None else None
        p.camera = key
        p.source_name = member.source_name
        out.append(p)
    log.info("camera %s: %s shared by %d photos (%d points), RMS %.2f px", key, chosen, len(out),
             n_points, float(np.sqrt(np.mean(np.sum(fit.all_residuals**2, axis=1)))))
    return out
