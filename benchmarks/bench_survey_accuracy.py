"""Accuracy of ``frontex calibrate`` on the survey scene of issue 10, against the truth.

    python benchmarks/bench_survey_accuracy.py [--seeds 10] [--model auto] [--share-by-camera]
        [--option KEY=VALUE ...]

The scene (``calibration.synthetic.survey_scene``): a 10 m building, 10 photos of 1600 x 1200 from
3 physical cameras (one with OPENCV-like distortion, one with mild radial distortion, one
pinhole), 6-18 control points per photo, 0.5 px click noise. Prints, per seed and as medians over
all photos of all seeds: rotation error (deg), principal point error (px), focal error (%),
control-point RMS (px), the number of photos that could not be calibrated, and CPU seconds.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from frontex_sfm.calibration import calibrate
from frontex_sfm.calibration.synthetic import survey_scene
from frontex_sfm.errors import FrontexError


def _rot_deg(A, B):
    return float(np.degrees(np.arccos(np.clip((np.trace(A @ B.T) - 1) / 2, -1, 1))))


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def measure(seed: int, options: dict, share_by_camera: bool) -> tuple[list[dict], int]:
    scene = survey_scene(seed)
    corr = scene.correspondences(with_cameras=share_by_camera)
    try:
        result = calibrate(corr, **options)
    except FrontexError as exc:
        return [], len(str(exc).split("\n  - ")) - 1
    truth = {v.name: v for v in scene.true_views}
    rows = []
    for p in result.photos:
        t = truth[p.name]
        K, Kt = p.view.K, t.K
        rows.append({"rot": _rot_deg(p.view.R, t.R),
                     "pp": float(np.hypot(K[0, 2] - Kt[0, 2], K[1, 2] - Kt[1, 2])),
                     "focal": float(100 * abs(0.5 * (K[0, 0] + K[1, 1]) / (0.5 * (Kt[0, 0] + Kt[1, 1])) - 1)),
                     "rms": p.rms_px, "model": p.model, "n": p.num_points})
    return rows, len(getattr(result, "failed", []) or [])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--model", default=None, help="camera_model option (default: the default)")
    parser.add_argument("--share-by-camera", action="store_true",
                        help="group the photos by their true camera (the 'camera' key)")
    parser.add_argument("--option", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()
    options: dict = {}
    if args.model:
        options["camera_model"] = args.model
    for item in args.option:
        key, value = item.split("=", 1)
        options[key] = {"true": True, "false": False}.get(value.lower(), value)
    all_rows, failed = [], 0
    cpu0, wall0 = _cpu(), time.perf_counter()
    for seed in range(args.seeds):
        rows, nfail = measure(seed, options, args.share_by_camera)
        failed += nfail
        all_rows += rows
        if rows:
            print(f"seed {seed}: {len(rows)} photos, {nfail} failed; median rot "
                  f"{np.median([r['rot'] for r in rows]):.3f} deg, pp {np.median([r['pp'] for r in rows]):.1f} px, "
                  f"focal {np.median([r['focal'] for r in rows]):.2f} %, models "
                  f"{','.join(sorted({r['model'] for r in rows}))}")
        else:
            print(f"seed {seed}: nothing calibrated ({nfail} photo(s) refused)")
    cpu, wall = _cpu() - cpu0, time.perf_counter() - wall0
    if all_rows:
        med = {k: float(np.median([r[k] for r in all_rows])) for k in ("rot", "pp", "focal", "rms")}
        p90 = {k: float(np.percentile([r[k] for r in all_rows], 90)) for k in ("rot", "pp", "focal")}
        print(f"ALL {len(all_rows)} photos ({failed} not calibrated): median rotation {med['rot']:.3f} deg "
              f"(90%: {p90['rot']:.3f}), principal point {med['pp']:.1f} px (90%: {p90['pp']:.1f}), "
              f"focal {med['focal']:.2f} % (90%: {p90['focal']:.2f}), RMS {med['rms']:.2f} px")
    print(f"cpu {cpu:.1f} s, wall {wall:.1f} s")


if __name__ == "__main__":
    main()
