"""Regenerate the calibration sample: a house-shaped CAD model, four photos' worth of control-point
clicks with realistic click noise, in YAML and CSV, plus the ground-truth cameras.

    python configs/calibrate_sample/generate.py

Deterministic (fixed seed). The house is 8 m x 6 m, walls 5 m high, a gable roof with its ridge at
7.5 m; world frame: X east, Y north, Z up, metres. A control point appears in a photo when one of
the faces it lies on faces the camera (the house is convex, so nothing else can hide it) and its
pixel falls inside the photo.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
SEED = 20240501
CLICK_NOISE_PX = 0.8  # std per coordinate; clicks are then rounded to 0.1 px like a zoomed viewer

VERTICES = np.array([
    [0, 0, 0], [8, 0, 0], [8, 6, 0], [0, 6, 0],          # ground corners
    [0, 0, 5], [8, 0, 5], [8, 6, 5], [0, 6, 5],          # eaves
    [0, 3, 7.5], [8, 3, 7.5],                            # ridge ends
], dtype=float)
# Faces as vertex loops (convex polygons), triangulated as fans below.
FACES = [
    [0, 3, 2, 1],        # ground
    [0, 1, 5, 4],        # south wall (y = 0)
    [2, 3, 7, 6],        # north wall (y = 6)
    [3, 0, 4, 8, 7],     # west gable (x = 0)
    [1, 2, 6, 9, 5],     # east gable (x = 8)
    [4, 5, 9, 8],        # south roof
    [6, 7, 8, 9],        # north roof
]

CONTROL = {
    # corners of the house
    "C1": [0, 0, 0], "C2": [8, 0, 0], "C3": [8, 6, 0], "C4": [0, 6, 0],
    "E1": [0, 0, 5], "E2": [8, 0, 5], "E3": [8, 6, 5], "E4": [0, 6, 5],
    "R1": [0, 3, 7.5], "R2": [8, 3, 7.5],
    # south facade: door and window corners
    "D1": [3.5, 0, 0], "D2": [4.5, 0, 0], "D3": [4.5, 0, 2.2], "D4": [3.5, 0, 2.2],
    "W1": [1.0, 0, 1.2], "W2": [2.5, 0, 2.4], "W3": [5.5, 0, 1.2], "W4": [7.0, 0, 2.4],
    "W5": [1.0, 0, 3.2], "W6": [7.0, 0, 4.2],
    # gables, north wall, skylights on the south roof
    "G1": [8, 2.0, 1.5], "G2": [8, 4.0, 3.0], "G3": [8, 3.0, 6.0],
    "G4": [0, 2.5, 2.0], "G5": [0, 3.0, 6.0],
    "N1": [2.0, 6, 1.5], "N2": [6.0, 6, 3.5],
    "S1": [2.0, 1.5, 6.25], "S2": [6.0, 1.5, 6.25],
}

# Photos: camera centre, target, camera (model PINHOLE, size, focal, principal point).
PHOTOS = [
    ("photos/IMG_0101.jpg", [-6.0, -14.0, 1.7], [4.0, 3.0, 3.2], (6000, 4000, 4410.0, 4410.0, 3012.4, 1990.7)),
    ("photos/IMG_0102.jpg", [14.0, -12.0, 1.6], [4.0, 3.0, 3.0], (6000, 4000, 4410.0, 4410.0, 3012.4, 1990.7)),
    ("photos/IMG_0103.jpg", [18.0, 14.0, 2.5], [4.0, 3.0, 3.5], (4032, 3024, 3120.0, 3120.0, 2010.2, 1518.9)),
    ("photos/IMG_0104.jpg", [4.5, -18.0, 9.0], [4.0, 3.0, 3.0], (4032, 3024, 3120.0, 3120.0, 2010.2, 1518.9)),
]


def look_at(centre, target):
    """cam_from_world R, t for a camera at centre looking at target, image v down = world -Z."""
    centre, target = np.asarray(centre, float), np.asarray(target, float)
    z = target - centre
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    R = np.vstack([x, y, z])
    return R, -R @ centre


def face_planes():
    planes = []
    inside = VERTICES.mean(axis=0)
    for loop in FACES:
        p = VERTICES[loop]
        n = np.cross(p[1] - p[0], p[2] - p[0])
        n /= np.linalg.norm(n)
        if n @ (p[0] - inside) < 0:
            n = -n
        planes.append((n, float(n @ p[0])))
    return planes


def triangles():
    inside = VERTICES.mean(axis=0)
    tris = []
    for loop in FACES:
        for i in range(1, len(loop) - 1):
            tri = [loop[0], loop[i], loop[i + 1]]
            a, b, c = VERTICES[tri]
            if np.cross(b - a, c - a) @ (a - inside) < 0:  # counter-clockwise seen from outside
                tri = [tri[0], tri[2], tri[1]]
            tris.append(tri)
    return tris


def main() -> None:
    rng = np.random.default_rng(SEED)
    planes = face_planes()
    ids = list(CONTROL)
    X = np.array([CONTROL[i] for i in ids], dtype=float)
    photos, truth = [], []
    for name, centre, target, (w, h, fx, fy, cx, cy) in PHOTOS:
        R, t = look_at(centre, target)
        visible = np.zeros(len(X), dtype=bool)
        for n, d in planes:
            on_face = np.abs(X @ n - d) < 1e-9
            facing = ((np.asarray(centre) - X) @ n) > 0.15 * np.linalg.norm(np.asarray(centre) - X, axis=1)
            visible |= on_face & facing
        Xc = X @ R.T + t
        uv = np.stack([fx * Xc[:, 0] / Xc[:, 2] + cx, fy * Xc[:, 1] / Xc[:, 2] + cy], axis=1)
        margin = 20
        visible &= (uv[:, 0] > margin) & (uv[:, 0] < w - margin) & (uv[:, 1] > margin) & (uv[:, 1] < h - margin)
        clicked = np.round(uv + rng.normal(0.0, CLICK_NOISE_PX, uv.shape), 1)
        obs = {ids[i]: clicked[i].tolist() for i in np.flatnonzero(visible)}
        photos.append({"image": name, "width": w, "height": h, "points": obs})
        truth.append({"name": name, "model": "PINHOLE", "width": w, "height": h,
                      "params": [fx, fy, cx, cy], "R": R.tolist(), "t": t.tolist(),
                      "camera_center": list(map(float, centre))})
    write_yaml(HERE / "house.yaml", ids, photos)
    write_csv(HERE / "house.csv", photos)
    write_obj(HERE / "house.obj")
    (HERE / "ground_truth.json").write_text(json.dumps(
        {"click_noise_px": CLICK_NOISE_PX, "note": "cameras the clicks were made from (before noise)",
         "photos": truth}, indent=2) + "\n")


def _num(v: float) -> str:
    return f"{v:g}" if float(v).is_integer() else f"{v:.6g}"


def write_yaml(path: Path, ids, photos) -> None:
    lines = [
        "# Calibration sample: a house (8 m x 6 m, walls 5 m, ridge 7.5 m), four photos.",
        "# Generated by generate.py; pixel positions carry ~0.8 px click noise.",
        "# Calibrate:  frontex calibrate configs/calibrate_sample/house.yaml -o out/house_cameras",
        "# Format: docs/correspondences.md. World frame: X east, Y north, Z up, metres.",
        "points:",
    ]
    for pid in ids:
        lines.append(f"  {pid}: [{', '.join(_num(v) for v in CONTROL[pid])}]")
    lines.append("photos:")
    for photo in photos:
        lines.append(f"  - image: {photo['image']}   # not shipped: width/height give the size")
        lines.append(f"    width: {photo['width']}")
        lines.append(f"    height: {photo['height']}")
        lines.append("    points:")
        for pid, (u, v) in photo["points"].items():
            lines.append(f"      {pid}: [{u:.1f}, {v:.1f}]")
    path.write_text("\n".join(lines) + "\n")


def write_csv(path: Path, photos) -> None:
    lines = ["photo,point_id,X,Y,Z,u,v,width,height"]
    for photo in photos:
        for pid, (u, v) in photo["points"].items():
            xyz = ",".join(_num(c) for c in CONTROL[pid])
            lines.append(f"{photo['image']},{pid},{xyz},{u:.1f},{v:.1f},{photo['width']},{photo['height']}")
    path.write_text("\n".join(lines) + "\n")


def write_obj(path: Path) -> None:
    lines = ["# house-shaped CAD model of the calibration sample (metres, Z up)"]
    lines += [f"v {' '.join(_num(c) for c in v)}" for v in VERTICES]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in triangles()]
    path.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
