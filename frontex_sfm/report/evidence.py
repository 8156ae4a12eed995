"""What a texturing run hands to its report: the arrays it already computed, kept by reference."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class TexturingEvidence:
    """The texturing run's own results that its report reuses (nothing is recomputed).

    Attributes:
        views: the photos of the run (``View``), in the order of ``report["photos"]``.
        depth_maps: one ``texturing.visibility.DepthMap`` per view.
        candidates: (F, K) int photo indices per face of the textured mesh (its ``faces``
            order), best first, -1 where no (further) photo sees the face.
        caster: the run's ``texturing.visibility.RayCaster`` on the same triangles (scene
            frame), face for face with the textured mesh; None to build one.
        depth_tolerance: the visibility test's relative depth tolerance.
        threads: worker threads (TextureOptions.threads; None: all cores).
        peak_bytes: stage name -> peak resident memory during the stage (StageTimer).
        photo_notes: photo name -> why it was left out before the run (missing, wrong size,
            failed the control-point check).
    """

    views: list
    depth_maps: list
    candidates: np.ndarray
    caster: Any = None
    depth_tolerance: float = 0.01
    threads: int | None = None
    peak_bytes: dict[str, int] = field(default_factory=dict)
    photo_notes: dict[str, str] = field(default_factory=dict)
