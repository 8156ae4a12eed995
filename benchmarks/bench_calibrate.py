"""Benchmark: calibrate 200 synthetic photos of 50 control points each (0.5 px click noise).

    python benchmarks/bench_calibrate.py [--photos 200] [--points 50] [--model PINHOLE] [--robust]

Prints the time per photo for the whole calibration (DLT, decomposition, refinement, checks) and,
separately, for the DLT + decomposition alone, plus the mean focal error against the truth.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from frontex_sfm.calibration import calibrate_photo, decompose_projection, dlt_projection
from frontex_sfm.calibration.synthetic import random_camera, random_points
from frontex_sfm.config.options import CalibrateOptions


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--photos", type=int, default=200)
    parser.add_argument("--points", type=int, default=50)
    parser.add_argument("--model", default="PINHOLE")
    parser.add_argument("--robust", action="store_true")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    data = []
    for _ in range(args.photos):
        cam = random_camera(rng)
        X = random_points(rng, cam, args.points)
        data.append((cam, X, cam.project(X) + rng.normal(0, 0.5, (args.points, 2))))
    options = CalibrateOptions(camera_model=args.model, robust=args.robust)

    start = time.perf_counter()
    for cam, X, uv in data:
        decompose_projection(dlt_projection(X, uv), X)
    t_dlt = time.perf_counter() - start

    start = time.perf_counter()
    results = [calibrate_photo(X, uv, cam.width, cam.height, options=options) for cam, X, uv in data]
    t_all = time.perf_counter() - start

    focal = np.mean([abs(r.view.K[0, 0] / cam.K[0, 0] - 1) for r, (cam, _, _) in zip(results, data)])
    rms = np.mean([r.rms_px for r in results])
    print(f"{args.photos} photos x {args.points} points, model {args.model}"
          f"{' (robust)' if args.robust else ''}")
    print(f"  DLT + decomposition : {1e3 * t_dlt / args.photos:7.3f} ms/photo")
    print(f"  full calibration    : {1e3 * t_all / args.photos:7.3f} ms/photo "
          f"({t_all:.2f} s in all)")
    print(f"  mean RMS {rms:.3f} px, mean |fx error| {100 * focal:.3f} %")


if __name__ == "__main__":
    main()
