# COLMAP post-processing: texture a COLMAP workspace.
#   frontex run configs/colmap.yaml            (from the repository root)
# The workspace is found as `frontex colmap` finds it: sparse/0 (or sparse/) with the original
# photos in images/, or an undistorted dense/0; the mesh is meshed-poisson.ply (or
# meshed-delaunay.ply, ...) there. Relative paths are taken from this file's folder (configs/).
# Sample: configs/samples/street/house_a (python configs/samples/make_samples.py rebuilds it).
name: house_a
workspace: samples/street/house_a
layout: auto                 # auto | distorted (original photos) | undistorted (dense/0)
output: ../out/{name}        # -> out/house_a at the repository root; replaced as a whole
texture:
  texel_size: auto           # scene units per texel, or auto (about the photos' resolution)
  max_page_size: 2048        # largest atlas page side, texels
  chart_strategy: auto       # auto | xatlas | front_planes
export:
  formats: [glb, wrl, obj]   # any of glb, wrl, obj
  image_format: png          # png | jpeg (atlas pages)
  up: auto                   # auto (from the cameras) | x | y | z | -x | -y | -z | none
