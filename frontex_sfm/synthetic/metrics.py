"""Image quality metrics for comparing renders with the synthetic truth.

All functions take (H, W, 3) RGB images (uint8, or float on the same 0-255 scale) and an
optional (H, W) bool mask of the pixels to judge (default: all pixels).
"""

from __future__ import annotations

import cv2
import numpy as np

# Luma weights (ITU-R BT.601), for the grey-level metrics.
_LUMA = np.array([0.299, 0.587, 0.114])


def _prepare(a: np.ndarray, b: np.ndarray | None, mask: np.ndarray | None):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim == 2:
        a = a[..., None]
    if b is not None:
        b = np.asarray(b, dtype=np.float64)
        if b.ndim == 2:
            b = b[..., None]
        if a.shape != b.shape:
            raise ValueError(f"images differ in shape: {a.shape} vs {b.shape}")
    m = np.ones(a.shape[:2], dtype=bool) if mask is None else np.asarray(mask, dtype=bool)
    if m.shape != a.shape[:2]:
        raise ValueError(f"mask shape {m.shape} does not match image shape {a.shape[:2]}")
    return a, b, m


def _grey(img: np.ndarray) -> np.ndarray:
    return img[..., 0] if img.shape[2] == 1 else img[..., :3] @ _LUMA


def psnr(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Peak signal-to-noise ratio in dB over the masked pixels, all channels, peak 255.

    ``10 log10(255^2 / MSE)``; inf for identical images; NaN if the mask is empty.
    """
    a, b, m = _prepare(a, b, mask)
    if not m.any():
        return float("nan")
    mse = float(np.mean((a[m] - b[m]) ** 2))
    return float("inf") if mse == 0.0 else float(10.0 * np.log10(255.0 ** 2 / mse))


def ssim(a: np.ndarray, b: np.ndarray, mask: np.ndarray | None = None, *, channels: str = "grey") -> float:
    """Structural similarity (Wang et al. 2004): Gaussian window sigma 1.5 (11 x 11),
    C1 = (0.01 * 255)^2, C2 = (0.03 * 255)^2.

    Args:
        channels: "grey" (on BT.601 luma, the usual choice) or "rgb" (mean of per-channel SSIM).
        mask: the SSIM map is averaged over masked pixels whose whole 11 x 11 window lies in
            the mask (the mask eroded by 5 px), so pixels outside the mask never contribute;
            if the erosion leaves nothing, over the mask itself.

    Returns:
        mean SSIM in [-1, 1]; 1.0 for identical images; NaN for an empty mask.
    """
    a, b, m = _prepare(a, b, mask)
    if not m.any():
        return float("nan")
    if channels == "grey":
        planes = [(_grey(a), _grey(b))]
    elif channels == "rgb":
        planes = [(a[..., c], b[..., c]) for c in range(a.shape[2])]
    else:
        raise ValueError("channels must be 'grey' or 'rgb'")
    inner = cv2.erode(m.astype(np.uint8), np.ones((11, 11), np.uint8), borderType=cv2.BORDER_CONSTANT,
                      borderValue=0).astype(bool)
    if not inner.any():
        inner = m
    c1, c2 = (0.01 * 255.0) ** 2, (0.03 * 255.0) ** 2

    def blur(x: np.ndarray) -> np.ndarray:
        return cv2.GaussianBlur(x, (11, 11), 1.5, borderType=cv2.BORDER_REFLECT)

    vals = []
    for x, y in planes:
        mx, my = blur(x), blur(y)
        sxx = blur(x * x) - mx * mx
        syy = blur(y * y) - my * my
        sxy = blur(x * y) - mx * my
        smap = ((2 * mx * my + c1) * (2 * sxy + c2)) / ((mx * mx + my * my + c1) * (sxx + syy + c2))
        vals.append(float(np.mean(smap[inner])))
    return float(np.mean(vals))


def sharpness(image: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Variance of the Laplacian of the grey image (BT.601 luma, 0-255 scale) inside the mask.

    Uses the 3 x 3 Laplacian; the mask is eroded by 1 px so that the mask edge (often a
    silhouette against the background) does not count. Larger = more fine detail; blurring an
    image lowers it. Units: grey levels^2. NaN for an empty mask.
    """
    img, _, m = _prepare(image, None, mask)
    lap = cv2.Laplacian(_grey(img), cv2.CV_64F, ksize=1, borderType=cv2.BORDER_REFLECT)
    inner = cv2.erode(m.astype(np.uint8), np.ones((3, 3), np.uint8), borderType=cv2.BORDER_CONSTANT,
                      borderValue=0).astype(bool)
    if not inner.any():
        return float("nan")
    return float(np.var(lap[inner]))
