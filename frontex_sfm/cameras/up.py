"""Which way is up in the scene frame, and the rotation that makes it glTF's +Y.

A photo's "image up" is the direction its pixel rows go up: COLMAP's camera frame has +Y down,
so image up is the camera's -Y axis, ``-R[1]`` in world coordinates (``X_cam = R X + t``). People
hold cameras about level, so the photos' image-up vectors cluster around the world's up, tilted
by each photo's pitch (a photo looking down at a facade leans its image up away from the
facade). Their mean is the estimate; the tilts of photos taken around an object cancel.

Level cameras also have horizontal image rows, so the camera +X axes are all perpendicular to
up. Where they point in several directions (photos from around the object) that pins the up
down better than the mean, whose pitch tilts do not cancel for photos from one side. Both
constraints go into one ridge least-squares fit: the up ``u`` minimising
``sum_i (x_i . u)^2 + lam |u - m|^2`` over unit vectors near the mean image up ``m``; solved as
``(S + lam I) u = lam m`` with ``S`` the scatter of the x axes, then normalised. Along
directions the x axes constrain (strong eigenvalues of S) the mean's tilt is damped; along the
others (all photos facing one way: pitch and tilt cannot be told apart) the mean stands.

A control-point, survey or CAD frame is usually +Z up: when the estimate lies within
``Z_SNAP_DEG`` of +Z, +Z itself is taken (so a survey model is not tipped by the cameras'
few degrees of spread). Estimates are in the scene frame; a unit vector (3,) float64.

glTF is +Y up; :func:`rotation_to_y_up` is the smallest rotation taking the up to +Y (an exact
signed permutation of the axes for the six axis directions).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

import numpy as np

from .view import View

UpOption = Literal["auto", "x", "y", "z", "-x", "-y", "-z", "none"]

#: An estimate within this angle of +Z (degrees) is taken to be +Z.
Z_SNAP_DEG = 5.0
#: Weight of the mean image up against the level-row constraint of the x axes (see module doc).
RIDGE = 0.02
#: Photos whose image up is more than this far from the first estimate (portrait photos taken
#: with the camera on its side, upside-down ones) are left out of the fit, degrees.
ROLLED_DEG = 45.0
#: Below this length of the mean image up the photos disagree (portrait and upside-down mixes).
MIN_AGREEMENT = 0.3

AXES: dict[str, tuple[float, float, float]] = {
    "x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0),
    "-x": (-1.0, 0.0, 0.0), "-y": (0.0, -1.0, 0.0), "-z": (0.0, 0.0, -1.0),
}


@dataclass(frozen=True)
class UpEstimate:
    """The up direction the cameras give.

    Attributes:
        vector: (3,) unit vector, scene frame, or None when the photos disagree.
        raw: (3,) the fit before snapping to +Z (None when no estimate).
        snapped: True when ``vector`` is +Z because ``raw`` lay within Z_SNAP_DEG of it.
        spread_deg: RMS angle between the photos' image-up vectors and ``raw``, degrees.
        n_views: number of photos used.
    """

    vector: np.ndarray | None
    raw: np.ndarray | None
    snapped: bool
    spread_deg: float
    n_views: int


@dataclass(frozen=True)
class UpChoice:
    """The up direction a file is written with.

    Attributes:
        option: the ``up`` option it came from ("auto", "z", ..., "none").
        vector: (3,) unit up vector in the scene frame, or None: the scene frame as it is.
        rotation: (3, 3) rotation scene frame -> written frame (``rotation @ vector = +Y``);
            the identity when ``vector`` is None.
        how: a short phrase for the summary ("the cameras' up, 0.3 deg from +Z", "--up z", ...).
    """

    option: str
    vector: np.ndarray | None
    rotation: np.ndarray
    how: str

    @property
    def rotates_vertices(self) -> bool:
        """OBJ / VRML97 vertices are rotated only for an explicit axis (they have no node
        transform, and an estimated rotation would cost their coordinates their exactness)."""
        return self.option in AXES and not np.array_equal(self.rotation, np.eye(3))

    def describe(self) -> str:
        """``"+Z (the cameras' up, ...)"`` or ``"scene frame kept (...)"``."""
        if self.vector is None:
            return f"scene frame kept ({self.how})"
        return f"{format_vector(self.vector)} ({self.how})"

    def as_dict(self) -> dict:
        """For report.json: option, up vector (scene frame), how, the glTF node rotation
        (quaternion x, y, z, w) and whether the OBJ / WRL vertices are rotated."""
        return {"option": self.option,
                "vector": None if self.vector is None else [round(float(x), 6) for x in self.vector],
                "how": self.how,
                "gltf_node_rotation": [round(float(x), 9) for x in rotation_quaternion(self.rotation)],
                "obj_wrl_rotated": self.rotates_vertices}


def image_up_vectors(views: Sequence[View]) -> np.ndarray:
    """(N, 3) image-up vector of every photo (its camera's -Y axis) in world coordinates."""
    return np.array([-v.R[1] for v in views], dtype=np.float64).reshape(-1, 3)


def estimate_up(views: Sequence[View]) -> UpEstimate:
    """The scene's up from the photos' orientations (see the module docstring)."""
    if not views:
        return UpEstimate(None, None, False, float("nan"), 0)
    R = np.array([v.R for v in views], dtype=np.float64)
    ups = -R[:, 1]
    xs = R[:, 0]
    mean = ups.mean(axis=0)
    if np.linalg.norm(mean) < MIN_AGREEMENT:
        return UpEstimate(None, None, False, float("nan"), len(views))
    level = ups @ (mean / np.linalg.norm(mean)) > np.cos(np.radians(ROLLED_DEG))
    if level.sum() >= max(1, len(views) // 2):
        ups, xs = ups[level], xs[level]
        mean = ups.mean(axis=0)
    scatter = xs.T @ xs / len(xs)
    u = np.linalg.solve(scatter + RIDGE * np.eye(3), RIDGE * mean)
    u /= np.linalg.norm(u)
    spread = float(np.degrees(np.sqrt(np.mean(np.arccos(np.clip(ups @ u, -1.0, 1.0)) ** 2))))
    snapped = angle_deg(u, AXES["z"]) < Z_SNAP_DEG
    vector = np.array(AXES["z"]) if snapped else u
    return UpEstimate(vector, u, snapped, spread, int(len(ups)))


def choose_up(option: str, estimate: UpEstimate | None) -> UpChoice:
    """The up a file is written with: an axis, the estimate (auto) or none (scene frame kept)."""
    if option == "none":
        return UpChoice("none", None, np.eye(3), "--up none")
    if option in AXES:
        v = np.array(AXES[option])
        return UpChoice(option, v, rotation_to_y_up(v), f"--up {option}")
    if option != "auto":
        raise ValueError(f"unknown up option {option!r}")
    if estimate is None or estimate.vector is None:
        why = "no cameras" if estimate is None or estimate.n_views == 0 else "the photos disagree on up"
        return UpChoice("auto", None, np.eye(3), why)
    if estimate.snapped:
        how = f"the cameras' up, {angle_deg(estimate.raw, AXES['z']):.1f} deg from +Z"
    else:
        how = f"the cameras' up, {estimate.n_views} photos, spread {estimate.spread_deg:.0f} deg"
    return UpChoice("auto", estimate.vector, rotation_to_y_up(estimate.vector), how)


def rotation_to_y_up(up: np.ndarray) -> np.ndarray:
    """(3, 3) smallest rotation taking the unit vector ``up`` to +Y (Rodrigues' formula).

    For +Z it is -90 degrees about X, (x, y, z) -> (x, z, -y); for -Y, 180 degrees about X.
    For the six axes every entry is exactly 0 or +-1.
    """
    a = np.asarray(up, dtype=np.float64).reshape(3)
    a = a / np.linalg.norm(a)
    b = np.array([0.0, 1.0, 0.0])
    c = float(a @ b)
    if c < -1.0 + 1e-12:
        return np.diag([1.0, -1.0, -1.0])
    v = np.cross(a, b)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def rotation_quaternion(rotation: np.ndarray) -> np.ndarray:
    """(4,) unit quaternion (x, y, z, w), glTF's order, of a (3, 3) rotation; w >= 0."""
    m = np.asarray(rotation, dtype=np.float64)
    if m.shape != (3, 3) or not np.all(np.abs(m @ m.T - np.eye(3)) <= 1e-12) or np.linalg.det(m) <= 0:
        # not a rotation to 1e-12: scipy orthogonalises it (or says what is wrong)
        from scipy.spatial.transform import Rotation

        q = Rotation.from_matrix(m).as_quat()
    else:
        q = _quaternion_of_rotation(m)
    return (-q if q[3] < 0 else q) + 0.0  # + 0.0: no -0.0 in the file


def _quaternion_of_rotation(m: np.ndarray) -> np.ndarray:
    """(4,) x, y, z, w of an orthonormal (3, 3) rotation by the largest of the diagonal and the
    trace (Markley's choice), the operations of scipy's ``Rotation.from_matrix`` in the same
    order, so the glTF node gets the same bits (tested against it) without importing
    scipy.spatial (~60 ms of every run's start-up)."""
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    choice = int(np.argmax([m[0, 0], m[1, 1], m[2, 2], trace]))
    q = np.empty(4)
    if choice < 3:
        i, j, k = choice, (choice + 1) % 3, (choice + 2) % 3
        q[i] = 1 - trace + 2 * m[i, i]
        q[j] = m[j, i] + m[i, j]
        q[k] = m[k, i] + m[i, k]
        q[3] = m[k, j] - m[j, k]
    else:
        q[:] = m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1], 1 + trace
    return q / np.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two (3,) vectors, degrees."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return float(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))


def format_vector(v: np.ndarray) -> str:
    """An axis as "+Z", "-Y"; any other direction as "(0.12, -0.03, 0.99)"."""
    v = np.asarray(v, dtype=np.float64)
    for name, axis in AXES.items():
        if np.array_equal(v, np.array(axis)):
            return ("+" + name.upper()) if not name.startswith("-") else name.upper()
    return "(" + ", ".join(f"{x:.3f}" for x in v) + ")"
