"""Photo sampling shared by the texturing steps: a Gaussian pyramid per photo, trilinear samples
at a footprint, and barycentric coordinates in 2-D triangles.

Pixel conventions: COLMAP pixel coordinates (the centre of pixel (i, j) at (i + 0.5, j + 0.5))
in, OpenCV coordinates (centres at integers) only inside :func:`_remap`.
"""

from __future__ import annotations

import cv2
import numpy as np

_REMAP_COLS = 4096  # cv2.remap wants maps well below SHRT_MAX columns


def _remap(image: np.ndarray, x: np.ndarray, y: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
    """Samples (N, 3) float32 of image at OpenCV coordinates (pixel centres at integers), bilinear
    unless ``interpolation`` says otherwise."""
    return _remap_raw(image, x, y, interpolation).astype(np.float32)


def _remap_raw(image: np.ndarray, x: np.ndarray, y: np.ndarray, interpolation: int = cv2.INTER_LINEAR) -> np.ndarray:
    """:func:`_remap` in the image's own dtype, (N, C)."""
    n = len(x)
    if n == 0:
        return np.zeros((0, image.shape[2]), dtype=image.dtype)
    rows = -(-n // _REMAP_COLS)
    mx = np.empty(rows * _REMAP_COLS, dtype=np.float32)
    my = np.empty(rows * _REMAP_COLS, dtype=np.float32)
    mx[:n], my[:n] = x, y
    mx[n:] = 0.0
    my[n:] = 0.0
    out = cv2.remap(image, mx.reshape(rows, _REMAP_COLS), my.reshape(rows, _REMAP_COLS),
                    interpolation=interpolation, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1, image.shape[2])[:n]


def _remap_at(image: np.ndarray, u: np.ndarray, v: np.ndarray, idx: np.ndarray | None, scale: np.float32 | None,
              interpolation: int) -> np.ndarray:
    """:func:`_remap_raw` at ``((u[idx] - 0.5) * scale, (v[idx] - 0.5) * scale)`` (``idx`` None:
    all, ``scale`` None: 1), the coordinates computed straight into the padded map (the same
    float32 operations as computing them first)."""
    n = len(u) if idx is None else len(idx)
    if n == 0:
        return np.zeros((0, image.shape[2]), dtype=image.dtype)
    rows = -(-n // _REMAP_COLS)
    maps = []
    for coord in (u, v):
        m = np.empty(rows * _REMAP_COLS, dtype=np.float32)
        head = m[:n]
        np.subtract(coord if idx is None else coord[idx], np.float32(0.5), out=head)
        if scale is not None:
            np.multiply(head, scale, out=head)
        m[n:] = 0.0
        maps.append(m.reshape(rows, _REMAP_COLS))
    out = cv2.remap(image, maps[0], maps[1], interpolation=interpolation, borderMode=cv2.BORDER_REPLICATE)
    return out.reshape(-1, image.shape[2])[:n]


def build_pyramid(image: np.ndarray, min_side: int = 8) -> list[np.ndarray]:
    """Gaussian pyramid, level 0 the photo; level L has pixel centres at (u - 0.5) / 2^L (OpenCV coords)."""
    levels = [image]
    while min(levels[-1].shape[:2]) >= 2 * min_side:
        levels.append(cv2.pyrDown(levels[-1]))
    return levels


class LazyPyramid:
    """:func:`build_pyramid` whose levels are made on first use (by one thread): the same levels,
    but a photo whose texels all read levels 0 and 1 (footprints below 2 pixels, the common case
    at the photos' own density) never pays for the smaller ones. ``len`` is the number of levels
    :func:`build_pyramid` makes; indexing (an int, negative ones too) builds up to that level."""

    def __init__(self, image: np.ndarray, min_side: int = 8):
        self._levels = [image]
        h, w = image.shape[:2]
        self._count = 1
        while min(h, w) >= 2 * min_side:  # cv2.pyrDown's size: ((w + 1) // 2, (h + 1) // 2)
            h, w = (h + 1) // 2, (w + 1) // 2
            self._count += 1

    def __len__(self) -> int:
        return self._count

    def __getitem__(self, level: int) -> np.ndarray:
        if level < 0:
            level += self._count
        if not 0 <= level < self._count:
            raise IndexError(f"pyramid level {level} of {self._count}")
        while len(self._levels) <= level:
            self._levels.append(cv2.pyrDown(self._levels[-1]))
        return self._levels[level]

    @property
    def built(self) -> int:
        """Levels made so far."""
        return len(self._levels)


def sample_trilinear(pyramid: list[np.ndarray], uv: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """Sample (N, 3) colours at COLMAP pixel coordinates uv (N, 2), footprint (N,) in photo pixels.

    The level is log2(footprint): a texel covering 4 photo pixels across reads level 2, where
    each pixel already averages about 4x4 photo pixels. Levels are blended linearly.
    """
    level = np.clip(np.log2(np.maximum(footprint, 1e-6)), 0.0, len(pyramid) - 1.0)
    lo = np.floor(level).astype(np.int64)
    frac = (level - lo).astype(np.float32)
    out = np.zeros((len(uv), pyramid[0].shape[2]), dtype=np.float32)
    for L in np.unique(lo).tolist():
        sel = np.flatnonzero(lo == L)
        x0 = (uv[sel, 0] - 0.5) / 2.0 ** L
        y0 = (uv[sel, 1] - 0.5) / 2.0 ** L
        c0 = _remap(pyramid[L], x0, y0)
        if L + 1 < len(pyramid):
            c1 = _remap(pyramid[L + 1], (uv[sel, 0] - 0.5) / 2.0 ** (L + 1), (uv[sel, 1] - 0.5) / 2.0 ** (L + 1))
            w = frac[sel, None]
            out[sel] = c0 * (1 - w) + c1 * w
        else:
            out[sel] = c0
    return out


def barycentric(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(N, 3) barycentric coordinates of points p (N, 2) in triangles tri (N, 3, 2), clipped to >= 0."""
    e1, e2 = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    d = p - tri[:, 0]
    det = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
    det = np.where(np.abs(det) > 1e-12, det, 1e-12)
    l1 = (d[:, 0] * e2[:, 1] - d[:, 1] * e2[:, 0]) / det
    l2 = (e1[:, 0] * d[:, 1] - e1[:, 1] * d[:, 0]) / det
    lam = np.clip(np.stack([1 - l1 - l2, l1, l2], axis=1), 0.0, None)
    return lam / np.maximum(lam.sum(axis=1, keepdims=True), 1e-12)


def sample_pyramid(pyramid: list[np.ndarray], u: np.ndarray, v: np.ndarray, footprint: np.ndarray) -> np.ndarray:
    """:func:`sample_trilinear` for float32 coordinates u, v (N,) (COLMAP pixels) and footprint (N,),
    the baking stage's hot loop, with bicubic instead of bilinear lookups in each level.

    Bicubic because the texels are read again, bilinearly, by the viewer: two bilinear
    resamplings at the photo's own density blur what one (exact projective resampling) keeps;
    measured on the telephoto scene, bicubic baking recovers 1.5-2 dB of it. Texels at level 0
    (footprint at most one pixel, the common case at the photos' own density) are read with one
    lookup, not two."""
    base, base_rgb, rest, rest_rgb = sample_pyramid_parts(pyramid, u, v, footprint)
    out = np.empty((len(u), pyramid[0].shape[2]), dtype=np.float32)
    out[base] = base_rgb
    out[rest] = rest_rgb
    return out


def sample_pyramid_parts(pyramid: list[np.ndarray], u: np.ndarray, v: np.ndarray, footprint: np.ndarray):
    """:func:`sample_pyramid` in two parts: the samples read with one lookup in level 0 (the
    photo's own pixel values, so a per-value table such as a tone curve applies exactly) and the
    others (blends of two levels).

    Returns:
        base: (Nb,) indices into u; base_rgb: (Nb, C) uint8 (for a uint8 pyramid);
        rest: (Nr,) the other indices; rest_rgb: (Nr, C) float32.
    """
    n_levels = len(pyramid)
    # Level log2(footprint) clipped to [0, n_levels - 1] (NaN: 0): level 0 exactly, the one
    # lookup, is a footprint of at most one pixel (or NaN); the level is computed for the others.
    over = footprint > np.float32(1.0)
    rest = np.flatnonzero(over)
    base = np.flatnonzero(~over)
    foot = footprint[rest]
    with np.errstate(divide="ignore", invalid="ignore"):
        level = np.clip(np.log2(foot), np.float32(0.0), np.float32(n_levels - 1))
    lo_r = level.astype(np.int32)  # floor: level >= 0
    frac = level - lo_r
    base_rgb = _remap_at(pyramid[0], u, v, base if len(rest) else None, None, cv2.INTER_CUBIC)
    rest_rgb = np.empty((len(rest), pyramid[0].shape[2]), dtype=np.float32)
    if len(rest) == 0:
        return base, base_rgb, rest, rest_rgb
    for L in np.unique(lo_r).tolist():
        at = np.flatnonzero(lo_r == L)
        sel = rest[at]
        c0 = _remap_at(pyramid[L], u, v, sel, np.float32(0.5 ** L), cv2.INTER_CUBIC).astype(np.float32)
        if L + 1 < n_levels:
            c1 = _remap_at(pyramid[L + 1], u, v, sel, np.float32(0.5 ** (L + 1)), cv2.INTER_CUBIC).astype(np.float32)
            w = frac[at, None]
            rest_rgb[at] = c0 + (c1 - c0) * w
        else:
            rest_rgb[at] = c0
    return base, base_rgb, rest, rest_rgb
