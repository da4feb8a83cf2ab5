"""The three Panda tasks (inspection, placing1, placing2): scenes, specs, demonstrations.

The paper used a 7-DOF Sawyer; these tasks use the Panda of example-robot-data (docs/
tasks.md has what each asks and why the hand-designed default fails it). For each task,
:func:`make_task` writes the spec with its scene and synthetic demonstrations (14 / 9 / 12,
as in the paper) from :mod:`treespec.apps.demonstrator` (an intent in task space tracked by
differential IK with a null-space preference of its own per demonstration), never from a
treespec policy; each is checked collision-free, 0.05 rad inside the limits leaf's margin,
ending at the goal and tracked to 2 cm, else redrawn. The fingertip goals of the spec are
where the demonstrations end (in the goal pose's frame), and the collision leaf's cutoffs
come from the demonstrations' clearance (``treespec clearance``). Fixed seeds: the files
are reproducible. :func:`novel_starts` draws the benchmark's starts.

``tasks/make_demos.py`` writes the repository's task files with these.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..learn.checks import clearances
from ..learn.demos import load_spec_demos, save_demos_npz
from ..policy.compiled import compile_policy
from ..spec import load_spec_text
from ..tree.build import build_tree
from ..tree.geometry.distance import rotation_rpy
from .demonstrator import Demonstrator, Intent
from .metrics import quaternions
from .scene import CollisionChecker

# success from a start: every goal within TOLERANCE (m for points; the axes' goals are
# unit vectors, so about rad) after HORIZON seconds, no collision, inside the limits
HORIZON = 12.0
TOLERANCE = 0.03
REST = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
PREFERENCE_SPREAD = np.array([1.0, 0.3, 1.0, 0.3, 1.0, 0.3, 1.0])  # rad, about REST


def preference(rng) -> np.ndarray:
    """A demonstration's null-space preference: REST moved by up to PREFERENCE_SPREAD,
    mostly in the joints (1, 3, 5, 7) that move the elbow along its self-motion."""
    return REST + rng.uniform(-1.0, 1.0, 7) * PREFERENCE_SPREAD
DOWN = np.array([np.pi, 0.0, 0.0])  # hand pointing down, fingers along y
# hand pointing along +x and 45 degrees down, fingers horizontal: pointing level or 20
# degrees down, the Panda's wrist starts in branches whose way to the goal runs into
# joint 5's or 6's limit (half the novel starts of placing1 ended there, 5 cm short)
INTO_SHELF = np.array([0.0, 3 * np.pi / 4, 0.0])
DOWN_TURNED = np.array([np.pi, 0.0, np.pi / 2])  # pointing down, turned a quarter about z
TABLE = "  table: {type: box, size: [1.4, 1.6, 0.05], position: [0.4, 0.0, -0.025]}\n"

TASKS: dict[str, dict[str, Any]] = {
    "inspection": dict(
        doc="Pick on one side of the table, pass a narrow gate in the middle, place in a bowl.",
        count=14, goal=[0.5, 0.35, 0.14], goal_rpy=DOWN,
        start=[0.45, -0.35, 0.14], start_rpy=DOWN, spread=[0.04, 0.04, 0.02],
        via=[[0.45, -0.25, 0.3], [0.5, 0.0, 0.3], [0.5, 0.25, 0.25]], duration=5.0,
        scene=TABLE + "  post_near: {type: box, size: [0.06, 0.06, 0.45], position: [0.3, 0.0, 0.225]}\n"
        "  post_far: {type: box, size: [0.06, 0.06, 0.45], position: [0.7, 0.0, 0.225]}\n"
        "  bowl: {type: cylinder, radius: 0.07, length: 0.04, position: [0.5, 0.35, 0.02]}\n"),
    "placing1": dict(
        doc="From inside the lower shelf to the top of the shelf, the hand pointing into it.",
        count=9, goal=[0.62, 0.0, 0.82], goal_rpy=INTO_SHELF,
        start=[0.6, 0.0, 0.45], start_rpy=INTO_SHELF, spread=[0.03, 0.08, 0.02],
        via=[[0.45, 0.0, 0.47], [0.43, 0.0, 0.82]], duration=5.0,
        scene=TABLE + "  lower_board: {type: box, size: [0.25, 0.6, 0.02], position: [0.625, 0.0, 0.32]}\n"
        "  upper_board: {type: box, size: [0.25, 0.6, 0.02], position: [0.625, 0.0, 0.7]}\n"),
    "placing2": dict(
        doc="From the table, over a wall, onto a shelf behind it, turning the hand a quarter turn.",
        count=12, goal=[0.7, 0.1, 0.3], goal_rpy=DOWN_TURNED,
        start=[0.35, -0.2, 0.12], start_rpy=DOWN, spread=[0.04, 0.04, 0.02],
        via=[[0.38, -0.1, 0.58], [0.62, 0.05, 0.6]], duration=4.5,
        scene=TABLE + "  wall: {type: box, size: [0.02, 0.8, 0.4], position: [0.5, 0.0, 0.2]}\n"
        "  board: {type: box, size: [0.3, 0.6, 0.02], position: [0.75, 0.1, 0.2]}\n"),
}

SPEC = """# yaml-language-server: $schema=../schemas/treespec.schema.json
# {doc}
# Demonstrations: {name}_demos.npz, made by make_demos.py (see docs/tasks.md).
treespec: 1
name: {name}
robot:
  urdf: panda
  joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5, panda_joint6,
           panda_joint7]
  locked: {{panda_finger_joint1: 0.04, panda_finger_joint2: 0.04}}
