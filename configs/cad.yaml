# A CAD model and photos, no reconstruction: hand-entered control points (the 3D position of a few
# corners, and their pixel positions in each photo; docs/correspondences.md) calibrate every photo
# (normalised DLT, refined), then the model is textured from them.
#   frontex run configs/cad.yaml               (from the repository root)
# The calibrated cameras are written to OUTPUT/cameras (a COLMAP model + calibration.json).
# Sample: configs/samples/cad (photos/, house.obj, points.yaml).
name: cad_house
correspondences: samples/cad/points.yaml   # image paths in it are relative to its own folder
mesh: samples/cad/house.obj                # the CAD model, in the control points' frame
output: ../out/{name}
calibrate:
  camera_model: PINHOLE      # SIMPLE_RADIAL needs >= 8 points per photo, OPENCV >= 12
  robust: false              # true: Cauchy loss, points above outlier_threshold_px dropped
  outlier_threshold_px: 4.0
texture:
  texel_size: auto
  max_page_size: 2048
export:
  formats: [glb, obj]
