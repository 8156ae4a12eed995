"""The Embree tree built on a thread during the mesh check (visibility.start_caster_build): the
same depth maps as a tree built after it; not started where Embree could not take the input as
it is (NaN vertices, indices out of range) or no depth map is ray cast; not used when the check
drops faces."""

from __future__ import annotations

import numpy as np

from frontex_sfm import synthetic as syn
from frontex_sfm.texturing import visibility as vis


def test_the_prebuilt_tree_gives_the_same_depth_maps():
    s = syn.curved_scene(n_faces=6000, n_views=3, width=400, height=300)
    build = vis.start_caster_build(s.vertices, s.faces, s.views, 200)
    assert build is not None  # 6000 faces on 200 x 150 pixels: ray cast
    caster = vis.caster_for(build, np.asarray(s.faces, dtype=np.int64))
    assert caster is not None
    got = vis.render_depth_maps(s.vertices, s.faces, s.views, 200, threads=2,
                                renderer=vis.DepthRenderer(s.vertices, s.faces, caster=caster))
    ref = vis.render_depth_maps(s.vertices, s.faces, s.views, 200, threads=1)
    assert np.isfinite(ref[0].depth).mean() > 0.05
    for a, b in zip(got, ref):
        assert a.depth.tobytes() == b.depth.tobytes() and a.reach.tobytes() == b.reach.tobytes()


def test_not_started_or_not_used_where_it_does_not_fit():
    s = syn.curved_scene(n_faces=6000, n_views=2, width=400, height=300)
    faces = np.asarray(s.faces, dtype=np.int64)
    nan = s.vertices.copy()
    nan[3] = np.nan
    assert vis.start_caster_build(nan, faces, s.views, 200) is None
    bad = faces.copy()
    bad[0, 0] = len(s.vertices)
    assert vis.start_caster_build(s.vertices, bad, s.views, 200) is None
    assert vis.start_caster_build(s.vertices, faces, s.views, 4000) is None  # rasterised: no tree
    build = vis.start_caster_build(s.vertices, faces, s.views, 200)
    assert vis.caster_for(build, faces[1:]) is None  # the check dropped a face
    assert vis.caster_for(None, faces) is None
    assert vis.caster_for(build, faces) is not None
