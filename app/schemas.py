"""Request and response bodies, named by role (``DatasetCreate``, ``DatasetRead``, ...)."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

NAME_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9._-]{0,127}$"

# --- the ranges of the API's numbers (issue 19: every integer and float has one) ------

#: A per-sequence or synthesis semantic parameter (material, fit...): any real value a studio
#: would encode, far from float overflow.
ParameterValue = Annotated[float, Field(ge=-1e6, le=1e6)]
#: Semantic parameters: a number or a vector of at most 64 numbers.
Parameters = dict[str, ParameterValue | Annotated[list[ParameterValue], Field(max_length=64)]]
#: A body-shape value (Anny phenotypes are in [0, 1]).
ShapeValue = Annotated[float, Field(ge=0.0, le=1.0)]
#: Frames of inline motion arrays (an hour at 30 fps).
MAX_MOTION_FRAMES = 108_000
#: Joints per frame of inline motion arrays (Anny has 163).
MAX_MOTION_JOINTS = 512
#: A rotation-vector component, radians: any rotation needs at most pi; unwrapped sequences go
#: a few turns further.
MAX_ROTATION = 100.0
#: A root translation component, metres.
MAX_TRANSLATION_M = 10_000.0
#: Model version numbers.
MAX_VERSION = 10**9


class Strict(BaseModel):
    """Request bodies refuse unknown fields, so a typo is an error rather than a no-op."""

    model_config = ConfigDict(extra="forbid")


class Read(BaseModel):
    model_config = ConfigDict(from_attributes=True)


class ErrorRead(BaseModel):
    error: str = Field(description="stable machine-readable code, e.g. 'not_found'")
    detail: Any = Field(description="what went wrong; for data errors: message, file, frame...")


# --- studios and keys ------

class StudioCreate(Strict):
    name: str = Field(min_length=1, max_length=200)


class StudioRead(Read):
    id: str
    name: str
    created_at: datetime


class KeyCreate(Strict):
    name: str = Field(default="", max_length=200)
    role: Literal["member", "admin"] = "member"


class KeyRead(Read):
    id: str
    studio_id: str
    name: str
    role: str
    prefix: str
    created_at: datetime
    revoked_at: datetime | None
    last_used_at: datetime | None


class KeyCreated(KeyRead):
    key: str = Field(description="the API key; shown only this once")


class WhoAmI(BaseModel):
    key_id: str
    studio_id: str
    role: str


# --- uploads ------

class UploadRead(Read):
    id: str
    length: int
    offset: int
    state: str
    filename: str
    upload_metadata: dict[str, Any]
    created_at: datetime
    expires_at: datetime
    completed_at: datetime | None


# --- jobs ------

JobState = Literal["queued", "running", "succeeded", "failed", "cancelled"]


class JobRead(Read):
    id: str
    studio_id: str
    kind: str
    state: JobState
    stage: str
    progress: float
    result: dict[str, Any] | None
    error: dict[str, Any] | None
    attempts: int
    cancel_requested: bool
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    updated_at: datetime


class JobLogLineRead(Read):
    id: int
    at: datetime
    level: str
    message: str


class JobDetail(JobRead):
    log: list[JobLogLineRead] = []


class JobList(BaseModel):
    items: list[JobRead]


class DiagnosticJobCreate(Strict):
    kind: Literal["noop", "sleep"]
    params: dict[str, Any] = Field(
        default_factory=dict, description="sleep: {\"seconds\": 0-3600} (default 1); noop: "
        "none")


# --- datasets ------

class DatasetCreate(Strict):
    name: str = Field(pattern=NAME_PATTERN)
    description: str = Field(default="", max_length=5000)


class SequenceCreate(Strict):
    name: str = Field(pattern=NAME_PATTERN)
    clothing_upload_id: str = Field(
        description="a finished upload: OBJ/PLY zip or tar, NPZ, PC2, or a USD mesh cache")
    body_upload_id: str | None = Field(
        default=None, description="a finished upload of the body (.npz, see "
        "docs/dataset-format.md); omit it for a raw capture: the body is then estimated under "
        "the clothing (the clothing must be the whole dressed person)")
    rest_mesh_upload_id: str | None = Field(default=None, description="rest mesh for PC2 caches")
    format: Literal["zip", "tar", "npz", "pc2", "usd"] | None = Field(
        default=None, description="clothing file format; default: from the upload's filename"
    )
    fps: float | None = Field(default=None, gt=0, le=1000)
    units: Literal["auto", "m", "cm", "mm"] = Field(
        default="auto", description="length unit of the clothing file; 'auto' (the default) "
        "detects it: from the person's size for a raw capture, from the clothing's size on its "
        "body otherwise (logged). A declared unit the data contradict is refused")
    up_axis: Literal["auto", "y", "z"] = Field(
        default="auto", description="up axis of the clothing file; 'auto' (the default) "
        "detects it: the person's longest extent for a raw capture, the orientation that puts "
        "the clothing on its body otherwise (logged). A declared axis the data contradict is "
        "refused")
    parameters: Parameters = Field(
        default_factory=dict, description="per-sequence semantic parameters (material, fit...): "
        "numbers in [-1e6, 1e6] or lists of at most 64 of them"
    )


class SequencesAdd(Strict):
    sequences: list[SequenceCreate] = Field(min_length=1, max_length=1000)
    body_model: str = Field(
        default="anny:anny", description="body model fitted to sequences without a body "
        "upload ('anny:<topology>')")
    estimation: dict[str, Any] = Field(
        default_factory=dict, description="body-estimation options (docs/estimation.md), "
        "each optional, the service's protocol by default: init_iterations, track_iterations "
        "and refine_iterations (integers >= 1: effort, speed against fit), threads (integer "
        ">= 1), margin (metres >= 0 the body keeps inside the clothing), hand_weight (>= 0, 1 "
        "for data whose hands are modelled), lowpass_frames (integer >= 0, 0 and 1: no "
        "low-pass); any other name is refused")


class BundleAdd(Strict):
    upload_id: str = Field(description="a finished upload of a dataset bundle (zip)")


class SequenceRead(Read):
    id: str
    name: str
    state: str
    sha256: str | None
    n_frames: int | None
    n_vertices: int | None
    created_at: datetime
    # read from the row's ``source`` (``metadata`` is SQLAlchemy's own attribute on a model)
    metadata: dict[str, Any] = Field(
        default_factory=dict, validation_alias="source",
        description="how the sequence was ingested: parameters, units, and for an estimated "
        "body its model and per-frame outside_fraction / outside_max_mm")


class DatasetRead(Read):
    id: str
    name: str
    description: str
    created_at: datetime
    sequences: list[SequenceRead] = []
    content_hash: str | None = None


class DatasetList(BaseModel):
    items: list[DatasetRead]


class GarmentSize(Strict):
    """A garment's size as ratios to the body (clothlayer.garment_sizes); missing: its default."""

    length: float | None = Field(
        default=None, ge=0.1, le=1.0,
        description="skirt: of waist-to-floor (0.1-0.95, default 0.45); dress: chest band to "
        "hem / chest band to floor (0.2-0.95, 0.55); tshirt: neck base to hem / neck base to "
        "crotch (0.4-1, 0.85); trousers: of waist-to-floor (0.2-0.95, 0.8)")
    width: float | None = Field(
        default=None, ge=1.0, le=4.0,
        description="skirt, dress: hem circumference / hip girth (1-4, default 1.6 and 1.8); "
        "trousers: leg girth above the hem / the body leg's (1-3, 1.4)")
    sleeve: float | None = Field(default=None, ge=0.05, le=0.9,
                                 description="tshirt only: sleeve / arm length (default 0.3)")
    girth: float | None = Field(
        default=None, ge=1.0, le=2.0,
        description="tshirt only: girth above the hem / the body's there (default 1.2)")