include: [../examples/bodies/panda.yaml]
root: {{regularization: 0.02}}
parameters:
  # the goal pose: the hand point's position and the hand's orientation (w, x, y, z);
  # every goal below is given in it, so one runtime goal moves them all
  goal: {goal}
nodes:
  hand: {{parent: root, map: {{type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}}}
  left_tip: {{parent: root, map: {{type: frame_point, frame: panda_leftfinger, offset: [0, 0, 0.05]}}}}
  right_tip: {{parent: root, map: {{type: frame_point, frame: panda_rightfinger, offset: [0, 0, 0.05]}}}}
  hand_z: {{parent: root, map: {{type: frame_axis, frame: panda_hand, axis: z}}}}
  hand_x: {{parent: root, map: {{type: frame_axis, frame: panda_hand, axis: x}}}}
leaves:
  # the hand-designed default: pull the hand in a straight line to the goal pose (metric 10 I)
  reach: {{node: hand, type: attractor, goal: {{pose: $goal}}, metric: 10.0}}
  point_z: {{node: hand_z, type: attractor, goal: {{pose: $goal, axis: [0, 0, 1]}}, metric: 10.0}}
  point_x: {{node: hand_x, type: attractor, goal: {{pose: $goal, axis: [1, 0, 0]}}, metric: 10.0}}
  limits: {{node: root, type: joint_limits, margin: 0.05}}
{collision}
  learned_hand: {{node: hand, type: learned, goal: {{pose: $goal}}, layers: 10, features: 200}}
  learned_left: {{node: left_tip, type: learned, goal: {{pose: $goal, offset: {left}}},
                 layers: 10, features: 200}}
  learned_right: {{node: right_tip, type: learned, goal: {{pose: $goal, offset: {right}}},
                  layers: 10, features: 200}}
train: {{demos: {name}_demos.npz, trim: 0.2, epochs: 150, lr: 2.0e-3, batch_size: 256,
        patience: 20, single_link: learned_hand}}
scene:
{scene}"""
EVERY_OBJECT = "  keep_out: {type: collision}"


def quaternion_rpy(rpy) -> np.ndarray:
    """(w, x, y, z) of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    x, y, z, w = quaternions(np.array(ca.DM(rotation_rpy(ca.DM(rpy)))))
    return np.array([w, x, y, z])


def collision_leaf(rows) -> str:
    """The collision leaf from the demonstrations' clearance (treespec clearance): objects
    some demonstration state lies inside are left out, cutoffs below the clearance."""
    out = [r for r in rows if r.suggested is None]
    keep = [r for r in rows if r.suggested is not None]
    cutoffs = ", ".join(f"{r.obj}: {r.suggested:g}" for r in keep if r.suggested < r.cutoff)
    text = ("  # keep every link off the scene: spheres fitted by `treespec spheres`, cutoffs from\n"
            "  # `treespec clearance` (the demonstrations' clearance x 0.8 where it is below 0.1 m)\n")
    if out:
        text += (f"  # {', '.join(r.obj for r in out)} left out: the demonstrations' spheres reach "
                 "into it (they pass\n  # closer than the spheres' 2 cm overshoot), so no cutoff "
                 "leaves them free\n")
    objects = "all" if not out else "[" + ", ".join(r.obj for r in keep) + "]"
    text += f"  keep_out: {{type: collision, bodies: all, obstacles: {objects}"
    return text + (f",\n             cutoffs: {{{cutoffs}}}}}" if cutoffs else "}")


def spec_text(name: str, task: dict, left, right, collision: str = EVERY_OBJECT) -> str:
    r = lambda v: "[" + ", ".join(f"{x:.4f}" for x in v) + "]"  # noqa: E731
    goal = [*task["goal"], *quaternion_rpy(task["goal_rpy"])]
    return SPEC.format(name=name, doc=task["doc"], goal=r(goal).replace("-0.0000", "0.0000"),
                       left=r(left), right=r(right), collision=collision,
                       scene=task["scene"].rstrip("\n") + "\n")


def make_task(name: str, task: dict, folder: Path, seed: int = 0):
    """Write ``folder/<name>.yaml`` and ``folder/<name>_demos.npz`` (see the module's
    docstring): (the demonstrations, how many draws were redrawn)."""
    folder = Path(folder)
    rng = np.random.default_rng(seed)
    placeholder = spec_text(name, task, [0, 0, 0], [0, 0, 0])
    tree = build_tree(load_spec_text(placeholder, f"{name}.yaml", folder))
    demonstrator = Demonstrator(tree, checker=CollisionChecker.from_tree(tree))
    demos: list = []
    rejected = 0
    while len(demos) < task["count"]:
        if rejected > 20 * task["count"]:
            raise RuntimeError(f"{name}: too many rejected demonstrations")
        pref = preference(rng)
        start = np.array(task["start"]) + rng.uniform(-1, 1, 3) * task["spread"]
        yaw = np.array([0.0, 0.0, rng.uniform(-0.3, 0.3)])
        intent = Intent(start, [np.array(v) for v in task["via"]], np.array(task["goal"]),
                        task["start_rpy"] + yaw, task["goal_rpy"],
                        task["duration"] * rng.uniform(0.9, 1.1), pref)
        demo = demonstrator.run(intent, pref)
        problems = demonstrator.check(demo)
        if problems:
            rejected += 1
            continue
        demos.append(demo)
    finals = np.array([d.q[-1] for d in demos])
    policy = compile_policy(tree, native=False)  # the finger points' positions (task maps)
    pvec = tree.params.defaults
    axes: dict[str, Any] = {k: tree.leaves[k] for k in ("point_x", "point_z")}  # attractors
    x_axis = axes["point_x"].goal.numeric(pvec)
    z_axis = axes["point_z"].goal.numeric(pvec)
    frame = np.column_stack([x_axis, np.cross(z_axis, x_axis), z_axis])  # the goal pose's R
    goal = np.array(task["goal"])
    # the finger points' goals: where the demonstrations end, in the goal pose's frame
    left = frame.T @ (np.mean([policy.task("left_tip", q)[0] for q in finals], axis=0) - goal)
    right = frame.T @ (np.mean([policy.task("right_tip", q)[0] for q in finals], axis=0) - goal)
    path = save_demos_npz(folder / f"{name}_demos.npz", tree.robot.joint_names,
                          [(d.t, d.q) for d in demos])
    rows = clearances(tree, load_spec_demos(tree, path))
    (folder / f"{name}.yaml").write_text(spec_text(name, task, left, right, collision_leaf(rows)))
    return demos, rejected


def novel_starts(name: str, tree, n: int = 10, seed: int = 100) -> np.ndarray:
    """Starts the demonstrations never used: the start region widened by half, wider
    yaws, new null-space preferences; each is where a demonstration of its own would
    start (settled by the demonstrator's IK) and one the demonstrator completes the task
    from (collision-free, inside the limits with its clearance), so that every start
    has a way to the goal: an IK branch whose wrist cannot turn to the goal pose inside
    the joint limits is not a start of this task."""
    task = TASKS[name]
    dem = Demonstrator(tree, checker=CollisionChecker.from_tree(tree))
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    for _ in range(50 * n):
        if len(out) == n:
            return np.array(out)
        pref = preference(rng)
        pos = np.array(task["start"]) + rng.uniform(-1.5, 1.5, 3) * task["spread"]
        rpy = task["start_rpy"] + np.array([0.0, 0.0, rng.uniform(-0.45, 0.45)])
        intent = Intent(pos, [np.array(v) for v in task["via"]], np.array(task["goal"]), rpy,
                        task["goal_rpy"], task["duration"], pref)
        demo = dem.run(intent, pref)
        if not dem.check(demo):
            out.append(demo.q[0])
    raise RuntimeError(f"{name}: the demonstrator completes the task from too few starts")
