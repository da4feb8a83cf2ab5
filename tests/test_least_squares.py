"""The compiled policy equals a brute-force weighted least-squares solve.

Random trees over point systems (hypothesis) use an independent numpy forward
pass with analytic Jacobians; the Panda example uses Pinocchio's Jacobians.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import reference as ref
import yaml
from conftest import ROOT, tree_from_text
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

REL_TOL = 1e-9


@st.composite
def random_trees(draw):
    """A spec dict over a point system, and a numpy model of its forward pass."""
    rng = np.random.default_rng(draw(st.integers(0, 2**31)))
    dof = draw(st.integers(1, 5))
    lower, upper = -2.0 * np.ones(dof), 2.0 * np.ones(dof)
    nodes, model = {}, {"root": (None, None, dof)}
    leaves = {}
    for k in range(draw(st.integers(0, 5))):
        parent = draw(st.sampled_from(sorted(model)))
        n_in = model[parent][2]
        kinds = ["affine", "plane_distance", "joints"]
        if n_in >= 2:  # in 1-D |x - c| has a kink that trajectories cross: not a smooth map
            kinds.append("sphere_distance")
        kind = draw(st.sampled_from(kinds))
        if kind == "affine":
            m = draw(st.integers(1, 4))
            A, b = rng.normal(size=(m, n_in)), rng.normal(size=m)
            spec = {"type": "affine", "A": A.tolist(), "b": b.tolist()}
            model[f"n{k}"] = (parent, ("affine", A, b), m)
        elif kind == "sphere_distance":
            c, r = rng.normal(size=n_in), float(rng.uniform(0.0, 0.3))
            spec = {"type": "sphere_distance", "center": c.tolist(), "radius": r}
            model[f"n{k}"] = (parent, ("sphere", c, r), 1)
        elif kind == "plane_distance":
            nrm, x0, off = rng.normal(size=n_in), rng.normal(size=n_in), float(rng.normal())
            spec = {"type": "plane_distance", "normal": nrm.tolist(), "point": x0.tolist(),
                    "offset": off}
            model[f"n{k}"] = (parent, ("plane", nrm, x0, off), 1)
        else:
            idx = sorted(rng.choice(n_in, size=rng.integers(1, n_in + 1), replace=False).tolist())
            spec = {"type": "joints", "joints": idx}
            model[f"n{k}"] = (parent, ("joints", idx), len(idx))
        nodes[f"n{k}"] = {"parent": parent, "map": spec}
    q = rng.uniform(-1.9, 1.9, size=dof)
    z, _ = numpy_forward(model, q)
    for name, (_, edge, dim) in model.items():
        choice = draw(st.sampled_from(["attractor", "regularizer", "obstacle", "none"]))
        # obstacles only where the start is well outside them: the barrier's domain is d > 0
        if choice == "obstacle" and edge is not None and edge[0] in ("sphere", "plane") \
                and z[name][0] > 0.2:
            leaves[f"l_{name}"] = {"node": name, "type": "obstacle", "gain": 0.01, "cutoff": 1.5}
        elif choice == "attractor":
            leaves[f"l_{name}"] = {"node": name, "type": "attractor",
                                   "goal": rng.normal(size=dim).tolist(),
                                   "gain": float(rng.uniform(0.5, 3)), "max_speed": 0.7,
                                   "metric": float(rng.uniform(0.5, 10))}
        elif choice == "regularizer":
            leaves[f"l_{name}"] = {"node": name, "type": "regularizer", "metric": 0.3}
    leaves["limits"] = {"node": "root", "type": "joint_limits", "cutoff": 0.5, "gain": 0.01}
    if draw(st.booleans()):
        leaves["posture"] = {"node": "root", "type": "posture", "metric": 0.2}
    spec = {"treespec": 1, "name": "random", "robot": {"dof": dof, "lower": lower.tolist(),
            "upper": upper.tolist()}, "root": {"regularization": 0.02},
            "nodes": nodes, "leaves": leaves}
    return spec, model, q


def numpy_forward(model, q):
    """z and dz/dq of every node, by the chain rule with analytic edge Jacobians."""
    z, J = {"root": q}, {"root": np.eye(q.size)}
    for name, (parent, edge, _) in model.items():
        if edge is None:
            continue
        x, Jx = z[parent], J[parent]
        if edge[0] == "affine":
            z[name], Je = edge[1] @ x + edge[2], edge[1]
        elif edge[0] == "sphere":
            diff = x - edge[1]
            z[name] = np.array([np.linalg.norm(diff) - edge[2]])
            Je = (diff / np.linalg.norm(diff))[None, :]
        elif edge[0] == "plane":
            unit = edge[1] / np.linalg.norm(edge[1])
            z[name], Je = np.array([unit @ (x - edge[2]) - edge[3]]), unit[None, :]
        else:
            z[name], Je = x[edge[1]], np.eye(x.size)[edge[1]]
        J[name] = Je @ Jx
    return z, J


def reference_terms(spec, model, q):
    z, J = numpy_forward(model, q)
    lo, hi = np.array(spec["robot"]["lower"]), np.array(spec["robot"]["upper"])
    terms = []
    for leaf in spec["leaves"].values():
        node = leaf["node"]
        args = {k: v for k, v in leaf.items() if k not in ("node", "type")}
        if leaf["type"] == "attractor":
            args["goal"] = np.array(args["goal"])
            p, M = ref.attractor(z[node], **args)
        elif leaf["type"] == "obstacle":
            p, M = ref.obstacle(z[node], **args)
        elif leaf["type"] == "regularizer":
            p, M = ref.regularizer(z[node], **args)
        elif leaf["type"] == "joint_limits":
            p, M = ref.joint_limits(q, lo, hi, **args)
        else:
            p, M = ref.posture(z[node], 0.5 * (lo + hi), **args)
        terms.append((J[node], p, M))
    return terms


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(random_trees())
def test_random_trees_match_brute_force(case):
    spec, model, q = case
    policy = tree_from_text(yaml.safe_dump(spec)).compile(native=False)
    expected = ref.least_squares_policy(reference_terms(spec, model, q), q.size, 0.02)
    got = policy(q)
    assert np.linalg.norm(got - expected) <= REL_TOL * max(np.linalg.norm(expected), 1e-6)


def test_panda_example_matches_pinocchio_least_squares(rng):
    """The point-barrier Panda (the example before issue 31, kept by the benchmarks)."""
    from treespec import load

    tree = load(ROOT / "benchmarks" / "panda_reach_points.yaml")
    policy = tree.compile()
    robot, model = tree.robot, tree.robot.model
    data = model.createData()
    P = tree.params.defaults
    target, center, radius = P[0:3], P[3:6], P[6]
    for _ in range(200):
        q = rng.uniform(robot.lower[:7] + 0.05, robot.upper[:7] - 0.05)
        qp = robot.pinocchio_q(q)
        pin.framesForwardKinematics(model, data, qp)
        pin.computeJointJacobians(model, data, qp)
        terms = []
        for node, frame, off in (("hand", "panda_hand", 0.1), ("left", "panda_leftfinger", 0.05),
                                 ("right", "panda_rightfinger", 0.05)):
            fid = robot.frame_id(frame)
            oMf = data.oMf[fid]
            x = oMf.translation + oMf.rotation @ np.array([0, 0, off])
            Jf = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:, :7]
            Jx = Jf[:3] - pin.skew(oMf.rotation @ np.array([0, 0, off])) @ Jf[3:]
            if node == "hand":
                terms.append((Jx, *ref.attractor(x, target, 2.0, 0.4, 10.0)))
            diff = x - center
            d = np.array([np.linalg.norm(diff) - radius])
            Jd = (diff / np.linalg.norm(diff))[None, :] @ Jx
            terms.append((Jd, *ref.obstacle(d, 1e-3, 0.12, 10.0)))
        terms.append((np.eye(7), *ref.joint_limits(q, robot.lower, robot.upper, 1e-3, 0.05, 0.3)))
        rest = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
        terms.append((np.eye(7), *ref.posture(q, rest, 1.0, 0.02)))
        expected = ref.within_velocity_limits(ref.least_squares_policy(terms, 7, 0.02),
                                              robot.velocity)
        got = policy(q)
        assert np.linalg.norm(got - expected) <= REL_TOL * np.linalg.norm(expected)
