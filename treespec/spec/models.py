"""Pydantic models of the treespec YAML format, version 1.

These models check the shape of a spec (fields, types, simple ranges); the
semantic pass in :mod:`treespec.tree` checks names, dimensions and the tree
structure. Values that may be runtime parameters accept ``"$name"``.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import (
    AllowInfNan,
    BaseModel,
    ConfigDict,
    Discriminator,
    Field,
    StringConstraints,
    Tag,
    model_validator,
)

SPEC_VERSION = 1
# the resolve is an unrolled Cholesky of dof^3 / 6 multiply-adds in straight-line code:
# 64 dof compile in seconds, 1000 did not compile in 300 s
MAX_DOF = 64

ParamRef = Annotated[str, StringConstraints(pattern=r"^\$[A-Za-z_][A-Za-z0-9_]*$")]
# a letter, then letters, digits and single underscores: every name becomes part of
# CasADi function names and C identifiers, which allow no leading or double underscore
Name = Annotated[str, StringConstraints(pattern=r"^[A-Za-z](_?[A-Za-z0-9])*$")]
Vector = list[float]
VectorOrRef = Vector | ParamRef
ScalarOrRef = float | ParamRef
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class Model(BaseModel):
    # NaN and infinity are refused in every number of a spec (YAML reads .nan and .inf);
    # the few fields where infinity means something say so with LimitValue
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


LimitValue = Annotated[float, AllowInfNan(True)]  # +-inf: unbounded; NaN refused in robot.py


# --------------------------------------------------------------------- robot
class UrdfRobotSpec(Model):
    """A fixed-base robot from a URDF file or an example-robot-data name."""

    urdf: str = Field(description="path relative to the spec file, or a robot name ('panda')")
    joints: list[str] | None = Field(None, description="active joints in order; default: all")
    locked: dict[str, float] = Field(default_factory=dict, description="locked joints and values")


class PointRobotSpec(Model):
    """An abstract point system: q in R^dof, no URDF (tests, 2-D learning)."""

    dof: Annotated[int, Field(ge=1, le=MAX_DOF)]
    lower: list[LimitValue] | None = Field(None, description="optional lower limits, one per "
                                           "dof; -.inf for unbounded")
    upper: list[LimitValue] | None = Field(None, description="optional upper limits, one per "
                                           "dof; .inf for unbounded")


def _robot_kind(value) -> str | None:
    if isinstance(value, dict):
        if "urdf" in value:
            return "urdf"
        if "dof" in value:
            return "point"
        return None
    return "urdf" if isinstance(value, UrdfRobotSpec) else "point" \
        if isinstance(value, PointRobotSpec) else None


RobotSpec = Annotated[
    Annotated[UrdfRobotSpec, Tag("urdf")] | Annotated[PointRobotSpec, Tag("point")],
    Discriminator(_robot_kind, custom_error_type="robot_kind",
                  custom_error_message="a robot needs 'urdf' (a URDF file or an "
                  "example-robot-data name) or 'dof' (a point system)"),
]


class RootSpec(Model):
    regularization: NonNegative = Field(0.02, description="eps_r in (M_r + eps_r I)^-1 p_r")


# ---------------------------------------------------------------- edge maps
class FramePointMap(Model):
    """A point fixed in a URDF frame, in world coordinates (R^3)."""

    type: Literal["frame_point"]
    frame: str
    offset: Annotated[Vector, Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]


class FrameAxisMap(Model):
    """A unit axis of a frame, in world coordinates (R^3)."""

    type: Literal["frame_axis"]
    frame: str
    axis: Literal["x", "y", "z"] = "z"


class FrameRotationMap(Model):
    """The nine entries of a frame's rotation matrix, row-major (R^9)."""

    type: Literal["frame_rotation"]
    frame: str


class SphereDistanceMap(Model):
    """Distance from the parent's point to a sphere's surface (R^1)."""

    type: Literal["sphere_distance"]
    center: VectorOrRef
    radius: ScalarOrRef = 0.0


