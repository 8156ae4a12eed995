"""Options of every stage, with their defaults written once, here.

The CLI flags, the YAML job files and the Python API all build these models; unknown keys are
errors (``extra="forbid"``) so a typo in a YAML file is caught.
"""

from __future__ import annotations

from typing import Annotated, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, PositiveFloat, PositiveInt, ValidationInfo, field_validator


class _Options(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


CameraModelName = Literal["SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV", "FULL_OPENCV"]
#: What ``calibrate.camera_model`` accepts: a COLMAP model, or "auto" (chosen per photo).
CalibrateModelName = Literal["SIMPLE_PINHOLE", "PINHOLE", "SIMPLE_RADIAL", "RADIAL", "OPENCV",
                             "FULL_OPENCV", "auto"]


class CalibrateOptions(_Options):
    """Camera calibration from 2D-3D control points (normalised DLT, then Levenberg-Marquardt)."""

    camera_model: CalibrateModelName = Field(
        "auto", description="COLMAP camera model fitted in the refinement (zero skew); auto: per "
                            "photo (or shared camera) the richest of PINHOLE, SIMPLE_RADIAL (8+ "
                            "points), OPENCV (12+ well-spread points) that predicts left-out points best")
    robust: bool = Field(False, description="robust (Cauchy) loss and outlier rejection")
    outlier_threshold_px: PositiveFloat = Field(
        4.0, description="with robust: points whose reprojection error exceeds this are dropped")
    robust_loss: Literal["cauchy", "soft_l1"] = Field(
        "cauchy", description="with robust: the loss of the robust fit (scale: half the outlier threshold)")
    planarity_tolerance: PositiveFloat = Field(
        0.01, description="a photo's control points are refused as (nearly) coplanar when their "
                          "RMS distance from their best plane is below this fraction of their extent")
    principal_point_prior_px: Union[PositiveFloat, None] = Field(
        None, description="standard deviation (pixels) of the principal point about the photo's "
                          "centre, a prior for photos or cameras with few points; None: 2% of the "
                          "photo's longer side")
    principal_point_prior_points: int = Field(
        12, ge=0, description="the principal-point prior applies to a photo (or shared camera) "
                              "with fewer control points than this; 0: never")
    share_camera: bool = Field(
        False, description="all photos were taken with one camera and lens: one set of intrinsics, "
                           "refined jointly (photos' own 'camera' keys are then ignored)")
    strict: bool = Field(
        False, description="a photo that cannot be calibrated stops the run and nothing is written "
                           "(default: the others are written and the run exits with status 1)")


class CheckOptions(_Options):
    """Checking COLMAP cameras against control points; thresholds of the verdicts.

    A photo is "failed" when any figure exceeds its *_failed threshold, "suspicious" when one
    exceeds its *_suspicious threshold. The DLT comparisons (focal, principal point, rotation,
    centre) apply to photos with at least ``dlt_min_points`` usable marks.
    """

    focal_suspicious_pct: PositiveFloat = Field(
        3.0, description="COLMAP focal length vs the photo's own DLT, percent")
    focal_failed_pct: PositiveFloat = 6.0
    principal_point_suspicious_px: PositiveFloat = Field(
        40.0, description="COLMAP principal point vs the DLT's, pixels")
    principal_point_failed_px: PositiveFloat = 120.0
    rotation_suspicious_deg: PositiveFloat = Field(
        0.75, description="angle between the COLMAP and DLT camera rotations, degrees")
    rotation_failed_deg: PositiveFloat = 1.5
    centre_suspicious_rel: PositiveFloat = Field(
        0.04, description="COLMAP vs DLT camera centre distance, as a fraction of the camera's "
                          "distance to its control points")
    centre_failed_rel: PositiveFloat = 0.10
    reprojection_suspicious_px: PositiveFloat = Field(
        5.0, description="RMS distance between the marks and the known points projected through "
                         "the aligned COLMAP camera, pixels")
    reprojection_failed_px: PositiveFloat = 15.0
    outlier_threshold: PositiveFloat = Field(
        5.0, description="a control point is an outlier when its alignment residual exceeds this "
                         "many times the median residual (a mark: this many times the photo's "
                         "median reprojection error, and more than reprojection_failed_px)")
    outlier_floor: PositiveFloat = Field(
        0.001, description="the median residual used for outliers is at least this fraction of "
                           "the control points' extent (RMS distance from their centroid)")
    alignment_ransac_max_error: Union[PositiveFloat, None] = Field(
        None, description="inlier distance of the RANSAC start of the alignment, control units; "
                          "None: 5% of the control points' extent")
    triangulation_max_error_px: PositiveFloat = Field(
        4.0, description="a control point seen in 3+ photos drops the ray that reprojects worse "
                         "than this (a bad camera or a mis-click), pixels")
    dlt_min_points: int = Field(6, ge=6, description="marks a photo needs for its own DLT check")
    dlt_verdict_min_points: int = Field(
        8, ge=6, description="with fewer marks the photo's own DLT is too weakly determined (1-5 "
                             "redundant equations) for its differences to change the verdict; they "
                             "are reported as notes")
    dlt_significance: PositiveFloat = Field(
        5.0, description="a DLT difference counts only when it also exceeds this many standard "
                         "deviations of the DLT's own estimate (few or bunched marks: large ones)")
    leave_one_out: bool = Field(
        False, description="judge every photo against a control frame fitted without it (out of "
                           "sample; one frame fit per photo). Default: the failed photos are left "
                           "out of the frame and all photos judged again, until that settles")
    on_failed: Literal["skip", "stop"] = Field(
        "skip", description="texturing: leave failed photos out (skip) or stop the run (stop)")
    align_to_control: bool = Field(
        False, description="texturing: bring the cameras into the control frame (the mesh is a "
                           "survey/CAD mesh in the control points' frame)")


class ExportOptions(_Options):
    """How the textured model is written."""

    formats: list[Literal["glb", "wrl", "obj"]] = Field(default_factory=lambda: ["glb", "wrl", "obj"])
    image_format: Literal["png", "jpeg"] = "png"
    jpeg_quality: int = Field(90, ge=1, le=100)
    y_up: bool = Field(False, description="older spelling of up z for the glTF file only "
                                          "(the scene's +Z becomes glTF +Y)")
    unlit: bool = Field(True, description="glTF material KHR_materials_unlit (photo textures)")
    up: Literal["auto", "x", "y", "z", "-x", "-y", "-z", "none"] = Field(
        "auto", description="the scene's up: auto (from the cameras' image-up vectors; +Z when they "
                            "agree with it), an axis (on the command line a negative one as --up=-y) or "
                            "none. glTF: "
                            "a node rotation making it +Y, vertices untouched; OBJ and WRL: vertices "
                            "rotated to +Y up for an explicit axis only")
    report: bool = Field(True, description="write report.html: renders of the textured model beside "
                                           "the photos, unseen areas, atlas, per-photo figures")
    preview: bool = Field(False, description="write preview.png, the textured model from an overall viewpoint")

    @field_validator("up")
    @classmethod
    def _y_up_is_up_z(cls, up: str, info: ValidationInfo) -> str:
        if info.data.get("y_up") and up not in ("auto", "z"):
            raise ValueError("y_up (the older spelling of up z) contradicts this up: give up alone")
        return up


class TextureOptions(_Options):
    """Visibility, view selection, atlas and baking."""

    texel_size: Union[Literal["auto"], PositiveFloat] = Field(
        "auto", description='scene units per texel, or "auto": each chart at the resolution its photo '
                            "offers on its faces (all charts scaled down together when the atlas would "
                            "not fit max_pages pages)")
    max_page_size: PositiveInt = Field(8192, description="largest atlas page side, texels")
    max_pages: PositiveInt = Field(4, description="with texel_size auto: at most this many pages")
    gutter: int = Field(4, ge=1, le=64, description="texels of padding around every chart, filled outward")
    view_selection: Literal["best", "graphcut"] = Field(
        "graphcut", description="best: the best-scoring photo per face; graphcut: view score traded "
                                "against seams (alpha-expansion, labelling.py)")
    seam_cost: float = Field(
        2.0, ge=0.0, description="graphcut: view score (photo pixels^2) a seam costs per photo pixel of its length")
    seam_colour_scale: PositiveFloat = Field(
        5.0, description="graphcut: colour step across a seam (levels 0-255) that doubles its cost, so "
                         "seams go where the photos agree")
    levelling: Literal["off", "gain_offset", "curve"] = Field(
        "curve", description="colour levelling between photos before baking: a gain and offset, or a "
                             "smooth tone curve, per photo and channel (levelling.py)")
    seam_blending: bool = Field(False, description="spread the colour step left at seams over nearby faces "
                                                   "(seam_blending.py; off by default: on the synthetic tests its "
                                                   "per-vertex measurements are noisier than the step levelling leaves)")
    seam_blend_rings: PositiveFloat = Field(
        6.0, description="seam blending: the correction fades over about this many rings of faces")
    outlier_rejection: bool = Field(
        True, description="a photo that shows on a face what its other photos do not (a passer-by, a car) "
                          "does not paint it (consistency.py)")
    outlier_threshold: PositiveFloat = Field(
        40.0, description="outliers: colour distance from the photos' median, levels 0-255")
    outlier_min_fraction: float = Field(
        0.3, gt=0.0, le=1.0, description="outliers: share of a face's samples a photo must be off at "
                                         "(a transient covers most of them; a mesh a few pixels off the "
                                         "surface only the texture edges)")
    score: Literal["area", "area_angle", "area_angle_border"] = Field(
        "area_angle_border", description="view score per face and photo; see view_selection.py")
    min_angle_cos: float = Field(0.1, ge=0.0, le=1.0,
                                 description="photos seeing a face more obliquely than acos(this) do not paint it")
    chart_strategy: Literal["auto", "xatlas", "front_planes"] = Field(
        "auto", description="xatlas: xatlas's own charts; front_planes: charts of connected faces "
                            "with the same view laid flat on their front plane, packed on shelves; "
                            "auto: xatlas up to xatlas_max_faces faces")
    # xatlas's chart computation grows faster than the faces (here: 0.3 s at 5k faces, 1.4 s at
    # 20k, several seconds beyond) while front planes take 0.02 s with the same PSNR (a 20k-face
    # curved object: 40.92 / 41.11 dB both) on a page about 20 % larger.
    xatlas_max_faces: PositiveInt = Field(
        5000, description="auto chart strategy: xatlas up to this many faces, front_planes above")
    visibility_resolution: PositiveInt = Field(
        1024, description="long side, pixels, of the depth map ray cast per photo for occlusion")
    depth_tolerance: PositiveFloat = Field(
        0.01, description="a point is hidden when something is nearer than (1 - this) x its depth")
    strict: bool = Field(False, description="fail on a missing or unreadable photo instead of skipping it")
    unseen_fill: Literal["smooth", "flat", "mark"] = Field(
        "smooth", description="texels no photo sees: smooth (membrane fill from the chart's painted "
                              "texels), flat (one colour per hole, the mean around it) or mark (unseen_colour)")
    unseen_colour: list[Annotated[int, Field(ge=0, le=255)]] = Field(
        default_factory=lambda: [255, 0, 255], min_length=3, max_length=3,
        description="with unseen_fill mark: R G B (0-255) of the texels no photo sees")
    allow_photos_outside: bool = Field(
        False, description="read photos whose COLMAP image name (../x.jpg, an absolute path) or a symlink "
                           "in the photos folder leads outside that folder; off: such photos are refused")
    threads: Union[PositiveInt, None] = Field(
        None, description="worker threads for the stages that work per photo or per page; None: all "
                          "cores. The output is the same, byte for byte, for every value")
