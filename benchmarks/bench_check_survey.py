"""Verdicts of ``frontex check`` on the survey scene of issue 10, with perturbed photos.

    python benchmarks/bench_check_survey.py [--seeds 8] [--rotation-noise-deg 0.02] [--centre-noise-m 0.01]

The scene (``check.synthetic.make_survey_check_scene``): 10 photos of 1600 x 1200 around a
building, three physical cameras (two with lens distortion), 6-18 marks per photo, 0.5 px click
noise, small COLMAP pose noise. Cases: unperturbed; 1 perturbed photo (focal +10 %); 2 (and rotation 3 deg); 3
(and principal point 60 px), the perturbed photos drawn per seed. Per case and seed it prints the photos
flagged (suspicious or failed) against the perturbed ones, the good control points called
outliers, the largest ratio of a good photo's RMS to its RMS in the unperturbed run, and the
pooled ratio (sqrt of mean RMS^2 over the good photos, perturbed over unperturbed). "deleted": the
same figures for the unperturbed model with the perturbed photos deleted (what the good photos can
get without the bad photos' marks), and the largest |ratio - 1| of a good photo's RMS in the
perturbed run to its RMS with the bad photos deleted (0: the bad photos have no influence).
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from frontex_sfm.check import check
from frontex_sfm.check.synthetic import make_survey_check_scene
from frontex_sfm.errors import FrontexError

def cases(seed: int) -> dict[str, dict]:
    """The perturbed photos differ from seed to seed (drawn from the seed)."""
    a, b, c = (int(i) for i in np.random.default_rng([seed, 99]).choice(10, 3, replace=False))
    return {
        "none": {},
        "1 bad": {"wrong_focal": {a: 1.1}},
        "2 bad": {"wrong_focal": {a: 1.1}, "wrong_rotation": {b: 3.0}},
        "3 bad": {"wrong_focal": {a: 1.1}, "wrong_rotation": {b: 3.0}, "wrong_principal_point": {c: 60.0}},
    }


def run(seed: int, case: dict, noise: dict):
    scene = make_survey_check_scene(seed, **case, **noise)
    return scene, check(scene.reconstruction, scene.correspondences())


def run_deleted(seed: int, names: set[str], noise: dict):
    """The check of the unperturbed model with the photos ``names`` deleted (model and marks)."""
    return check(*make_survey_check_scene(seed, **noise).without_photos(names))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--rotation-noise-deg", type=float, default=0.02,
                        help="COLMAP pose noise, rotation per axis (the test's larger noise; the issue's: 0.005)")
    parser.add_argument("--centre-noise-m", type=float, default=0.01,
                        help="COLMAP pose noise, centre per axis (the test's larger noise; the issue's: 0.0025)")
    args = parser.parse_args()
    noise = {"rotation_noise_deg": args.rotation_noise_deg, "centre_noise_m": args.centre_noise_m}
    cpu0, wall0 = resource.getrusage(resource.RUSAGE_SELF), time.perf_counter()
    totals = {c: {"exact": 0, "extra": 0, "missed": 0, "outliers": 0, "ratio": [], "pooled": [],
                  "within": 0, "del_within": 0, "del_ratio": [], "vs_deleted": []}
              for c in cases(0)}
    for seed in range(args.seeds):
        try:
            _, base = run(seed, {}, noise)
        except FrontexError as exc:
            print(f"seed {seed}: unperturbed check refused: {exc}")
            continue
        base_rms = {p.name: p.figures.get("rms_px") for p in base.photos}
        for cname, case in cases(seed).items():
            try:
                scene, result = run(seed, case, noise)
            except FrontexError as exc:
                print(f"seed {seed} {cname}: refused: {str(exc)[:200]}")
                continue
            flagged = sorted(p.name for p in result.photos if p.verdict != "ok")
            bad = sorted(scene.faulty)
            good_ratio = [p.figures["rms_px"] / base_rms[p.name] for p in result.photos
                          if p.name not in scene.faulty and p.figures.get("rms_px") and base_rms.get(p.name)]
            t = totals[cname]
            t["exact"] += flagged == bad
            t["extra"] += len(set(flagged) - set(bad))
            t["missed"] += len(set(bad) - set(flagged))
            t["outliers"] += len(result.outliers)
            t["ratio"].append(max(good_ratio) if good_ratio else np.nan)
            good = [p for p in result.photos if p.name not in scene.faulty and p.figures.get("rms_px")
                    and base_rms.get(p.name)]
            t["pooled"].append(float(np.sqrt(np.mean([p.figures["rms_px"] ** 2 for p in good])
                                             / np.mean([base_rms[p.name] ** 2 for p in good]))))
            rms = {p.name: p.figures["rms_px"] for p in good}
            t["within"] += all(abs(rms[n] / base_rms[n] - 1.0) < 0.2 for n in rms)
            if scene.faulty:
                deleted = {p.name: p.figures["rms_px"] for p in run_deleted(seed, set(scene.faulty), noise).photos}
                dev = [abs(deleted[n] / base_rms[n] - 1.0) for n in rms]
                t["del_ratio"].append(max(dev))
                t["del_within"] += max(dev) < 0.2
                t["vs_deleted"].append(max(abs(rms[n] / deleted[n] - 1.0) for n in rms))
            verdicts = {p.name: p.verdict for p in result.photos}
            print(f"seed {seed} {cname:5s}: flagged {flagged} (perturbed {bad}); extra: "
                  f"{[(n, verdicts[n]) for n in sorted(set(flagged) - set(bad))]}; outliers {result.outliers}; "
                  f"max good RMS ratio {t['ratio'][-1]:.2f}, pooled {t['pooled'][-1]:.2f}")
    for cname, t in totals.items():
        print(f"{cname:5s}: exactly the perturbed flagged in {t['exact']}/{len(t['ratio'])} runs; "
              f"{t['extra']} good photos flagged, {t['missed']} perturbed missed, {t['outliers']} "
              f"good points called outliers; median of the max good-RMS ratio "
              f"{np.nanmedian(t['ratio']):.2f} (worst {np.nanmax(t['ratio']):.2f}); pooled ratio median "
              f"{np.median(t['pooled']):.2f} (worst {max(t['pooled']):.2f}); every good photo within "
              f"20 % in {t['within']}/{len(t['ratio'])}")
        if t["del_ratio"]:
            print(f"       deleted instead: every good photo within 20 % in {t['del_within']}/"
                  f"{len(t['del_ratio'])} (worst |ratio - 1| {max(t['del_ratio']):.2f}); perturbed vs "
                  f"deleted: worst |ratio - 1| {max(t['vs_deleted']):.2g}")
    cpu1 = resource.getrusage(resource.RUSAGE_SELF)
    print(f"cpu {cpu1.ru_utime + cpu1.ru_stime - cpu0.ru_utime - cpu0.ru_stime:.1f} s, "
          f"wall {time.perf_counter() - wall0:.1f} s")


if __name__ == "__main__":
    main()
