"""Signed distances to scene objects against coal, their Jacobians against finite
differences, and the collision leaf: expansion, errors, and a rollout that keeps out."""

from __future__ import annotations

import textwrap
from pathlib import Path

import casadi as ca
import coal
import numpy as np
import pinocchio as pin
import pytest
from conftest import assert_located, central_jacobian, tree_from_text, validate_edited

from treespec import load as treespec_load
from treespec.apps.rollout import rollout
from treespec.apps.scene import CollisionChecker
from treespec.errors import SpecError, TreespecError
from treespec.spec.models import BoxObject, CapsuleObject, CylinderObject, SphereObject
from treespec.tree.geometry.objects import SceneObject
from treespec.tree.params import Value

ROOT_DIR = Path(__file__).resolve().parents[1]
POSE = (np.array([0.1, -0.2, 0.3]), np.array([0.3, -0.5, 1.1]))
OBJECTS = {
    "box": (BoxObject(type="box", size=[0.2, 0.4, 0.6], position=[0, 0, 0]),
            coal.Box(0.2, 0.4, 0.6)),
    "cylinder": (CylinderObject(type="cylinder", radius=0.15, length=0.5, position=[0, 0, 0]),
                 coal.Cylinder(0.15, 0.5)),
    "capsule": (CapsuleObject(type="capsule", radius=0.1, length=0.4, position=[0, 0, 0]),
                coal.Capsule(0.1, 0.4)),
    "sphere": (SphereObject(type="sphere", radius=0.2, position=[0, 0, 0]), coal.Sphere(0.2)),
}


def _function(spec):
    obj = SceneObject("o", spec, Value(POSE[0]), Value(POSE[1]))
    x = ca.SX.sym("x", 3)
    d = obj.distance(x, ca.SX.sym("P", 0))
    return ca.Function("d", [x], [d, ca.jacobian(d, x)])


def _coal(shape, p: np.ndarray) -> float:
    T = coal.Transform3s()
    T.setRotation(pin.rpy.rpyToMatrix(*POSE[1]))
    T.setTranslation(POSE[0])
    Tp = coal.Transform3s()
    Tp.setTranslation(p)
    return coal.distance(shape, T, coal.Sphere(0.0), Tp, coal.DistanceRequest(),
                         coal.DistanceResult())


