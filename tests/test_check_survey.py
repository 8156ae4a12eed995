"""The check on the survey of issue 10, with bad photos: none may spoil the verdict on the others.

The scene (``check.synthetic.make_survey_check_scene``): 10 photos of 1600 x 1200 around a
building, three cameras (two with lens distortion; the COLMAP model has the true OPENCV cameras),
6-18 marks per photo, 0.5 px clicks, COLMAP pose noise 0.02 deg and 1 cm. Perturbed: 1 photo
(focal +10 %), or 3 (focal +10 %, rotation 3 deg, principal point 60 px), drawn per seed; the
pose noise of the other photos is the same as in the unperturbed scene.

The seeds are scenes where the check before issue 10 called a good control point an outlier
(0, 2, 7, 14) or let the bad photos raise the good photos' RMS by 30-120 % (4). Over 40 seeds
(benchmarks/bench_check_survey.py) the new check flagged exactly the perturbed photos and no good
point in every scene.
"""

from __future__ import annotations

import numpy as np
import pytest

from frontex_sfm.check import check
from frontex_sfm.check.synthetic import make_survey_check_scene

SEEDS = (0, 2, 4, 7, 14)


def _cases(seed: int) -> dict[str, dict]:
    a, b, c = (int(i) for i in np.random.default_rng([seed, 99]).choice(10, 3, replace=False))
    return {"1 bad": {"wrong_focal": {a: 1.1}},
            "3 bad": {"wrong_focal": {a: 1.1}, "wrong_rotation": {b: 3.0}, "wrong_principal_point": {c: 60.0}}}


@pytest.mark.parametrize("seed", SEEDS)
def test_bad_photos_do_not_spoil_the_good_ones(seed):
    clean = make_survey_check_scene(seed)
    base = check(clean.reconstruction, clean.correspondences())
    assert all(p.verdict == "ok" for p in base.photos) and not base.outliers
    base_rms = {p.name: p.figures["rms_px"] for p in base.photos}
    for case in _cases(seed).values():
        scene = make_survey_check_scene(seed, **case)
        result = check(scene.reconstruction, scene.correspondences())
        flagged = sorted(p.name for p in result.photos if p.verdict != "ok")
        assert flagged == sorted(scene.faulty) == sorted(result.failed)
        assert result.outliers == []                          # no good point is an outlier
        assert result.excluded_photos == sorted(scene.faulty)
        good = [p for p in result.photos if p.name not in scene.faulty]
        ratio = np.array([p.figures["rms_px"] / base_rms[p.name] for p in good])
        pooled = np.sqrt(np.mean([p.figures["rms_px"] ** 2 for p in good])
                         / np.mean([base_rms[p.name] ** 2 for p in good]))
        # The frame without the bad photos rests on 7-9 photos instead of 10: its own noise
        # (pose noise 0.02 deg / 1 cm) moves a single good photo's RMS (a few marks, ~1 px) by
        # 5-22 % in these scenes (over 12 scenes of the benchmark: median of the worst photo 12 %,
        # worst 50 %); pooled over the good photos it stays within 3 % (every scene of 40).
        assert pooled < 1.2 and ratio.max() < 1.3, (ratio, pooled)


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