class WalkMotion(Strict):
    """The motion: Anny's procedural walk (speed) or an uploaded BVH clip (bvh_upload_id)."""

    # ``speed`` and the BVH-only fields exclude each other: app.services.simulation refuses a
    # mix naming the field (a model validator could only name ``motion``)

    frames: int = Field(default=60, ge=2, le=600, description="recorded frames (of a BVH clip: "
                        "from start_frame, counted after resampling to fps)")
    fps: float = Field(default=30.0, gt=0, le=240, description="frame rate of the sequences; "
                       "a BVH clip is resampled to it")
    speed: float = Field(default=1.0, ge=0.0, le=3.0,
                         description="procedural walk only: forward speed, m/s")
    bvh_upload_id: str | None = Field(
        default=None, description="a completed upload of a BVH clip, retargeted onto the body "
        "instead of the walk")
    start_frame: int | None = Field(
        default=None, ge=0, le=10**6,
        description="BVH only: first frame of the window, at fps (default 0)")
    units: Literal["m", "cm", "mm"] | None = Field(
        default=None, description="BVH only: length unit of the file (default cm)")
    mirror: bool = Field(
        default=False, description="simulate the motion mirrored left-right "
        "(clothlayer.motion.mirror; augmentation: list the motion twice for both)")


class SimulatedDatasetCreate(Strict):
    """A dataset of simulated garments: every material x size x motion on one body."""

    name: str = Field(pattern=NAME_PATTERN)
    description: str = Field(default="", max_length=5000)
    body_model: str = Field(default="anny:anny", description="the collider ('anny:<topology>')")
    shape: dict[str, ShapeValue] = Field(
        default_factory=dict, description="Anny phenotypes, each in [0, 1] (names checked by "
        "the job)")
    materials: list[str | dict[str, Any]] = Field(
        default_factory=lambda: list[str | dict[str, Any]](["cotton"]), min_length=1, max_length=32,
        description="preset names (clothlayer MATERIAL_PRESETS) or parameter maps such as "
        "{\"preset\": \"silk\", \"density\": 0.1}; out-of-range values are refused")
    garment: Literal["skirt", "dress", "tshirt", "trousers"] = Field(
        default="skirt", description="procedural garment (clothlayer.garment_sizes)")
    sizes: list[GarmentSize] = Field(default_factory=lambda: [GarmentSize()], min_length=1,
                                     max_length=32)
    motion: WalkMotion = Field(default_factory=WalkMotion,
                               description="one motion (or give motions instead)")
    motions: list[WalkMotion] | None = Field(
        default=None, min_length=1, max_length=16,
        description="several motions, each simulated for every material x size, all at one "
        "fps; exclusive with motion")
    substeps: int = Field(default=10, ge=1, le=100)
    iterations: int = Field(default=5, ge=1, le=50)
    preroll_frames: int = Field(default=20, ge=0, le=300)
    rings: int = Field(default=16, ge=2, le=128, description="skirt/dress resolution: rings")
    around: int = Field(default=48, ge=8, le=256, description="skirt/dress resolution: around")
    subdivisions: int = Field(default=0, ge=0, le=2, description="tshirt/trousers resolution: "
                              "midpoint subdivisions of the body's triangles")


