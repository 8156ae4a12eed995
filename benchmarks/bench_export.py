"""Export speed: a 1M-face mesh with one 8192 x 8192 atlas page, per format; then reading it back.

Run: python benchmarks/bench_export.py [--faces N] [--page-size S] [--out DIR]
Prints seconds per format (PNG and JPEG pages) and for read_wrl / load_mesh on the written files.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from frontex_sfm.export import save_textured_mesh
from frontex_sfm.export import images
from frontex_sfm.export.images import encode_page
from frontex_sfm.mesh.load import load_mesh
from frontex_sfm.mesh.wrl import read_wrl
from frontex_sfm.textured_mesh import TexturedMesh


def grid_mesh(n_faces: int, page_size: int) -> TexturedMesh:
    """A wavy georeferenced-like height field of about n_faces triangles, uvs over one page."""
    side = int(np.ceil(np.sqrt(n_faces / 2.0))) + 1
    x, y = np.meshgrid(np.linspace(0, 100, side), np.linspace(0, 100, side))
    z = 5 * np.sin(x / 7) * np.cos(y / 11)
    vertices = np.column_stack([x.ravel() + 4.5e5, y.ravel() + 5.2e6, z.ravel() + 300])
    i = np.arange(side - 1)
    a = (i[:, None] * side + i[None, :]).ravel()
    faces = np.concatenate([np.column_stack([a, a + 1, a + side + 1]), np.column_stack([a, a + side + 1, a + side])])
    uvs = np.column_stack([x.ravel() / 100, 1 - y.ravel() / 100])
    rng = np.random.default_rng(0)
    # photo-like page: smooth colour field with texture noise (pure noise would not compress)
    small = rng.integers(0, 256, (64, 64, 3), dtype=np.uint8)
    page = cv2.resize(small, (page_size, page_size), interpolation=cv2.INTER_CUBIC)
    page = np.clip(page.astype(np.int16) + rng.integers(-12, 13, page.shape, dtype=np.int16), 0, 255).astype(np.uint8)
    return TexturedMesh(vertices, faces, uvs, np.zeros(len(faces), np.int64), [page])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--faces", type=int, default=1_000_000)
    parser.add_argument("--page-size", type=int, default=8192)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    mesh = grid_mesh(args.faces, args.page_size)
    print(f"mesh: {len(mesh.faces)} faces, {len(mesh.vertices)} vertices, page {args.page_size}^2")
    for fmt in ("png", "jpeg"):
        t = time.perf_counter()
        data = encode_page(mesh.pages[0], fmt).data
        print(f"  encode page {fmt:4s}: {time.perf_counter() - t:6.2f} s  ({len(data) / 1e6:.1f} MB)")
    with tempfile.TemporaryDirectory(dir=args.out) as tmp:
        out = Path(tmp)
        for fmt in ("png", "jpeg"):
            for suffix in (".glb", ".obj", ".wrl"):
                images._cache.clear()  # cold: each format encodes its page
                t = time.perf_counter()
                files = save_textured_mesh(mesh, out / f"m_{fmt}{suffix}", image_format=fmt)
                dt = time.perf_counter() - t
                size = sum(p.stat().st_size for p in files) / 1e6
                print(f"  export {suffix} {fmt:4s}: {dt:6.2f} s  ({size:.0f} MB in {len(files)} files)")
            images._cache.clear()
            t = time.perf_counter()
            for suffix in (".glb", ".obj", ".wrl"):
                save_textured_mesh(mesh, out / f"all_{fmt}{suffix}", image_format=fmt)
            print(f"  export all three {fmt:4s} (page encoded once): {time.perf_counter() - t:6.2f} s")
        for name in ("m_png.wrl", "m_png.obj", "m_png.glb"):
            t = time.perf_counter()
            load_mesh(out / name)
            print(f"  load_mesh {name}: {time.perf_counter() - t:6.2f} s")
        t = time.perf_counter()
        read_wrl(out / "m_png.wrl")
        print(f"  read_wrl (with texcoords): {time.perf_counter() - t:6.2f} s")


if __name__ == "__main__":
    main()
