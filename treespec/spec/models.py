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

ParamRef = Annotated[str, StringConstraints(pattern=r"^\$[A-Za-z_][A-Za-z0-9_]*$",
                                            max_length=65)]
# a letter, then letters, digits and single underscores: every name becomes part of
# CasADi function names and C identifiers, which allow no leading or double underscore;
# at most MAX_NAME characters, so that every file name made from one (a saved policy's
# <role>.casadi, the export's <name>.c) stays far below the file systems' 255 bytes
MAX_NAME = 64
Name = Annotated[str, StringConstraints(pattern=r"^[A-Za-z](_?[A-Za-z0-9])*$",
                                        max_length=MAX_NAME)]
Vector = list[float]
VectorOrRef = Vector | ParamRef
ScalarOrRef = float | ParamRef
Positive = Annotated[float, Field(gt=0)]
NonNegative = Annotated[float, Field(ge=0)]


class Model(BaseModel):
    # NaN and infinity are refused in every number of a spec (YAML reads .nan and .inf);
    # the few fields where infinity means something say so with LimitValue
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, defer_build=True)


LimitValue = Annotated[float, AllowInfNan(True)]  # +-inf: unbounded; NaN refused in robot.py


# --------------------------------------------------------------------- robot
PerJoint = Annotated[float, AllowInfNan(True)] | list[Annotated[float, AllowInfNan(True)]]


class CommandLimits(Model):
    """What the robot's joint velocity interface accepts: the policy's velocity is bounded
    by ``velocity``, and the rate-limited step keeps its commands within all three."""

    velocity: PerJoint | None = Field(None, description="rad/s (m/s for prisms), a value or "
                                      "one per active joint; default: the URDF's <limit "
                                      "velocity> (none for a point system); .inf: unbounded")
    acceleration: PerJoint | None = Field(None, description="rad/s^2 between ticks of the "
                                          "rate-limited step, a value or one per joint")
    jerk: PerJoint | None = Field(None, description="rad/s^3 between ticks of the "
                                  "rate-limited step, a value or one per joint")


class UrdfRobotSpec(Model):
    """A fixed-base robot from a URDF file or an example-robot-data name."""

    urdf: str = Field(description="path relative to the spec file, or a robot name ('panda')")
    joints: list[str] | None = Field(None, description="active joints in order; default: all")
    locked: dict[str, float] = Field(default_factory=dict, description="locked joints and values")
    limits: CommandLimits = Field(default_factory=CommandLimits,
                                  description="command limits of the joint velocity interface")


class PointRobotSpec(Model):
    """An abstract point system: q in R^dof, no URDF (tests, 2-D learning)."""

    dof: Annotated[int, Field(ge=1, le=MAX_DOF)] = Field(
        description="number of coordinates of q (1 to 64)")
    lower: list[LimitValue] | None = Field(None, description="optional lower limits, one per "
                                           "dof; -.inf for unbounded")
    upper: list[LimitValue] | None = Field(None, description="optional upper limits, one per "
                                           "dof; .inf for unbounded")
    limits: CommandLimits = Field(default_factory=CommandLimits,
                                  description="command limits (velocity bounds the policy)")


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

    type: Literal["frame_point"] = Field(
        description="frame_point: a point fixed in a URDF frame (m, world coordinates)")
    frame: str = Field(description="a frame of the URDF (link or joint frame)")
    offset: Annotated[Vector, Field(min_length=3, max_length=3)] = Field([0.0, 0.0, 0.0],
        description="the point in the frame's coordinates (m)")


class FrameAxisMap(Model):
    """A unit axis of a frame, in world coordinates (R^3)."""

    type: Literal["frame_axis"] = Field(
        description="frame_axis: a unit axis of a frame in world coordinates")
    frame: str = Field(description="a frame of the URDF")
    axis: Literal["x", "y", "z"] = Field("z", description="which of the frame's axes")


class FrameRotationMap(Model):
    """The nine entries of a frame's rotation matrix, row-major (R^9)."""

    type: Literal["frame_rotation"] = Field(
        description="frame_rotation: the frame's rotation matrix, row-major")
    frame: str = Field(description="a frame of the URDF")