class PlaneDistanceMap(Model):
    """Signed distance from the parent's point to a plane, positive on the normal's side."""

    type: Literal["plane_distance"]
    normal: VectorOrRef
    point: VectorOrRef | None = None
    offset: ScalarOrRef = 0.0


class ObjectDistanceMap(Model):
    """Signed distance (m, negative inside) from the parent's point to a scene object's
    surface, less ``radius`` (a robot body's sphere around the point)."""

    type: Literal["object_distance"]
    object: str = Field(description="a name in the spec's scene")
    radius: Annotated[float, Field(ge=0)] = Field(0.0, description="subtracted from the "
                                                  "distance (m): the sphere's radius")


class PointDistanceMap(Model):
    """Distance (m) between a point on one URDF frame and a point on another, less
    ``radius`` (the two spheres' radii together): self-collision pairs."""

    type: Literal["point_distance"]
    frame: str
    offset: Annotated[Vector, Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]
    other_frame: str
    other_offset: Annotated[Vector, Field(min_length=3, max_length=3)] = [0.0, 0.0, 0.0]
    radius: Annotated[float, Field(ge=0)] = 0.0


class JointsMap(Model):
    """A subset of the parent's coordinates, by joint name (from root) or index."""

    type: Literal["joints"]
    joints: list[str | int] = Field(min_length=1)


class AffineMap(Model):
    """y = A x + b."""

    type: Literal["affine"]
    A: list[Vector] = Field(min_length=1)
    b: Vector | None = None


class ExpressionMap(Model):
    """One math expression per output, in ``x`` (the parent's coordinates) and parameters."""

    type: Literal["expression"]
    expr: list[str] = Field(min_length=1)


MapSpec = Annotated[
    FramePointMap | FrameAxisMap | FrameRotationMap | SphereDistanceMap | PlaneDistanceMap
    | ObjectDistanceMap | PointDistanceMap | JointsMap | AffineMap | ExpressionMap,
    Field(discriminator="type"),
]


class NodeSpec(Model):
    parent: str
    map: MapSpec


# ------------------------------------------------------------------- leaves
class ConstantMetric(Model):
    type: Literal["constant"]
    value: Positive


class DistanceMetric(Model):
    """Isotropic metric that blends from ``near`` at the goal to ``far`` away from it."""

    type: Literal["distance"]
    near: Positive
    far: Positive
    length: Positive = 0.2


MetricSpec = Annotated[ConstantMetric | DistanceMetric, Field(discriminator="type")]


class PoseGoalSpec(Model):
    """A goal given in a runtime pose parameter [x, y, z, qw, qx, qy, qz]: the point
    ``offset`` (in the pose's frame; default its origin), or the direction ``axis``."""

    pose: ParamRef
    offset: Annotated[Vector, Field(min_length=3, max_length=3)] | None = None
    axis: Annotated[Vector, Field(min_length=3, max_length=3)] | None = None

    @model_validator(mode="after")
    def _one(self):
        if self.offset is not None and self.axis is not None:
            raise ValueError("give offset (a point) or axis (a direction), not both")
        return self


GoalSpec = VectorOrRef | PoseGoalSpec


class AttractorLeaf(Model):
    type: Literal["attractor"]
    node: str
    goal: GoalSpec
    gain: Positive = 1.0
    max_speed: Positive = 0.5
    metric: Positive | MetricSpec = 10.0


class ObstacleLeaf(Model):
    type: Literal["obstacle"]
    node: str
    gain: Positive = 1.0e-3
    cutoff: Positive = 0.1
    metric: Positive = 10.0


class JointLimitsLeaf(Model):
    type: Literal["joint_limits"]
    node: str = "root"
    gain: Positive = 1.0e-3
    margin: NonNegative = 0.0
    cutoff: Positive = 0.3
    metric: Positive = 10.0


class PostureLeaf(Model):
    type: Literal["posture"]
    node: str = "root"
    rest: VectorOrRef | None = None
    gain: Positive = 1.0
    metric: Positive = 0.1


