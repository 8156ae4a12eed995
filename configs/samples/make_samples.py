"""Regenerate the sample inputs of the example job files in configs/ (deterministic).

    python configs/samples/make_samples.py

Writes, next to this script (about 0.5 MB, 4-5 photos of 320 x 240 each):

* street/house_a, street/house_b: COLMAP workspaces (sparse/0, images/, meshed-poisson.ply) of the
  synthetic house (seeds 1 and 2), for configs/colmap.yaml and configs/batch.yaml;
* cad/: photos/, house.obj and points.yaml (hand-entered control points, 0.3 px click noise, no
  cameras), for configs/cad.yaml;
* survey/: workspace/ (a COLMAP model in an arbitrary similarity frame, as SfM gives, with its
  photos), survey.obj (the mesh in the survey frame) and control.yaml (surveyed points marked in the
  photos), for configs/survey.yaml.
"""

from pathlib import Path

from frontex_sfm.batch.samples import write_all_samples

if __name__ == "__main__":
    root = write_all_samples(Path(__file__).resolve().parent)
    print(f"wrote the samples under {root}")