class SimulationAccepted(BaseModel):
    job: JobRead
    dataset: DatasetRead


class IngestAccepted(BaseModel):
    job: JobRead
    dataset: DatasetRead


# --- models ------

class TrainingConfigIn(Strict):
    """Training options (clothlayer ``TrainingConfig``); a missing one keeps its default."""

    n_components: int | None = Field(
        default=None, ge=1, le=10_000, description="PCA components (1-10000; null: all; "
        "default 40)")
    target_error_mm: float | None = Field(
        default=None, gt=0, le=1000, description="instead of n_components: the fewest "
        "components under this training error, mm (0-1000)")
    n_fuzzy: int | None = Field(default=None, ge=1, le=32,
                                description="body vertices per clothing vertex (1-32)")
    hidden_units: list[Annotated[int, Field(ge=1, le=4096)]] | None = Field(
        default=None, min_length=1, max_length=8,
        description="hidden layer sizes (1-8 layers of 1-4096 units)")
    max_iterations: int | None = Field(default=None, ge=1, le=100_000,
                                       description="L-BFGS iteration cap (1-100000)")
    validation_fraction: float | None = Field(
        default=None, ge=0, lt=1, description="share of training frames for early stopping "
        "([0, 1))")
    test_fraction: float | None = Field(
        default=None, ge=0, lt=1, description="share of each sequence's frames held out "
        "([0, 1))")
    parameter_noise: float | None = Field(
        default=None, ge=0, le=10, description="noise on per-sequence parameters, in units "
        "of their spread (0-10)")
    noise_copies: int | None = Field(default=None, ge=0, le=64,
                                     description="noisy replicas of each frame (0-64)")
    reduce_parameters: dict[str, Annotated[int, Field(ge=1, le=64)]] | None = Field(
        default=None, description="vector parameters reduced by PCA first: name -> "
        "components (1-64)")
    reference_sequence: str | None = Field(
        default=None, max_length=128, description="sequence used for the association")
    reference_frame: int | None = Field(default=None, ge=0, le=10**6,
                                        description="its frame (0-1000000)")
    association_frames: int | None = Field(
        default=None, ge=1, le=64, description="frames the association is made on; each "
        "clothing vertex keeps the one whose offsets vary least over the training frames "
        "(1-64, 1: the reference frame alone)")
    seed: int | None = Field(default=None, ge=0, le=2**32 - 1,
                             description="random seed (0-4294967295)")
    feature_smoothing: int | None = Field(
        default=None, ge=1, le=31, description="frames of the motion features' moving "
        "average (1-31, 1: off)")

    def options(self) -> dict[str, Any]:
        """The options the request set, for ``TrainingConfig.from_dict``."""
        return self.model_dump(exclude_unset=True)