class RegularizerLeaf(Model):
    type: Literal["regularizer"]
    node: str
    metric: Positive = 0.1


class LearnedLeaf(Model):
    """A learnable leaf (paper IV.B): a latent diffeomorphism and a latent metric."""

    type: Literal["learned"]
    node: str
    goal: GoalSpec
    layers: Annotated[int, Field(ge=1, le=64)] = 10
    features: Annotated[int, Field(ge=1, le=4096)] = 200
    length_scale: Positive = 0.45
    hidden: list[Annotated[int, Field(ge=1, le=4096)]] = Field(default_factory=lambda: [128, 64],
                                                                min_length=1)
    metric_eps: Positive = 1.0e-3
    potential: Literal["quadratic", "soft"] = Field(
        "quadratic", description="the latent potential of e = phi(z) - phi(z*): quadratic "
        "|e|^2 / 2 (the paper's); soft sqrt(|e|^2 + l^2) - l, whose gradient has unit "
        "length far from the goal and is e / l near it (speed kept up to the goal, as "
        "recorded demonstrations move)")
    potential_length: Positive = Field(0.5, description="l of the soft potential before "
                                       "training (training adjusts it); about the size of "
                                       "the motion, in the node's units")
    seed: Annotated[int, Field(ge=0)] = 0


class CollisionLeaf(Model):
    """Keep robot bodies off scene objects: expands into one distance node and one
    obstacle barrier per (body sphere, object) pair (see docs/spec.md#collision)."""

    type: Literal["collision"]
    node: Literal["root"] = "root"
    bodies: Literal["all"] | Annotated[list[str], Field(min_length=1)] = Field(
        "all", description="names in the spec's bodies, or all")
    obstacles: Literal["all"] | Annotated[list[str], Field(min_length=0)] = Field(
        "all", description="names in the spec's scene, or all; [] for none")
    self_collision: list[Annotated[list[str], Field(min_length=2, max_length=2)]] = Field(
        default_factory=list, description="pairs of bodies kept apart: [[forearm, hand]]")
    gain: Positive = Field(1.0e-3, description="the barrier's gain (m^2/s)")
    cutoff: Positive = Field(0.1, description="distance (m) beyond which a pair is ignored")
    cutoffs: dict[str, Positive] = Field(default_factory=dict, description="per scene object, "
                                         "a cutoff (m) instead of cutoff: smaller for an object "
                                         "a goal lies next to (a support to place on)")
    metric: Positive = 10.0


LeafSpec = Annotated[
    AttractorLeaf | ObstacleLeaf | JointLimitsLeaf | PostureLeaf | RegularizerLeaf | LearnedLeaf
    | CollisionLeaf,
    Field(discriminator="type"),
]


class TrainSpec(Model):
    """Defaults of ``treespec train``; every field can be overridden on the command line."""

    demos: str | None = Field(None, description="an .npz file or a folder of CSV files, "
                              "relative to the spec")
    mode: Literal["end_to_end", "independent", "single_link", "joint_space"] = "end_to_end"
    single_link: str | None = Field(None, description="the learned leaf of single_link mode")
    weights: dict[str, Positive] = Field(default_factory=dict,
                                         description="lambda_k by task node; default 1")
    metric_penalty: NonNegative = Field(
        0.01, description="end_to_end: weight of the learned leaves' share of the root "
        "metric, tr(J^T M_k J) / tr(M_fixed), in the loss (docs/learning.md#metric-penalty)")
    epochs: Annotated[int, Field(ge=1)] = 200
    batch_size: Annotated[int, Field(ge=1)] = 256
    lr: Positive = 1.0e-4
    lr_schedule: Literal["constant", "cosine"] = Field(
        "constant", description="cosine: the learning rate decays from lr to lr_final over "
        "the epochs (half a cosine)")
    lr_final: NonNegative = Field(0.0, description="the last epoch's learning rate (cosine)")
    clip: NonNegative = Field(0.0, description="clip the gradient's norm to this per step; "
                              "0: no clipping")
    weight_decay: NonNegative = 1.0e-8
    compile: bool = Field(False, description="torch.compile the training step's loss: about 3x "
                          "faster epochs on CPU for a one-time compile (a minute the first "
                          "time, seconds from torch's cache); needs a C++ compiler")
    validation: Annotated[float, Field(ge=0, lt=1)] = 0.1
    patience: Annotated[int, Field(ge=1)] = 50
    seed: Annotated[int, Field(ge=0)] = 0
    trim: Annotated[float, Field(ge=0, lt=1)] = Field(
        0.0, description="drop each demonstration's first samples, until its joint speed "
        "reaches this fraction of its peak (a velocity policy cannot start from rest)")
    savgol_window: Annotated[int, Field(ge=3)] = 9
    savgol_order: Annotated[int, Field(ge=1)] = 3
    hidden: list[Annotated[int, Field(ge=1)]] = Field(default_factory=lambda: [256, 256],
                                                      description="joint_space MLP layers")


