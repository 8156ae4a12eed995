"""The check on the survey of issue 10, with bad photos: none may spoil the verdict on the others.

The scene (``check.synthetic.make_survey_check_scene``): 10 photos of 1600 x 1200 around a
building, three cameras (two with lens distortion; the COLMAP model has the true OPENCV cameras),
6-18 marks per photo, 0.5 px clicks. Perturbed: 1 photo (focal +10 %), or 3 (focal +10 %, rotation
3 deg, principal point 60 px), drawn per seed; the pose noise of the other photos is the same as in
the unperturbed scene.

Two bars for "the good photos' RMS", both failed by a check that lets the bad photos take part:

* Against the unperturbed run, each good photo within 20 % (the issue's bar), with COLMAP poses as
  good as the issue's (``ISSUE_POSE_NOISE``, 0.005 deg / 2.5 mm: good photos at 0.4-1.2 px RMS,
  click noise dominating). Over 80 scenes (benchmarks/bench_check_survey.py --seeds 80
  --rotation-noise-deg 0.005 --centre-noise-m 0.0025) every good photo stayed within 20 % with 1
  and with 3 bad photos (worst 17 %).
* Against the same model with the bad photos deleted, each good photo within 1 %: the figure a
  check the bad photos cannot influence gives (this check's: the same to the last bit). With 3
  photos gone the frame rests on 7 photos' marks instead of 10, and with the larger pose noise of
  ``POSE_NOISE`` (0.02 deg / 1 cm, good photos at 0.5-2.7 px RMS, pose noise dominating) that loss
  alone moves a good photo's RMS by up to 44 % against the unperturbed run (40 scenes: within
  20 % in 34 with 1 photo deleted, 20 with 3); other weightings of the frame's fit (per photo
  instead of per mark) did no better. So there the bar against the unperturbed run is pooled
  over the good photos. Keeping the bad photos in the frame under the robust loss instead (one
  round, no exclusion) puts some good photo 1.3-33 % off the deleted-model figure in every seed
  and case below (and 25-38 % off the unperturbed figure in seeds 4 and 6 at the issue's noise).

The seeds: the check before issue 10 (through control files, seeds 0-11) called a good control
point an outlier in seeds 0, 2, 6, 7 or let the bad photos move a good photo's RMS by more than
20 % in 0, 3, 4, 7 at the issue's pose noise, and called a good point an outlier in 0, 2, 7, 14 or
moved good photos' RMS by 30-120 % in 4 at the larger noise.
"""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm.check import check
from frontex_sfm.check.synthetic import make_survey_check_scene

SEEDS = (0, 2, 4, 7, 14)
ISSUE_SEEDS = (0, 3, 4, 6, 7)
#: COLMAP pose noise (rotation deg, centre m) as good as the issue's, and 4 times larger.
ISSUE_POSE_NOISE = {"rotation_noise_deg": 0.005, "centre_noise_m": 0.0025}
POSE_NOISE = {"rotation_noise_deg": 0.02, "centre_noise_m": 0.01}


def _cases(seed: int) -> dict[str, dict]:
    a, b, c = (int(i) for i in np.random.default_rng([seed, 99]).choice(10, 3, replace=False))
    return {"1 bad": {"wrong_focal": {a: 1.1}},
            "3 bad": {"wrong_focal": {a: 1.1}, "wrong_rotation": {b: 3.0}, "wrong_principal_point": {c: 60.0}}}


def _rms(result) -> dict[str, float]:
    return {p.name: p.figures["rms_px"] for p in result.photos}


