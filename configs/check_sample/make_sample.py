"""Regenerate the check sample: a small synthetic COLMAP model in an arbitrary similarity frame,
and the control points (survey frame, metres) marked in its photos with 0.5 px click noise.

    python configs/check_sample/make_sample.py

Writes ``sparse/`` (COLMAP binary model, 8 photos of a 10 m x 6 m block, SIMPLE_RADIAL cameras),
``control.yaml`` and ``truth.json`` (what the check should find) next to this script. Deliberate
faults, so that the report has something to show: photo IMG_003.jpg has a 10% wrong focal length
in the COLMAP model, and control point P05 has a 0.4 m typing error in Y. Expect
``frontex check`` to fail IMG_003.jpg (exit status 1) and flag P05 as an outlier.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from frontex_sfm.check.synthetic import make_check_scene

HERE = Path(__file__).resolve().parent


def main() -> None:
    scene = make_check_scene(seed=7, n_photos=8, model="SIMPLE_RADIAL", wrong_focal={2: 1.1},
                             few_points={6: 5}, mistype={"P05": np.array([0.0, 0.4, 0.0])},
                             n_sparse_points=30)
    # Write everything into a temporary folder first, then move into place.
    tmp = Path(tempfile.mkdtemp(prefix=".sample-", dir=HERE))
    try:
        (tmp / "sparse").mkdir()
        scene.reconstruction.write(str(tmp / "sparse"))
        (tmp / "control.yaml").write_text(scene.control_yaml(), encoding="utf-8")
        sim = scene.colmap_from_control.inverse()  # control_from_colmap
        truth = {
            "faulty_photos": scene.faulty,
            "mistyped_points": scene.mistyped,
            "control_from_colmap": {"scale": float(sim.scale), "matrix": np.asarray(sim.matrix()).tolist()},
        }
        (tmp / "truth.json").write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")
        if (HERE / "sparse").exists():
            shutil.rmtree(HERE / "sparse")
        os.replace(tmp / "sparse", HERE / "sparse")
        for name in ("control.yaml", "truth.json"):
            os.replace(tmp / name, HERE / name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    print(f"wrote {HERE / 'sparse'}, {HERE / 'control.yaml'}, {HERE / 'truth.json'}")


if __name__ == "__main__":
    main()