class SphereDistanceMap(Model):
    """Distance from the parent's point to a sphere's surface (R^1)."""

    type: Literal["sphere_distance"] = Field(
        description="sphere_distance: distance to a sphere's surface (m)")
    center: VectorOrRef = Field(
        description="the sphere's centre (m, the parent's coordinates) or a parameter")
    radius: ScalarOrRef = Field(0.0, description="the sphere's radius (m) or a parameter")


class PlaneDistanceMap(Model):
    """Signed distance from the parent's point to a plane, positive on the normal's side."""

    type: Literal["plane_distance"] = Field(
        description="plane_distance: signed distance to a plane (m)")
    normal: VectorOrRef = Field(
        description="the plane's normal (normalised where used) or a parameter")
    point: VectorOrRef | None = Field(None,
        description="a point on the plane (m); default the origin")
    offset: ScalarOrRef = Field(0.0, description="subtracted from the distance (m)")


class ObjectDistanceMap(Model):
    """Signed distance (m, negative inside) from the parent's point to a scene object's
    surface, less ``radius`` (a robot body's sphere around the point)."""

    type: Literal["object_distance"] = Field(
        description="object_distance: signed distance to a scene object (m)")
    object: str = Field(description="a name in the spec's scene")
    radius: Annotated[float, Field(ge=0)] = Field(0.0, description="subtracted from the "
                                                  "distance (m): the sphere's radius")


class PointDistanceMap(Model):
    """Distance (m) between a point on one URDF frame and a point on another, less
    ``radius`` (the two spheres' radii together): self-collision pairs."""

    type: Literal["point_distance"] = Field(
        description="point_distance: distance between points on two frames (m)")
    frame: str = Field(description="the first point's URDF frame")
    offset: Annotated[Vector, Field(min_length=3, max_length=3)] = Field([0.0, 0.0, 0.0],
        description="the first point in its frame (m)")
    other_frame: str = Field(description="the second point's URDF frame")
    other_offset: Annotated[Vector, Field(min_length=3, max_length=3)] = Field([0.0, 0.0, 0.0],
        description="the second point in its frame (m)")
    radius: Annotated[float, Field(ge=0)] = Field(0.0,
        description="subtracted from the distance (m): both spheres' radii")


class JointsMap(Model):
    """A subset of the parent's coordinates, by joint name (from root) or index."""

    type: Literal["joints"] = Field(description="joints: a subset of the parent's coordinates")
    joints: list[str | int] = Field(min_length=1,
        description="joint names (from root) or indices into the parent's coordinates")


class AffineMap(Model):
    """y = A x + b."""

    type: Literal["affine"] = Field(description="affine: y = A x + b")
    A: list[Vector] = Field(min_length=1,
        description="rows of A, each as long as the parent's dimension")
    b: Vector | None = Field(None, description="offset, one per row of A; default zeros")


class ExpressionMap(Model):
    """One math expression per output, in ``x`` (the parent's coordinates) and parameters."""

    type: Literal["expression"] = Field(description="expression: one math expression per output")
    expr: list[str] = Field(min_length=1,
        description="expressions in x[i] (the parent's coordinates), numbers, parameters ($name) "
        "and sin, cos, sqrt, ... (docs/spec.md); never evaluated as code")


MapSpec = Annotated[
    FramePointMap | FrameAxisMap | FrameRotationMap | SphereDistanceMap | PlaneDistanceMap
    | ObjectDistanceMap | PointDistanceMap | JointsMap | AffineMap | ExpressionMap,
    Field(discriminator="type"),
]


class NodeSpec(Model):
    parent: str = Field(description="the parent node: root or another node")
    map: MapSpec = Field(description="the edge map from the parent's coordinates to this node's")


# ------------------------------------------------------------------- leaves
class ConstantMetric(Model):
    type: Literal["constant"] = Field(description="constant: M = value I")
    value: Positive = Field(description="the metric's scale (dimensionless weight)")


class DistanceMetric(Model):
    """Isotropic metric that blends from ``near`` at the goal to ``far`` away from it."""

    type: Literal["distance"] = Field(
        description="distance: M blends from near at the goal to far away from it")
    near: Positive = Field(description="the metric's scale at the goal")
    far: Positive = Field(description="the metric's scale far from the goal")
    length: Positive = Field(0.2,
        description="the blend's length scale (the node's units, m for points)")