class VersionCreate(Strict):
    dataset_id: str
    config: TrainingConfigIn = Field(default_factory=TrainingConfigIn,
                                     description="training options (clothlayer TrainingConfig)")


class VersionRead(BaseModel):
    number: int
    model: str
    job_id: str
    dataset_id: str
    dataset_hash: str
    created_at: datetime
    aliases: list[str] = []
    manifest: dict[str, Any] = {}


class ModelRead(BaseModel):
    name: str
    created_at: datetime
    versions: list[int]
    aliases: dict[str, int]


class ModelList(BaseModel):
    items: list[ModelRead]


class AliasSet(Strict):
    version: int = Field(ge=1, le=MAX_VERSION)


class AliasRead(BaseModel):
    model: str
    alias: str
    version: int


# --- synthesis ------

RotationVector = Annotated[
    list[Annotated[float, Field(ge=-MAX_ROTATION, le=MAX_ROTATION)]],
    Field(min_length=3, max_length=3)]
Translation = Annotated[
    list[Annotated[float, Field(ge=-MAX_TRANSLATION_M, le=MAX_TRANSLATION_M)]],
    Field(min_length=3, max_length=3)]


class MotionArrays(Strict):
    pose: list[Annotated[list[RotationVector], Field(min_length=1, max_length=MAX_MOTION_JOINTS)]
               ] = Field(
        min_length=1, max_length=MAX_MOTION_FRAMES,
        description=f"(T, J, 3) joint rotation vectors, radians, each component within "
        f"+-{MAX_ROTATION:g}; the same J on every frame; T at most {MAX_MOTION_FRAMES}")
    translation: list[Translation] = Field(
        min_length=1, max_length=MAX_MOTION_FRAMES,
        description=f"(T, 3) root translation, metres, each within +-{MAX_TRANSLATION_M:g}")
    fps: float = Field(default=30.0, gt=0, le=1000)

    @field_validator("pose")
    @classmethod
    def _same_joints(cls, pose: list[list[list[float]]]) -> list[list[list[float]]]:
        joints = len(pose[0])
        for t, frame in enumerate(pose):
            if len(frame) != joints:
                raise ValueError(f"frame {t} has {len(frame)} joints, frame 0 has {joints}: "
                                 "pose must be (T, J, 3)")
        return pose

    @field_validator("translation")
    @classmethod
    def _same_frames(cls, translation: list[list[float]], info: ValidationInfo
                     ) -> list[list[float]]:
        pose = info.data.get("pose")
        if pose is not None and len(pose) != len(translation):
            raise ValueError(f"translation has {len(translation)} frames but pose has "
                             f"{len(pose)}")
        return translation


#: Frames of a procedural walk: ten minutes at 30 fps (a walk costs nothing to ask for, so its
#: length is bounded here rather than by the request's size).
MAX_WALK_FRAMES = 18_000


class WalkInput(Strict):
    """Anny's procedural walk (clothlayer.motion.WalkParameters), as the CLI's ``--walk``.

    The defaults are WalkParameters'; the ranges keep the gait a walk or a run."""

    frames: int = Field(default=60, ge=1, le=MAX_WALK_FRAMES, description="number of frames")
    speed: float = Field(default=1.0, ge=0.0, le=3.0, description="forward speed, m/s")
    cadence: float = Field(default=0.9, ge=0.0, le=3.0, description="gait cycles per second")
    hip_amplitude: float = Field(default=0.45, ge=0.0, le=1.2,
                                 description="thigh swing amplitude, radians")
    knee_amplitude: float = Field(default=0.7, ge=0.0, le=2.0,
                                  description="peak knee bend, radians")
    arm_amplitude: float = Field(default=0.35, ge=0.0, le=1.5,
                                 description="arm swing amplitude, radians")
    twist: float = Field(default=0.08, ge=0.0, le=0.5,
                         description="torso twist amplitude, radians")
    turn_rate: float = Field(default=0.0, ge=-3.2, le=3.2,
                             description="heading change, radians per second")
    phase: float = Field(default=0.0, ge=-6.3, le=6.3,
                         description="cycle phase at frame 0, radians")


class MotionInput(Strict):
    """Exactly one of: inline arrays, an uploaded BVH, a stored dataset sequence, a walk."""

    arrays: MotionArrays | None = None
    bvh_upload_id: str | None = None
    sequence_id: str | None = None
    walk: WalkInput | None = Field(
        default=None, description="a procedural walk on the model's body, at fps")
    fps: float | None = Field(
        default=None, gt=0, le=1000,
        description="frame rate of inline arrays or a stored sequence (overrides theirs); for "
        "a BVH clip the output rate it is resampled to, for a walk its rate (default: the "
        "model's)")


