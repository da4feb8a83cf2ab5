"""The three Panda tasks: specs valid, demonstrations collision-free, within limits,
agreeing in task space and disagreeing in joint space."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from treespec import load
from treespec.learn.demos import load_demos
from treespec.metrics import frame_poses
from treespec.scene import CollisionChecker

TASKS = {"inspection": 14, "placing1": 9, "placing2": 12}
JOINT_SPREAD = 0.3  # rad: median pairwise distance of the final configurations, at least
TASK_AGREEMENT = 0.01  # m: every demonstration ends this close to the goal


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
        assert np.all(d.q >= tree.robot.lower + 0.05) and np.all(d.q <= tree.robot.upper - 0.05)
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