MetricSpec = Annotated[ConstantMetric | DistanceMetric, Field(discriminator="type")]


class PoseGoalSpec(Model):
    """A goal given in a runtime pose parameter [x, y, z, qw, qx, qy, qz]: the point
    ``offset`` (in the pose's frame; default its origin), or the direction ``axis``."""

    pose: ParamRef = Field(
        description="a parameter of 7 numbers [x, y, z, qw, qx, qy, qz]: position (m) and unit "
        "quaternion")
    offset: Annotated[Vector, Field(min_length=3, max_length=3)] | None = Field(None,
        description="the goal point in the pose's frame (m); default its origin")
    axis: Annotated[Vector, Field(min_length=3, max_length=3)] | None = Field(None,
        description="a direction in the pose's frame: the goal is its world direction (an axis "
        "node's goal)")

    @model_validator(mode="after")
    def _one(self):
        if self.offset is not None and self.axis is not None:
            raise ValueError("give offset (a point) or axis (a direction), not both")
        return self


GoalSpec = VectorOrRef | PoseGoalSpec


class AttractorLeaf(Model):
    type: Literal["attractor"] = Field(description="attractor: pull the node to a goal")
    node: str = Field(description="the node whose coordinates are pulled")
    goal: GoalSpec = Field(
        description="the goal: a vector of the node's dimension, a parameter, or a goal in a pose "
        "parameter")
    gain: Positive = Field(1.0,
        description="k (1/s): the desired velocity is -k (z - goal) near the goal")
    max_speed: Positive = Field(0.5,
        description="the desired speed far from the goal (the node's units per s, m/s for points)")
    metric: Positive | MetricSpec = Field(10.0,
        description="the leaf's metric: a number s (M = s I) or a metric object")


class ObstacleLeaf(Model):
    type: Literal["obstacle"] = Field(description="obstacle: a barrier on a distance node")
    node: str = Field(description="a one-dimensional distance node (m)")
    gain: Positive = Field(1.0e-3,
        description="the barrier's gain (m^4/s: Phi = gain/2 (1/d - 1/cutoff)^2)")
    cutoff: Positive = Field(0.1,
        description="distance (m) beyond which the barrier and its metric are zero")
    metric: Positive = Field(10.0,
        description="the metric's scale at the obstacle (weight (1 - d/cutoff)^2)")


class JointLimitsLeaf(Model):
    type: Literal["joint_limits"] = Field(
        description="joint_limits: a barrier at each bounded joint's limits")
    node: str = Field("root", description="root (the joint space)")
    gain: Positive = Field(1.0e-3, description="the barriers' gain (rad^4/s for revolute joints)")
    margin: NonNegative = Field(0.0,
        description="the barriers sit this far inside the URDF limits (rad, m for prismatic "
        "joints)")
    cutoff: Positive = Field(0.3,
        description="distance from the margin (rad) beyond which a barrier is zero")
    metric: Positive = Field(10.0, description="the metric's scale at a limit")


class PostureLeaf(Model):
    type: Literal["posture"] = Field(description="posture: a weak pull to a rest configuration")
    node: str = Field("root", description="the node pulled (root: the joint space)")
    rest: VectorOrRef | None = Field(None,
        description="the rest value (rad on root) or a parameter; default on root the middle of "
        "each joint's range")
    gain: Positive = Field(1.0, description="k (1/s): the desired velocity is -k (z - rest)")
    metric: Positive = Field(0.1,
        description="the metric's scale (small: it acts in the others' null space)")


class RegularizerLeaf(Model):
    type: Literal["regularizer"] = Field(
        description="regularizer: zero desired velocity, a constant metric (damping)")
    node: str = Field(description="the node damped")
    metric: Positive = Field(0.1, description="the metric's scale")