class SynthesisCreate(Strict):
    shape: dict[str, ShapeValue] = Field(default_factory=dict,
                                         description="body shape (phenotypes, each in [0, 1])")
    motion: MotionInput
    parameters: Parameters = Field(
        default_factory=dict, description="semantic parameters by the names used in training "
        "(numbers in [-1e6, 1e6] or lists of at most 64)"
    )
    include_body: bool = False
    extrapolation: Literal["bounded", "free"] = Field(
        default="bounded", description="bounded: inputs and PCA coefficients saturate softly "
        "at their training ranges; free: the bare regression")
    resolve_collisions: bool = Field(
        default=True, description="move garment vertices inside the body out, with their "
        "neighbours")


class QualityRead(BaseModel):
    """The core's quality report of a synthesized sequence (clothlayer.synthesis.quality)."""

    penetration_max_mm: float = Field(description="deepest garment vertex inside the body")
    penetration_share: float = Field(
        description="share of garment vertices (all frames) more than 2 mm inside the body")
    penetration_share_worst_frame: float
    stretch_min: float = Field(description="edge length over the training garment's")
    stretch_mean: float
    stretch_max: float
    training_stretch_max: float | None
    motion_stretch_max: float = Field(
        description="the mean garment's carried by the body through the same frames")
    jitter_mm: float = Field(description="mean second difference of the vertices, mm/frame²")
    training_jitter_mm: float | None = Field(
        description="the training data's, at the synthesis frame rate (None: not stored)")
    motion_jitter_mm: float = Field(
        description="the mean garment's carried by the body through the same frames")
    max_vertex_speed: float = Field(description="fastest vertex between two frames, m/s")
    training_max_vertex_speed: float | None
    inputs_out_of_range: dict[str, float] = Field(
        description="per input column that left its training range, the share of frames")
    frames_out_of_range: float
    resolved_max_mm: float | None = Field(
        description="deepest vertex inside the body before the collision pass (None: off)")
    resolved_share: float = Field(
        description="share of garment vertices the collision pass moved out of the body")
    verdict: Literal["ok", "warning", "poor"]
    reasons: list[str]


class ResultRead(BaseModel):
    id: str
    model: str
    version: int
    n_frames: int
    n_vertices: int
    warnings: list[str]
    quality: QualityRead | None = Field(
        default=None, description="quality report and verdict (None for results made before "
        "it existed)")
    created_at: datetime
    downloads: dict[str, str]


class SynthesisAccepted(BaseModel):
    job: JobRead
    warnings: list[str] = []


class HealthRead(BaseModel):
    status: str
    checks: dict[str, str] = {}


# --- dashboard actions ------

class AliasPromote(Strict):
    """Move an alias after confirmation: ``expected_current`` is the version the admin saw."""

    alias: str = Field(default="production", pattern=NAME_PATTERN)
    version: int = Field(ge=1, le=MAX_VERSION)
    expected_current: int | None = Field(
        default=None, ge=1, le=MAX_VERSION,
        description="the version the alias points at now (null: unset); 409 if not"
    )


class AliasChangeRead(Read):
    id: int
    model_id: str
    alias: str
    from_version: int | None
    to_version: int | None
    key_id: str | None
    via: str
    at: datetime


# --- the body model ------


class ShapeParameterRead(BaseModel):
    name: str
    min: float = Field(description="smallest accepted value")
    max: float = Field(description="largest accepted value")
    default: float = Field(description="the value of a parameter left out of a request's shape")
    description: str = Field(description="what the ends of the range mean")


class ArrayLayoutRead(BaseModel):
    shape: list[int | str] = Field(description="array shape; 'T' is the number of frames")
    units: str
    representation: str | None = None
    description: str


class BodyFrameRead(BaseModel):
    units: str = Field(description="length unit of body and clothing positions")
    up_axis: str
    facing: str = Field(description="the direction the rest pose faces")


class BodyModelRead(BaseModel):
    """How to build ``motion.arrays`` and ``shape`` for a synthesis request."""

    name: str = Field(description="the body model identifier, 'anny:<topology>'")
    kind: str
    topology: str
    topologies: list[str] = Field(description="topologies the identifier may name")
    joint_names: list[str] = Field(description="joints in pose order: pose[:, j] is joint j")
    joint_parents: list[int] = Field(description="parent index of each joint (-1: the root)")
    shape_parameters: list[ShapeParameterRead] = Field(
        description="the names a request's shape may use, in the model's order, with ranges")
    pose: ArrayLayoutRead
    translation: ArrayLayoutRead
    frame: BodyFrameRead