def _points(rng, n: int = 1500) -> np.ndarray:
    """A third in the object's local bounding region (many inside), a third near it, a
    third farther out."""
    R = pin.rpy.rpyToMatrix(*POSE[1])
    inner = rng.uniform(-1, 1, (n // 3, 3)) * np.array([0.15, 0.2, 0.3]) @ R.T
    near = rng.uniform(-0.35, 0.35, (n // 3, 3))
    far = rng.uniform(-1.0, 1.0, (n - 2 * (n // 3), 3))
    return POSE[0] + np.vstack([inner, near, far])


def _local(p: np.ndarray) -> np.ndarray:
    return pin.rpy.rpyToMatrix(*POSE[1]).T @ (p - POSE[0])


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_signed_distance_matches_coal(name, rng):
    spec, shape = OBJECTS[name]
    f = _function(spec)
    P = _points(rng)
    ours = np.array([float(f(p)[0]) for p in P])
    assert (ours < 0).sum() >= 100 and (ours > 0).sum() >= 800
    ref = np.array([_coal(shape, p) for p in P])
    if name != "cylinder":
        assert np.abs(ours - ref).max() <= 1e-9
        return
    # coal's EPA gives a cylinder's penetration depth exactly only near its curved side:
    # inside, near a cap, it reports the distance to the side, farther than the cap's
    # face. Outside, compare with coal; inside, with the distance to the nearer of the
    # two surfaces of the convex solid, and check coal's depth is never the smaller.
    out = ours > 0
    assert np.abs(ours[out] - ref[out]).max() <= 1e-9
    L = np.array([_local(p) for p in P[~out]])
    exact = -np.minimum(0.15 - np.hypot(L[:, 0], L[:, 1]), 0.25 - np.abs(L[:, 2]))
    assert np.abs(ours[~out] - exact).max() <= 1e-12
    assert np.all(ref[~out] <= ours[~out] + 1e-9)


@pytest.mark.parametrize("name", sorted(OBJECTS))
def test_distance_jacobian_matches_finite_differences(name, rng):
    f = _function(OBJECTS[name][0])
    checked = 0
    for p in _points(rng, 400):
        d, J = (np.asarray(v).ravel() for v in f(p))
        fd = central_jacobian(lambda x: float(f(x)[0]), p, 1e-7).ravel()
        L = np.abs(_local(p))
        half = {"box": np.array([0.1, 0.2, 0.3]), "cylinder": None}.get(name)
        if half is not None:  # away from the box's edges and medial planes
            gaps = np.abs(L - half)
            q = L - half
            if np.sort(gaps)[0] < 1e-4 or (d < 0 and np.sort(-q)[1] - np.sort(-q)[0] < 1e-4):
                continue
        assert np.abs(J - fd).max() <= 1e-6 * max(1.0, np.abs(J).max())
        checked += 1
    assert checked >= 300


def test_the_non_smooth_set_stays_finite():
    """Box corners and edges, the surface, the centre; a cylinder's axis; a capsule's
    segment; a sphere's centre: value and gradient finite."""
    for name, (spec, _) in OBJECTS.items():
        f = _function(spec)
        R = pin.rpy.rpyToMatrix(*POSE[1])
        for local in ([0, 0, 0], [0.1, 0.2, 0.3], [0.1, 0.2, 0.0], [0.1, 0, 0], [0, 0, 0.2],
                      [0, 0, 0.25], [0.15, 0, 0.25]):
            d, J = (np.asarray(v) for v in f(POSE[0] + R @ np.array(local, float)))
            assert np.isfinite(d).all() and np.isfinite(J).all(), (name, local)


# ------------------------------------------------------------ collision leaf
PANDA = textwrap.dedent("""
    treespec: 1
    name: keep_out
    robot:
      urdf: panda
      joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
               panda_joint6, panda_joint7]
      locked: {panda_finger_joint1: 0.04}
    parameters: {target: [0.5, -0.3, 0.3], box_at: [0.55, 0.0, 0.35]}
    scene:
      block: {type: box, size: [0.1, 0.1, 0.3], position: $box_at}
      ball: {type: sphere, radius: 0.05, position: [0.2, 0.4, 0.6]}
    bodies:
      hand: {link: panda_hand, spheres: [{offset: [0, 0, 0.03], radius: 0.07},
                                         {offset: [0, 0.05, 0.09], radius: 0.03},
                                         {offset: [0, -0.05, 0.09], radius: 0.03}]}
      wrist: {link: panda_link7, spheres: [{offset: [0, 0, 0.0], radius: 0.07}]}
      forearm: {link: panda_link5, spheres: [{offset: [0, 0.08, -0.1], radius: 0.06},
                                             {offset: [0, 0, -0.2], radius: 0.06}]}
    nodes:
      tip: {parent: root, map: {type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}
    leaves:
      reach: {node: tip, type: attractor, goal: $target, gain: 1.0}
      keep_out: {type: collision, bodies: all, obstacles: all, cutoff: 0.1, gain: 1.0e-3}
      limits: {node: root, type: joint_limits}
    """)


def pair_distance(policy, name: str, q, **params):
    """The signed distance of one collision pair and its Jacobian (1 x dof)."""
    d, J = policy.distances("keep_out", q, **params)
    k = policy.pair_names("keep_out").index(name)
    return d[k], J[k:k + 1]


def test_collision_leaf_is_one_node_and_one_barrier_per_pair():
    tree = tree_from_text(PANDA)
    group = tree.groups["keep_out"]
    assert group.bodies == {"hand": 3, "wrist": 1, "forearm": 2}
    assert group.obstacles == ["block", "ball"] and len(group.pairs) == 12
    assert tree.nodes["keep_out"].dim == 18 and len(tree.nodes) == 3  # root, tip, the centres
    summary = tree.summary()
    assert "6 spheres on 3 bodies x 2 objects = 12 pairs" in summary
    assert "hand_0_block" not in summary  # counts, not every pair
    policy = tree.compile(native=False)
    assert len(policy.pair_names("keep_out")) == 12
    q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 2.0, 0.785])
    d, _ = pair_distance(policy, "hand_0_block", q)
    z, _ = policy.task("keep_out", q)
    box_at = np.array([0.55, 0.0, 0.35])
    local = np.abs(z[:3] - box_at) - np.array([0.05, 0.05, 0.15])
    expected = np.linalg.norm(np.maximum(local, 0)) + min(local.max(), 0) - 0.07
    assert d == pytest.approx(expected, abs=1e-12)
    moved, _ = pair_distance(policy, "hand_0_block", q, box_at=[0.55, 0.1, 0.35])
    assert moved != d  # the box's pose is a runtime parameter
    with pytest.raises(TreespecError, match="'reach' is not a collision leaf"):
        policy.pair_names("reach")


def test_collision_leaf_is_an_obstacle_leaf_per_pair(rng):
    """The leaf's root terms equal a brute-force sum over its pairs of the obstacle
    barrier at the pair's distance, pulled back with the distance's Jacobian."""
    from treespec.tree.leaves.barrier import barrier_potential, barrier_weight

    tree = tree_from_text(PANDA)
    policy = tree.compile(native=False)
    group = tree.groups["keep_out"]
    d_ = ca.SX.sym("d")
    checked = 0
    for q in rng.uniform(-0.4, 0.4, (20, 7)) + np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785]):
        d, J = policy.distances("keep_out", q)
        p_want, M_want = np.zeros(7), np.zeros((7, 7))
        for k, pair in enumerate(group.pairs):
            phi = barrier_potential(d_, 1e-3, pair.cutoff)
            f = ca.Function("b", [d_], [ca.gradient(phi, d_),
                                        10.0 * barrier_weight(d_, pair.cutoff)])
            dphi, w = (float(v) for v in f(d[k]))
            p_want -= dphi * J[k]
            M_want += w * np.outer(J[k], J[k])
            checked += d[k] < pair.cutoff
        p, M = policy.leaf("keep_out", q)
        assert np.abs(p - p_want).max() <= 1e-9 * max(1.0, np.abs(p_want).max())
        assert np.abs(M - M_want).max() <= 1e-9 * max(1.0, np.abs(M_want).max())
    assert checked >= 10  # enough pairs within their cutoff to mean something


@pytest.fixture(scope="module")
def panda_fit():
    """Spheres fitted to every Panda link's collision geometry (coverage checked below)."""
    from treespec.spec.models import UrdfRobotSpec
    from treespec.spec.source import SourceMap
    from treespec.tree.geometry.spheres import fit_robot
    from treespec.tree.robot import build_urdf_robot

    robot = build_urdf_robot(UrdfRobotSpec(urdf="panda"), ROOT_DIR, SourceMap("t"))
    return robot, fit_robot(robot)


def test_fitted_spheres_cover_the_panda_meshes(panda_fit):
    """>= 99 % of 10,000 fresh surface samples of every link inside its spheres, none
    reaching more than 2 cm outside its geometry (measured on sphere surface points)."""
    from treespec.tree.geometry.spheres import coverage_of, link_pieces, sample_surface

    robot, fits = panda_fit
    pieces = link_pieces(robot)
    assert {f.link for f in fits} == set(pieces)
    rng = np.random.default_rng(7)
    for fit in fits:
        assert coverage_of(fit, sample_surface(pieces[fit.link], 10_000, rng)) >= 0.99
        assert fit.coverage >= 0.99 and 0 < fit.overshoot <= 0.02, fit.link
    arm = [f for f in fits if f.link in {f"panda_link{i}" for i in range(1, 8)}]
    assert len(arm) == 7 and sum(len(f.spheres) for f in arm) <= 60


def test_fitted_spheres_cover_another_robot():
    from treespec.spec.models import UrdfRobotSpec
    from treespec.spec.source import SourceMap
    from treespec.tree.geometry.spheres import coverage_of, fit_robot, link_pieces, sample_surface
    from treespec.tree.robot import build_urdf_robot

    robot = build_urdf_robot(UrdfRobotSpec(urdf="ur5"), ROOT_DIR, SourceMap("t"))
    fits = fit_robot(robot, links=["forearm_link", "wrist_1_link", "wrist_2_link"])
    pieces = link_pieces(robot)
    rng = np.random.default_rng(3)
    for fit in fits:
        assert coverage_of(fit, sample_surface(pieces[fit.link], 10_000, rng)) >= 0.99
        assert fit.overshoot <= 0.02


def test_a_rollout_past_a_box_never_penetrates_it(panda_fit, tmp_path):
    """The target lies behind a block; with the fitted spheres of links 2 to the fingers
    and one collision leaf, no rollout touches the block according to coal's check of
    the Panda's own collision meshes, the root potential never rises, and the hand still
    gets within 3 cm of the target. Without the leaf every start hits the block."""
    from treespec.tree.geometry.spheres import bodies_yaml

    _, fits = panda_fit
    arm = [f for f in fits if f.link not in ("panda_link0", "panda_link1")]
    (tmp_path / "arm.yaml").write_text(bodies_yaml(arm))
    text = textwrap.dedent(f"""
        treespec: 1
        name: behind
        include: [arm.yaml]
        robot:
          urdf: panda
          joints: [panda_joint1, panda_joint2, panda_joint3, panda_joint4, panda_joint5,
                   panda_joint6, panda_joint7]
          locked: {{panda_finger_joint1: 0.04}}
        scene:
          block: {{type: box, size: [0.1, 0.1, 0.3], position: [0.55, 0.0, 0.35]}}
        nodes:
          tip: {{parent: root, map: {{type: frame_point, frame: panda_hand, offset: [0, 0, 0.1]}}}}
        leaves:
          reach: {{node: tip, type: attractor, goal: [0.72, 0.0, 0.35]}}
          keep_out: {{type: collision, bodies: [{", ".join(f.link for f in arm)}]}}
          limits: {{node: root, type: joint_limits}}
        """)
    starts = np.array([[0.014, 0.241, -0.427, -1.662, -0.226, 1.908, 1.178],
                       [-0.109, -0.24, -0.567, -1.896, 0.046, 1.796, 1.131],
                       [-0.236, -0.356, -0.439, -2.316, -0.356, 1.715, 1.085],
                       [0.501, -0.852, 0.034, -2.249, -0.525, 2.17, 1.208]])
    for with_leaf in (True, False):
        spec = tmp_path / f"s{with_leaf}.yaml"
        spec.write_text(text if with_leaf else text.replace("  keep_out:", "  # keep_out:"))
        tree = treespec_load(spec)
        policy = tree.compile()
        checker = CollisionChecker.from_tree(tree)
        assert all(not checker.collides(q) for q in starts)
        traj = rollout(policy, starts, 5.0, 0.01)
        hits = [checker.first_collision(traj[::2, k]) for k in range(len(starts))]
        if not with_leaf:
            assert all(h is not None for h in hits)
            continue
        assert hits == [None] * len(starts)
        for k in range(len(starts)):
            phi = np.array([policy.potential(q) for q in traj[::5, k]])
            assert np.diff(phi).max() <= 1e-9
            tip, _ = policy.task("tip", traj[-1, k])
            assert np.linalg.norm(tip - [0.72, 0.0, 0.35]) < 0.03


BAD = {  # change of the Panda spec, the text the error points at, the message
    "unknown_link": (("link: panda_link5", "link: panda_lnk5"), "panda_lnk5",
                     "did you mean 'panda_link5'?"),
    "unknown_object": (("obstacles: all", "obstacles: [block, bal]"), "bal]",
                       "unknown object 'bal'"),
    "unknown_body": (("bodies: all", "bodies: [hand, wirst]"), "wirst",
                     "did you mean 'wrist'?"),
    "empty_bodies": (("bodies: all", "bodies: []"), "[]", "at least 1 item"),
    "zero_radius": (("radius: 0.07}]}", "radius: 0}]}"), "0}]}", "greater than 0"),
    "negative_size": (("size: [0.1, 0.1, 0.3]", "size: [0.1, -0.1, 0.3]"), "-0.1",
                      "greater than 0"),
    "nan_pose": (("position: [0.2, 0.4, 0.6]", "position: [0.2, .nan, 0.6]"), ".nan",
                 "finite number"),
    "no_spheres": (("spheres: [{offset: [0, 0, 0.0], radius: 0.07}]", "spheres: []"),
                   "[]}", "at least 1 item"),
    "name_clash": (("nodes:\n", "nodes:\n  keep_out: {parent: root, map: {type: frame_point, "
                    "frame: panda_hand}}\n"), "keep_out: {type: collision",
                   "which the spec already uses"),
    "pose_size": (("box_at: [0.55, 0.0, 0.35]", "box_at: [0.55, 0.0]"), "$box_at",
                  "must have 3 entries"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_collision_input_is_located(case, runner, tmp_path):
    (old, new), needle, message = BAD[case]
    result, text, spec = validate_edited(runner, tmp_path, PANDA, old, new)
    assert_located(result, text, needle, spec, message)


def test_a_start_inside_an_obstacle_gets_a_finite_velocity_that_points_out():
    """The block moved (a runtime parameter) onto the hand's sphere: the policy is finite
    there, on both paths, and moves the hand's sphere out (its distance grows)."""
    tree = tree_from_text(PANDA)
    q = np.array([0.0, 0.3, 0.0, -2.0, 0.0, 2.3, 0.785])
    for native in (True, False):
        policy = tree.compile(native=native)
        centre = policy.task("keep_out", q)[0][:3]
        at = centre + np.array([0.01, 0.0, 0.0])
        d0, J = pair_distance(policy, "hand_0_block", q, box_at=at)
        assert d0 < -0.05  # the sphere's centre is inside the block
        qd = policy(q, box_at=at)
        assert np.isfinite(qd).all()
        assert (J @ qd).item() > 0


def test_view_draws_a_png(tmp_path, runner):
    from treespec.cli import cli

    spec = tmp_path / "spec.yaml"
    spec.write_text(PANDA)
    out = tmp_path / "scene.png"
    result = runner.invoke(cli, ["view", str(spec), "--q", "0,-0.3,0,-2.2,0,2.0,0.785",
                                 "--param", "box_at=0.5,0.1,0.3", "-o", str(out)])
    assert result.exit_code == 0, result.output
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert width >= 600 and height >= 500
    bad = runner.invoke(cli, ["view", str(spec), "--q", "0,0", "-o", str(out)])
    assert bad.exit_code == 2 and "needs 7 joint values" in bad.stderr


def test_self_collision_pairs_measure_sphere_distances():
    """Every sphere of the forearm against every sphere of the hand: the distance is
    |c_a - c_b| - r_a - r_b with the centres from Pinocchio's kinematics, and its
    Jacobian matches central finite differences."""
    text = PANDA.replace("obstacles: all,", "obstacles: [], self_collision: [[forearm, hand]],")
    tree = tree_from_text(text)
    group = tree.groups["keep_out"]
    assert group.self_pairs == 2 * 3 and len(group.pairs) == 6
    assert "6 self-collision pairs" in tree.summary()
    policy = tree.compile(native=False)
    model, data = tree.robot.model, tree.robot.model.createData()
    spec = tree.source.spec
    rng = np.random.default_rng(5)
    for q in rng.uniform(-1, 1, (5, 7)) + np.array([0, -0.3, 0, -2.0, 0, 2.0, 0.8]):
        pin.framesForwardKinematics(model, data, tree.robot.pinocchio_q(q))
        for i, sa in enumerate(spec.bodies["forearm"].spheres):
            for j, sb in enumerate(spec.bodies["hand"].spheres):
                ca_ = data.oMf[tree.robot.frame_id("panda_link5")].act(np.array(sa.offset))
                cb = data.oMf[tree.robot.frame_id("panda_hand")].act(np.array(sb.offset))
                name = f"forearm_{i}_hand_{j}"
                d, J = pair_distance(policy, name, q)
                assert d == pytest.approx(np.linalg.norm(ca_ - cb) - sa.radius - sb.radius,
                                          abs=1e-12)
                fd = central_jacobian(lambda x, n=name: np.atleast_1d(
                    pair_distance(policy, n, x)[0]), q)
                assert np.abs(J - fd).max() <= 1e-6


@pytest.mark.parametrize("pairs, message", [("[[forearm, hnad]]", "did you mean 'hand'?"),
                                            ("[[hand, hand]]", "cannot collide with itself")])
def test_bad_self_collision_pairs_are_located(pairs, message, runner, tmp_path):
    from treespec.cli import cli

    text = PANDA.replace("obstacles: all,", f"obstacles: all, self_collision: {pairs},")
    spec = tmp_path / "spec.yaml"
    spec.write_text(text)
    result = runner.invoke(cli, ["validate", str(spec)])
    assert result.exit_code == 2 and message in result.stderr
    line = text.count("\n", 0, text.index(pairs)) + 1
    assert result.stderr.startswith(f"{spec}:{line}:"), result.stderr


def test_per_object_cutoffs():
    text = PANDA.replace("cutoff: 0.1, gain", "cutoff: 0.1, cutoffs: {ball: 0.03}, gain")
    tree = tree_from_text(text)
    cutoffs = {p.name(tree.groups["keep_out"].spheres): p.cutoff
               for p in tree.groups["keep_out"].pairs}
    assert cutoffs["hand_0_ball"] == 0.03 and cutoffs["hand_0_block"] == 0.1
    with pytest.raises(SpecError, match="'bal' is not one of the leaf's obstacles"):
        tree_from_text(text.replace("{ball: 0.03}", "{bal: 0.03}"))


def test_spheres_command_errors(runner, tmp_path):
    """A URDF without collision geometry, an unknown link, a coverage above 1: exit 2."""
    from treespec.cli import cli

    bare = tmp_path / "bare.urdf"
    bare.write_text("<robot name='b'><link name='a'/><link name='b'/><joint name='j' "
                    "type='revolute'><parent link='a'/><child link='b'/><axis xyz='0 0 1'/>"
                    "<limit lower='-1' upper='1' effort='1' velocity='1'/></joint></robot>")
    for args, message in (([str(bare)], "has no collision geometry"),
                          (["panda", "--link", "panda_lnk5"], "no collision geometry on "
                           "panda_lnk5"),
                          (["panda", "--coverage", "1.5"], "at most 1")):
        result = runner.invoke(cli, ["spheres", *args])
        assert result.exit_code == 2, (args, result.output)
        assert message in result.stderr and "Traceback" not in result.stderr
    out = tmp_path / "hand.yaml"
    ok = runner.invoke(cli, ["spheres", "panda", "--link", "panda_hand", "-o", str(out)])
    assert ok.exit_code == 0 and "panda_hand" in ok.stderr + ok.output
    assert out.read_text().startswith("# treespec spheres panda") and "link: panda_hand" in \
        out.read_text()


def test_the_inside_index_counts_the_crossings_of_brute_force(rng):
    """The grid-indexed ray test against every triangle compared with every point."""
    from treespec.spec.models import UrdfRobotSpec
    from treespec.spec.source import SourceMap
    from treespec.tree.geometry.spheres import RAYS, _RayIndex, link_pieces
    from treespec.tree.robot import build_urdf_robot

    robot = build_urdf_robot(UrdfRobotSpec(urdf="panda"), ROOT_DIR, SourceMap("t"))
    piece = link_pieces(robot)["panda_link4"][0]
    V, F = piece.V, piece.F
    lo, hi = V.min(0), V.max(0)
    P = rng.uniform(lo - 0.02, hi + 0.02, (400, 3))
    for d in RAYS:
        d = d / np.linalg.norm(d)
        a, b, c = (V[F[:, k]] for k in range(3))
        e1, e2 = b - a, c - a  # Moller-Trumbore, every pair
        h = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, h)
        s = P[:, None, :] - a[None]
        u = np.einsum("pij,ij->pi", s, h) / det
        q = np.cross(s, e1[None])
        v = (q @ d) / det
        t = np.einsum("ij,pij->pi", e2, q) / det
        brute = ((u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)).sum(1)
        assert np.array_equal(_RayIndex(V, F, d).crossings(P), brute)


def test_a_detailed_mesh_fits_in_bounded_memory(tmp_path):
    """The xArm7 (41,000 triangles; the inside test once needed 4.2 GiB) under the hostile
    corpus's 3 GiB address-space limit."""
    import sys

    from hostile import run_limited

    proc = run_limited([sys.executable, "-m", "treespec.cli", "spheres", "xarm7", "-o",
                        str(tmp_path / "b.yaml")], tmp_path, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "link7:" in (tmp_path / "b.yaml").read_text()
