"""The texturing steps, in pipeline order (``frontex_sfm.pipeline`` runs them):

visibility (depth maps) -> view_selection (best photos per face) -> seams (face_colours,
levelling, consistency, labelling) -> atlas (charts and packing) -> baking (texels painted
through the exact face-to-photo maps; seam_blending optional).

Helpers shared by several steps live in modules of their own: ``sampling`` (photo pyramids,
trilinear samples, barycentric coordinates) and ``adjacency`` (faces sharing an edge).
"""
