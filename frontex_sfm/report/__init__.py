"""The texturing report: report.html (renders of the textured model beside the photos, areas no
photo saw, atlas, per-photo figures, seams, stages, inputs and options), preview.png, and the
provenance entry of report.json.

Modules: :mod:`.evidence` (what the texturing run hands over), :mod:`.renders` (ray-cast renders
and their marks), :mod:`.html` (the page), :mod:`.provenance` (version, command line, inputs,
options), :mod:`.write` (writing the files; called by :func:`frontex_sfm.outputs.write_outputs`).
"""

from .evidence import TexturingEvidence

__all__ = ["TexturingEvidence"]
