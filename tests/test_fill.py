"""The membrane fill against a case whose exact answer is known: a linear ramp is harmonic (the
discrete Laplacian of a linear function is zero), so holes inside a chart painted with a ramp
must be filled with the ramp itself, up to the rounding to 8 bits."""

import numpy as np

from frontex_sfm.texturing.fill import fill_holes


def _ramp_case(seed: int):
    rng = np.random.default_rng(seed)
    h, w = 300, 400
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    truth = np.stack([20 + 0.5 * x, 30 + 0.6 * y, 240 - 0.3 * x - 0.25 * y], axis=2)
    chart_map = np.full((h, w), -1, dtype=np.int32)
    chart_map[10:290, 10:390] = 0
    holes = np.zeros((h, w), dtype=bool)
    # A big blob (far beyond the coarse grid's cells), thin bands and scattered texels, all inside.
    holes[40:240, 60:300] = True
    holes[250:253, 20:380] = True
    holes[20:280, 340:342] = True
    holes[15:285, 15:385] |= rng.random((270, 370)) < 0.05
    page = np.rint(truth).astype(np.uint8)
    page[holes] = 0
    return page, chart_map.reshape(-1), np.flatnonzero(holes), truth


def test_membrane_fills_a_ramp_with_the_ramp():
    for seed in range(3):
        page, chart_map, holes, truth = _ramp_case(seed)
        unanchored = fill_holes(page, chart_map, holes)
        assert not unanchored.any()
        err = np.abs(page.reshape(-1, 3)[holes].astype(np.float64) - truth.reshape(-1, 3)[holes])
        # The painted boundary values are rounded (0.5 level), so the exact membrane is within 0.5.
        assert err.max() <= 1.5, err.max()
        assert err.mean() < 0.4, err.mean()


def test_membrane_stays_inside_its_chart():
    """A hole next to another chart takes nothing from it: the fill is the same byte for byte
    whether the other chart is painted white or black (and it is not the ramp filled without
    the neighbour, which shows the neighbour is really adjacent)."""
    out = []
    for colour in (255, 0):
        page, chart_map, holes, truth = _ramp_case(0)
        cm = chart_map.reshape(page.shape[:2]).copy()
        cm[40:240, 300:340] = 1  # the blob's right neighbour belongs to another chart
        page[40:240, 300:340] = colour
        fill_holes(page, cm.reshape(-1), holes)
        own = holes[cm.reshape(-1)[holes] == 0]  # (some scattered holes fall in the other chart)
        out.append(page.reshape(-1, 3)[own].copy())
    assert np.array_equal(out[0], out[1])
    assert out[0].max() < 250