class LearnedLeaf(Model):
    """A learnable leaf (paper IV.B): a latent diffeomorphism and a latent metric."""

    type: Literal["learned"] = Field(
        description="learned: a latent diffeomorphism and metric, trained by treespec train")
    node: str = Field(
        description="the node the leaf acts on (a point, an axis, a joint subset, ...)")
    goal: GoalSpec = Field(
        description="the goal: a vector of the node's dimension, a parameter, or a goal in a pose "
        "parameter")
    layers: Annotated[int, Field(ge=1, le=64)] = Field(10,
        description="coupling layers of the diffeomorphism")
    features: Annotated[int, Field(ge=1, le=4096)] = Field(200,
        description="random Fourier features per coupling layer")
    length_scale: Positive = Field(0.45,
        description="the features' length scale (the node's units, m for points)")
    hidden: list[Annotated[int, Field(ge=1, le=4096)]] = Field(
        default_factory=lambda: [128, 64], min_length=1,
        description="hidden layer widths of the metric network")
    metric_eps: Positive = Field(1.0e-3,
        description="added to the metric's Cholesky diagonal: M >= metric_eps^2 I")
    metric_form: Literal["cholesky", "goal_isotropic"] = Field(
        "cholesky", description="the latent metric: cholesky, M_d(w) = L(w) L(w)^T (the "
        "paper's); goal_isotropic, M_d(w) = a I + B B^T with B = L(w) - L(w*) and "
        "a = |L(w*)|_F^2 / n, a multiple of the identity at the goal, so the flow near the "
        "goal closes in on it at one rate in every direction, whatever the diffeomorphism "
        "(docs/learning.md#metric-form)")
    potential: Literal["quadratic", "soft"] = Field(
        "quadratic", description="the latent potential of e = phi(z) - phi(z*): quadratic "
        "|e|^2 / 2 (the paper's); soft sqrt(|e|^2 + l^2) - l, whose gradient has unit "
        "length far from the goal and is e / l near it (speed kept up to the goal, as "
        "recorded demonstrations move)")
    potential_length: Positive = Field(0.5, description="l of the soft potential before "
                                       "training (training adjusts it); about the size of "
                                       "the motion, in the node's units")
    seed: Annotated[int, Field(ge=0)] = Field(0, description="seed of the initial weights")


class CollisionLeaf(Model):
    """Keep robot bodies off scene objects: expands into one distance node and one
    obstacle barrier per (body sphere, object) pair (see docs/spec.md#collision)."""

    type: Literal["collision"] = Field(
        description="collision: keep the spec's bodies off scene objects (and each other)")
    node: Literal["root"] = Field("root",
        description="root (the leaf makes its own node of sphere centres)")
    bodies: Literal["all"] | Annotated[list[str], Field(min_length=1)] = Field(
        "all", description="names in the spec's bodies, or all")
    obstacles: Literal["all"] | Annotated[list[str], Field(min_length=0)] = Field(
        "all", description="names in the spec's scene, or all; [] for none")
    self_collision: list[Annotated[list[str], Field(min_length=2, max_length=2)]] = Field(
        default_factory=list, description="pairs of bodies kept apart: [[forearm, hand]]")
    gain: Positive = Field(1.0e-3, description="the barriers' gain (m^4/s: Phi = gain/2 "
                           "(1/d - 1/cutoff)^2)")
    cutoff: Positive = Field(0.1, description="distance (m) beyond which a pair is ignored")
    cutoffs: dict[str, Positive] = Field(default_factory=dict, description="per scene object, "
                                         "a cutoff (m) instead of cutoff: smaller for an object "
                                         "a goal lies next to (a support to place on)")
    metric: Positive = Field(10.0, description="the metric's scale at contact")


LeafSpec = Annotated[
    AttractorLeaf | ObstacleLeaf | JointLimitsLeaf | PostureLeaf | RegularizerLeaf | LearnedLeaf
    | CollisionLeaf,
    Field(discriminator="type"),
]


