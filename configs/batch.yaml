# A batch of several scenes (a street of houses, a CAD model, a surveyed one) in one file.
#   frontex run configs/batch.yaml             (from the repository root)
#   frontex run configs/batch.yaml --jobs 2    (two jobs at a time)
# Keys under `defaults` apply to every job (deep-merged: a job's own keys win, lists are
# replaced). Each job writes into its own folder ({name} is the job's name); a job whose inputs
# and options are unchanged since its last successful run is skipped (--force runs it again).
defaults:
  output: ../out/batch/{name}
  texture:
    max_page_size: 2048
  export:
    formats: [glb, obj]
    image_format: jpeg
    jpeg_quality: 90
jobs:
  - name: house_a
    workspace: samples/street/house_a
  - name: house_b
    workspace: samples/street/house_b
    texture:
      texel_size: 0.05       # metres per texel; the other texture defaults still apply
  - name: cad_house
    correspondences: samples/cad/points.yaml
    mesh: samples/cad/house.obj
  - name: survey_house
    colmap: samples/survey/workspace/sparse/0
    images: samples/survey/workspace/images
    mesh: samples/survey/survey.obj
    control: samples/survey/control.yaml
    check:
      align_to_control: true
    export:
      formats: [glb, wrl]    # replaces the default list