def _check_bad_photos(seed: int, noise: dict) -> dict[str, dict]:
    """Per case: the perturbed run's good photos' RMS over the unperturbed run's, and over the
    run with the bad photos deleted; asserts the verdicts and the outliers."""
    clean = make_survey_check_scene(seed, **noise)
    base = check(clean.reconstruction, clean.correspondences())
    assert all(p.verdict == "ok" for p in base.photos) and not base.outliers
    out = {}
    for name, case in _cases(seed).items():
        scene = make_survey_check_scene(seed, **case, **noise)
        result = check(scene.reconstruction, scene.correspondences())
        flagged = sorted(p.name for p in result.photos if p.verdict != "ok")
        assert flagged == sorted(scene.faulty) == sorted(result.failed), name
        assert result.outliers == [], name                    # no good point is an outlier
        assert result.excluded_photos == sorted(scene.faulty), name
        deleted = check(*clean.without_photos(set(scene.faulty)))
        assert sorted(p.name for p in deleted.photos) == sorted(set(_rms(base)) - set(scene.faulty))
        rms, base_rms, del_rms = _rms(result), _rms(base), _rms(deleted)
        good = sorted(del_rms)
        out[name] = {"vs_clean": np.array([rms[n] / base_rms[n] for n in good]),
                     "vs_deleted": np.array([rms[n] / del_rms[n] for n in good]),
                     "pooled": float(np.sqrt(np.mean([rms[n] ** 2 for n in good])
                                             / np.mean([base_rms[n] ** 2 for n in good])))}
    return out


@pytest.mark.parametrize("seed", ISSUE_SEEDS)
def test_bad_photos_do_not_spoil_the_good_ones(seed):
    """The issue's bar: each good photo's RMS within 20 % of its RMS in the unperturbed run."""
    for name, r in _check_bad_photos(seed, ISSUE_POSE_NOISE).items():
        assert np.all(np.abs(r["vs_clean"] - 1.0) < 0.2), (name, r["vs_clean"])
        assert np.all(np.abs(r["vs_deleted"] - 1.0) < 0.01), (name, r["vs_deleted"])


@pytest.mark.parametrize("seed", SEEDS)
def test_bad_photos_count_as_deleted_with_larger_pose_noise(seed):
    """Each good photo's RMS as if the bad photos were deleted from the model (within 1 %), and
    pooled over the good photos within 20 % of the unperturbed run (over 40 scenes: 0.85-1.01)."""
    for name, r in _check_bad_photos(seed, POSE_NOISE).items():
        assert np.all(np.abs(r["vs_deleted"] - 1.0) < 0.01), (name, r["vs_deleted"])
        assert abs(r["pooled"] - 1.0) < 0.2, (name, r["pooled"])


def test_leave_one_out_judges_every_photo_without_it():
    scene = make_survey_check_scene(4, **_cases(4)["3 bad"])
    result = check(scene.reconstruction, scene.correspondences(), leave_one_out=True)
    assert sorted(result.failed) == sorted(scene.faulty) and not result.outliers
    for p in result.photos:     # a good photo's frame: the 7 good photos but itself
        assert p.figures["frame_photos"] == (7 if p.name in scene.faulty else 6)


def test_a_photo_whose_few_marks_defeat_its_own_dlt_is_not_suspicious(tmp_path):
    """Seed 4 with 3 bad photos, through files (marks rounded to 0.01 px, coordinates to 1 mm):
    IMG_010.jpg has 6 marks, from which the DLT puts points behind its camera. That says nothing
    about the COLMAP camera (it reprojects the marks to ~1 px): a note, not "suspicious"."""
    from frontex_sfm.cameras.correspondences import load_correspondences

    scene = make_survey_check_scene(4, **_cases(4)["3 bad"])
    control = tmp_path / "control.yaml"
    control.write_text(scene.control_yaml(), encoding="utf-8")
    result = check(scene.reconstruction, load_correspondences(control))
    assert sorted(p.name for p in result.photos if p.verdict != "ok") == sorted(scene.faulty)
    few = result.photo("IMG_010.jpg")
    assert few.figures["n_used"] == 6 and few.figures["rms_px"] < 2.0
    assert "DLT not usable" in few.figures.get("dlt_note", "") or few.notes