class TrainSpec(Model):
    """Defaults of ``treespec train``; every field can be overridden on the command line."""

    demos: str | None = Field(None, description="an .npz file or a folder of CSV files, "
                              "relative to the spec")
    ignore_columns: list[Annotated[str, Field(min_length=1, max_length=200)]] = Field(
        default_factory=list, max_length=1000, description="columns of the demonstrations "
        "that are not joints of the robot (a gripper command, a force, a label): left out "
        "when the demonstrations are read")
    mode: Literal["end_to_end", "independent", "single_link", "joint_space"] = Field("end_to_end",
        description="end_to_end (the paper's eq. 12), independent, single_link or joint_space")
    single_link: str | None = Field(None, description="the learned leaf of single_link mode")
    weights: dict[str, Positive] = Field(default_factory=dict,
                                         description="lambda_k by task node; default 1")
    metric_penalty: NonNegative = Field(
        0.01, description="end_to_end: weight of the learned leaves' share of the root "
        "metric, tr(J^T M_k J) / tr(M_fixed), in the loss (docs/learning.md#metric-penalty)")
    epochs: Annotated[int, Field(ge=1)] = Field(200, description="passes over the training states")
    batch_size: Annotated[int, Field(ge=1)] = Field(256, description="states per Adam step")
    lr: Positive = Field(1.0e-4, description="Adam's learning rate")
    lr_schedule: Literal["constant", "cosine"] = Field(
        "constant", description="cosine: the learning rate decays from lr to lr_final over "
        "the epochs (half a cosine)")
    lr_final: NonNegative = Field(0.0, description="the last epoch's learning rate (cosine)")
    clip: NonNegative = Field(0.0, description="clip the gradient's norm to this per step; "
                              "0: no clipping")
    weight_decay: NonNegative = Field(1.0e-8, description="Adam's weight decay")
    compile: bool = Field(False, description="torch.compile the training step's loss: about 3x "
                          "faster epochs on CPU for a one-time compile (a minute the first "
                          "time, seconds from torch's cache); needs a C++ compiler")
    validation: Annotated[float, Field(ge=0, lt=1)] = Field(0.1,
        description="fraction of the states held out for the validation loss; 0: every "
                    "state trains and the best epoch is the one of the lowest training loss")
    patience: Annotated[int, Field(ge=1)] = Field(50,
        description="stop after this many epochs without a better validation loss")
    seed: Annotated[int, Field(ge=0)] = Field(0, description="seed of the split and the batches")
    seeds: Annotated[int, Field(ge=1, le=64)] = Field(1,
        description="train this many seeds (seed, seed + 1, ...) and keep the one whose "
        "rollouts from the demonstrations' starts follow them best (or, for trees that "
        "cannot be rolled out in torch, the lowest validation loss); side by side, one "
        "per core; docs/learning.md#seeds")
    threads: Annotated[int, Field(ge=1, le=256)] = Field(
        1, description="torch threads of the training (of each seed's process): 1, because "
        "the learned leaves' steps are small and torch's threads wait for each other when "
        "another process keeps a core busy (docs/performance.md#training-threads)")
    precision: Literal["float64", "float32"] = Field(
        "float64", description="the floating-point type the training computes in: float32 "
        "steps take about half as long as float64's on CPU; the weights are saved, and the "
        "policy compiled and run, in float64 either way (docs/learning.md#precision)")
    rollout_iterations: Annotated[int, Field(ge=0, le=100000)] = Field(0,
        description="end_to_end: Adam steps of a rollout-matching phase after the epochs "
        "(Euler rollouts of the policy over windows of the demonstrations, each started "
        "from a demonstration state; docs/learning.md#rollout-matching); for trees whose "
        "leaves are all learned, on nodes that are affine in the joints; 0: none")
    rollout_horizon: Positive = Field(0.4, description="s, the length of a rollout window "
                                      "(at most a demonstration's duration)")
    rollout_steps: Annotated[int, Field(ge=1, le=100000)] | None = Field(
        None, description="the length of a rollout window in time steps of the "
        "demonstrations instead of rollout_horizon's seconds (the phase's cost grows with "
        "the steps; at most a demonstration's length)")
    rollout_lr: Positive = Field(1.0e-3, description="Adam's learning rate in the rollout "
                                 "phase")
    rollout_warmup: Annotated[float, Field(ge=0, le=1)] = Field(0.25,
        description="the rollout phase's learning rate rises linearly to rollout_lr over "
        "this fraction of its steps (0: from the first step)")
    trim: Annotated[float, Field(ge=0, lt=1)] = Field(
        0.0, description="drop each demonstration's first samples, until its joint speed "
        "reaches this fraction of its peak (a velocity policy cannot start from rest)")
    savgol_window: Annotated[int, Field(ge=3)] = Field(9,
        description="Savitzky-Golay window (samples) for velocities of demonstrations without them")
    savgol_order: Annotated[int, Field(ge=1)] = Field(3,
        description="Savitzky-Golay polynomial order")
    hidden: list[Annotated[int, Field(ge=1)]] = Field(default_factory=lambda: [256, 256],
                                                      description="joint_space MLP layers")

    @model_validator(mode="after")
    def _one_window_length(self):
        if self.rollout_steps is not None and "rollout_horizon" in self.model_fields_set:
            raise ValueError("rollout_horizon and rollout_steps both give the rollout "
                             "window's length: keep one")
        return self


