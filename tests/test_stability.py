"""The stability theorem along rollouts: Phi_r(q_t) never increases.

Euler rollouts at a small step of every example and of random natural
gradient trees; an increase is allowed only at the integration error's order
(dt^2 times the squared velocity). The attractors' goals are approached.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import EXAMPLES, tree_from_text
from hypothesis import HealthCheck, given, settings
from test_least_squares import random_trees

from treespec import load
from treespec.apps.demo import start_configuration
from treespec.apps.rollout import rollout

DT = 1e-3


def potential_increases(policy, traj, dt):
    """Largest Phi increase per step beyond the Euler error bound, and the Phi series."""
    phi = np.array([policy.potential(q) for q in traj])
    speed2 = np.array([np.sum(policy(q) ** 2) for q in traj[:-1]])
    excess = np.diff(phi) - 10.0 * dt**2 * (1.0 + speed2)
    return excess.max(), phi


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.stem)
def test_examples_potential_decreases_and_goal_is_approached(path):
    tree = load(path)
    policy = tree.compile()
    q0 = start_configuration(tree)
    traj = rollout(policy, q0, 6.0, DT, method="euler")
    excess, phi = potential_increases(policy, traj[::1], DT)
    assert excess <= 0.0
    assert phi[-1] < 0.1 * phi[0]
    for leaf in tree.leaves.values():
        if leaf.type == "attractor":
            goal = leaf.goal.numeric(tree.params.defaults)
            before = np.linalg.norm(policy.task(leaf.node, traj[0])[0] - goal)
            after = np.linalg.norm(policy.task(leaf.node, traj[-1])[0] - goal)
            assert after < 0.05 * before


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_trees())
def test_random_trees_potential_never_increases(case):
    spec, _, q0 = case
    policy = tree_from_text(yaml.safe_dump(spec)).compile(native=False)
    traj = rollout(policy, q0, 0.3, DT, method="euler")
    excess, phi = potential_increases(policy, traj, DT)
    assert excess <= 0.0
    assert phi[-1] <= phi[0]
