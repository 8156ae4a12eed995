# COLMAP photos onto a survey mesh: the COLMAP model is in the arbitrary frame structure-from-motion
# picked, the mesh (a survey, a laser scan, a CAD model) in the surveyors' frame. Control points
# marked in some photos (same file format as for calibrate; photos named as in the COLMAP model)
# check every camera (failed photos are left out, or the job stops: check.on_failed) and bring
# the cameras into the mesh's frame (check.align_to_control).
#   frontex run configs/survey.yaml            (from the repository root)
# The check's report goes to OUTPUT/check (check.json, report.html).
# Sample: configs/samples/survey (workspace/, survey.obj, control.yaml).
name: survey_house
colmap: samples/survey/workspace/sparse/0
images: samples/survey/workspace/images
mesh: samples/survey/survey.obj
control: samples/survey/control.yaml
output: ../out/{name}
check:
  align_to_control: true     # the mesh is in the control points' frame
  on_failed: skip            # skip: leave failed photos out; stop: fail the job
  reprojection_failed_px: 10.0
texture:
  texel_size: auto
  max_page_size: 2048
export:
  formats: [glb, wrl, obj]
