"""The three Panda tasks: specs valid, demonstrations collision-free, within limits,
agreeing in task space and disagreeing in joint space."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from treespec import load
from treespec.apps.demonstrator import DemonstratorConfig
from treespec.apps.metrics import frame_poses
from treespec.apps.scene import CollisionChecker
from treespec.learn.demos import load_demos

TASKS = {"inspection": 14, "placing1": 9, "placing2": 12}
JOINT_SPREAD = 0.3  # rad: median pairwise distance of the final configurations, at least
TASK_AGREEMENT = 0.01  # m: every demonstration ends this close to the goal
KEEP = DemonstratorConfig()
DEFAULT_SUCCESS = 0.2  # the hand-designed default succeeds from at most 2 of 10 novel starts


@pytest.fixture(scope="module", params=sorted(TASKS))
def task(request):
    tree = load(ROOT / "tasks" / f"{request.param}.yaml")
    demos = load_demos(ROOT / "tasks" / f"{request.param}_demos.npz", tree.robot,
                       tree.source.spec.robot.locked)
    return request.param, tree, demos


def test_demonstrations_are_feasible(task):
    name, tree, demos = task
    assert len(demos) == TASKS[name]
    checker = CollisionChecker.from_tree(tree)
    assert len(checker.scene_names) >= 2
    for d in demos:
        # the limits leaf's margin and the demonstrator's clearance beyond it
        keep = KEEP.limit_margin + KEEP.limit_clearance
        assert np.all(d.q >= tree.robot.lower + keep) and np.all(d.q <= tree.robot.upper - keep)
        assert tree.leaves["limits"].spec.margin == KEEP.limit_margin
        assert checker.first_collision(d.q) is None, d.name
        assert np.abs(d.qd).max() < 3.0  # rad/s


def test_demonstrations_agree_in_task_space_and_not_in_joint_space(task):
    name, tree, demos = task
    policy = tree.compile(native=False)
    goal = tree.leaves["reach"].goal.numeric(tree.params.defaults)  # the goal pose's origin
    finals = np.array([d.q[-1] for d in demos])
    for q in finals:
        assert np.linalg.norm(policy.task("hand", q)[0] - goal) < TASK_AGREEMENT
    dist = np.linalg.norm(finals[:, None] - finals[None], axis=-1)
    pairs = dist[np.triu_indices(len(finals), 1)]
    assert np.median(pairs) > JOINT_SPREAD
    # the same hand pose at the end: orientations agree too, and with the goal pose's
    _, quats = frame_poses(tree.robot, "panda_hand", finals)
    assert np.abs(np.abs(quats @ quats[0]) - 1.0).max() < 1e-3
    for axis, leaf in (("z", "point_z"), ("x", "point_x")):
        want = tree.leaves[leaf].goal.numeric(tree.params.defaults)
        for q in finals:
            assert policy.task(f"hand_{axis}", q)[0] @ want > 0.999


def test_fingertip_goals_are_where_the_demonstrations_end(task):
    name, tree, demos = task
    policy = tree.compile(native=False)
    P = tree.params.defaults
    for leaf_name in ("learned_left", "learned_right"):
        leaf = tree.leaves[leaf_name]
        ends = np.array([policy.task(leaf.node, d.q[-1])[0] for d in demos])
        assert np.linalg.norm(ends.mean(axis=0) - leaf.goal.numeric(P)) < 1e-3


def test_the_hand_designed_default_fails_from_novel_starts(task):
    """Without its learned leaves (attractor, axis attractors, joint limits and the
    collision leaf of the scene) the task's default succeeds from at most 2 of the
    benchmark's 10 novel starts: the tasks test learning. The demonstrator completes the
    task from every one of them (treespec.apps.tasks.novel_starts)."""
    from treespec.apps.metrics import success_from
    from treespec.apps.tasks import HORIZON, TOLERANCE, novel_starts
    from treespec.tree import hand_designed

    name, tree, _ = task
    starts = novel_starts(name, tree)
    default = hand_designed(tree)
    assert "keep_out" in default.leaves and not any(x.learnable for x in default.leaves.values())
    outcomes = success_from(default.compile(), tree, starts, HORIZON, 0.02, TOLERANCE,
                            CollisionChecker.from_tree(tree),
                            tasks=tree.compile(native=False))  # every goal of the task
    assert np.mean([o.success for o in outcomes]) <= DEFAULT_SUCCESS