# -------------------------------------------------------------------- scene
Position = Annotated[Vector, Field(min_length=3, max_length=3)] | ParamRef
Angles = Annotated[Vector, Field(min_length=3, max_length=3)] | ParamRef


class BoxObject(Model):
    """A box of full side lengths ``size`` (m) centred at ``position``, rotated by ``rpy``."""

    type: Literal["box"]
    size: Annotated[list[Positive], Field(min_length=3, max_length=3)]
    position: Position = Field(description="centre (m); may be a runtime parameter")
    rpy: Angles = Field([0.0, 0.0, 0.0], description="roll, pitch, yaw (rad); may be a "
                        "runtime parameter")


class SphereObject(Model):
    type: Literal["sphere"]
    radius: Positive
    position: Position


class CylinderObject(Model):
    """A cylinder along its local z axis, ``length`` (m) long, centred at ``position``."""

    type: Literal["cylinder"]
    radius: Positive
    length: Positive
    position: Position
    rpy: Angles = [0.0, 0.0, 0.0]


class CapsuleObject(Model):
    """The points within ``radius`` of a segment ``length`` long along the local z axis."""

    type: Literal["capsule"]
    radius: Positive
    length: Positive
    position: Position
    rpy: Angles = [0.0, 0.0, 0.0]


SceneObject = Annotated[BoxObject | SphereObject | CylinderObject | CapsuleObject,
                        Field(discriminator="type")]


# -------------------------------------------------------------------- bodies
class BodySphere(Model):
    offset: Annotated[Vector, Field(min_length=3, max_length=3)] = Field(
        description="centre in the link's frame (m)")
    radius: Positive = Field(description="m")


class BodySpec(Model):
    """Spheres fixed to a link: the robot's collision geometry as the tree sees it."""

    link: str = Field(description="a URDF frame (link) name")
    spheres: Annotated[list[BodySphere], Field(min_length=1)]


# --------------------------------------------------------------------- spec
class Spec(Model):
    """A whole treespec file."""

    treespec: int = Field(description="format version; this treespec reads version 1")
    name: Name
    robot: RobotSpec
    parameters: dict[Name, float | Vector] = Field(default_factory=dict)
    root: RootSpec = Field(default_factory=RootSpec)
    nodes: dict[Name, NodeSpec] = Field(default_factory=dict)
    leaves: dict[Name, LeafSpec] = Field(min_length=1)
    train: TrainSpec = Field(default_factory=TrainSpec)
    scene: dict[Name, SceneObject] = Field(default_factory=dict, description="objects in the "
                                           "world frame: the obstacles of object_distance "
                                           "maps and collision leaves, and the world that "
                                           "evaluation checks collisions against")
    bodies: dict[Name, BodySpec] = Field(default_factory=dict, description="spheres on the "
                                         "robot's links, for collision leaves")
    include: list[str] = Field(default_factory=list, description="files (relative to the "
                               "spec) whose bodies and scene sections are merged into this "
                               "spec's, e.g. the output of treespec spheres")