# -------------------------------------------------------------------- scene
Position = Annotated[Vector, Field(min_length=3, max_length=3)] | ParamRef
Angles = Annotated[Vector, Field(min_length=3, max_length=3)] | ParamRef


class BoxObject(Model):
    """A box of full side lengths ``size`` (m) centred at ``position``, rotated by ``rpy``."""

    type: Literal["box"] = Field(description="box")
    size: Annotated[list[Positive], Field(min_length=3, max_length=3)] = Field(
        description="full side lengths (m) or a parameter")
    position: Position = Field(description="centre (m); may be a runtime parameter")
    rpy: Angles = Field([0.0, 0.0, 0.0], description="roll, pitch, yaw (rad); may be a "
                        "runtime parameter")


class SphereObject(Model):
    type: Literal["sphere"] = Field(description="sphere")
    radius: Positive = Field(description="radius (m) or a parameter")
    position: Position = Field(description="centre (m, world) or a parameter")


class CylinderObject(Model):
    """A cylinder along its local z axis, ``length`` (m) long, centred at ``position``."""

    type: Literal["cylinder"] = Field(description="cylinder, its axis along its z")
    radius: Positive = Field(description="radius (m) or a parameter")
    length: Positive = Field(description="length along its axis (m) or a parameter")
    position: Position = Field(description="centre (m, world) or a parameter")
    rpy: Angles = Field([0.0, 0.0, 0.0],
        description="orientation: roll, pitch, yaw (rad, R = Rz Ry Rx) or a parameter")


class CapsuleObject(Model):
    """The points within ``radius`` of a segment ``length`` long along the local z axis."""

    type: Literal["capsule"] = Field(
        description="capsule: a cylinder with hemispherical ends, its axis along z")
    radius: Positive = Field(description="radius (m) or a parameter")
    length: Positive = Field(description="length of the cylinder part (m) or a parameter")
    position: Position = Field(description="centre (m, world) or a parameter")
    rpy: Angles = Field([0.0, 0.0, 0.0],
        description="orientation: roll, pitch, yaw (rad, R = Rz Ry Rx) or a parameter")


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
    spheres: Annotated[list[BodySphere], Field(min_length=1)] = Field(
        description="the body's spheres: each a link, a centre in its frame and a radius (m)")


# --------------------------------------------------------------------- spec
class Spec(Model):
    """A whole treespec file."""

    treespec: int = Field(description="format version; this treespec reads version 1")
    name: Name = Field(description="the policy's name: its C prefix and file names")
    robot: RobotSpec = Field(
        description="the root's robot: a URDF (or example-robot-data name) or a point system")
    parameters: dict[Name, float | Vector] = Field(default_factory=dict,
        description="runtime parameters by name: a number or a vector (their defaults); $name "
        "refers to one")
    root: RootSpec = Field(description="settings of the root's resolve", default_factory=RootSpec)
    nodes: dict[Name, NodeSpec] = Field(default_factory=dict,
        description="task nodes by name: parent and edge map")
    leaves: dict[Name, LeafSpec] = Field(min_length=1,
        description="leaves by name: hand-designed and learned subtask policies")
    train: TrainSpec = Field(description="defaults of treespec train", default_factory=TrainSpec)
    scene: dict[Name, SceneObject] = Field(default_factory=dict, description="objects in the "
                                           "world frame: the obstacles of object_distance "
                                           "maps and collision leaves, and the world that "
                                           "evaluation checks collisions against")
    bodies: dict[Name, BodySpec] = Field(default_factory=dict, description="spheres on the "
                                         "robot's links, for collision leaves")
    include: list[str] = Field(default_factory=list, description="files (relative to the "
                               "spec) whose bodies and scene sections are merged into this "
                               "spec's, e.g. the output of treespec spheres")
