"""CasADi forward kinematics against Pinocchio on every fixed-base arm shipped.

Positions, rotations, point Jacobians and axis Jacobians of every frame of
each robot, on 1000 random configurations within the joint limits.
"""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from treespec.spec.models import UrdfRobotSpec
from treespec.spec.source import SourceMap
from treespec.tree.robot import build_urdf_robot

ARMS = ["panda", "ur3", "ur5", "ur10", "xarm7", "so100", "so101", "baxter", "z1",
        "double_pendulum_continuous"]
N = 1000
TOL = 1e-12


def random_configurations(robot, rng, n):
    lo = np.where(np.isfinite(robot.lower), robot.lower, -np.pi)
    hi = np.where(np.isfinite(robot.upper), robot.upper, np.pi)
    return rng.uniform(lo, hi, size=(n, robot.dof))


def casadi_frames(robot, frames):
    q = ca.SX.sym("q", robot.dof)
    kin = robot.kinematics(q)
    outs = []
    for name in frames:
        R, p, jid = kin.frame(name)
        outs += [p, ca.reshape(R, 9, 1), ca.reshape(kin.point_jacobian(jid, p), -1, 1),
                 ca.reshape(kin.angular_jacobian(jid), -1, 1)]
    return ca.Function("fk", [q], [ca.vertcat(*outs)], {"cse": True})


def pinocchio_frames(robot, frames, q):
    model = robot.model
    data = model.createData()
    qp = robot.pinocchio_q(q)
    pin.forwardKinematics(model, data, qp)
    pin.updateFramePlacements(model, data)
    pin.computeJointJacobians(model, data, qp)
    outs = []
    for name in frames:
        fid = robot.frame_id(name)
        J = reduced_jacobian(robot, pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED))
        outs += [data.oMf[fid].translation, data.oMf[fid].rotation.ravel(order="F"),
                 J[:3].ravel(order="F"), J[3:].ravel(order="F")]
    return np.concatenate(outs)


def reduced_jacobian(robot, J_full):
    """Pinocchio's Jacobian over every joint -> over treespec's q, by the chain rule:
    an active joint's column, plus multiplier x the column of each joint mimicking it."""
    J = np.zeros((J_full.shape[0], robot.dof))
    for j in robot.joints:
        col = robot.model.joints[j.pin_id].idx_v
        if j.index is not None:
            J[:, j.index] += J_full[:, col]
        elif j.follows is not None:
            J[:, j.follows] += j.multiplier * J_full[:, col]
    return J


@pytest.mark.parametrize("name", ARMS)
def test_forward_kinematics_matches_pinocchio(name, rng):
    robot = build_urdf_robot(UrdfRobotSpec(urdf=name), Path("."), SourceMap("t"))
    frames = robot.frame_names
    Q = random_configurations(robot, rng, N)
    ours = np.asarray(casadi_frames(robot, frames).map(N)(Q.T)).T
    ref = np.stack([pinocchio_frames(robot, frames, q) for q in Q])
    assert ours.shape == ref.shape
    assert np.abs(ours - ref).max() <= TOL


def test_locked_joints_and_axis_jacobian(rng):
    """A Panda with fingers locked: axis Jacobian w x (R e_k) and locked values; the second
    finger joint mimics the first (its <mimic>), so it takes the first one's value."""
    spec = UrdfRobotSpec(urdf="panda", joints=[f"panda_joint{i}" for i in range(1, 8)],
                         locked={"panda_finger_joint1": 0.03})
    robot = build_urdf_robot(spec, Path("."), SourceMap("t"))
    assert robot.dof == 7
    q = ca.SX.sym("q", 7)
    kin = robot.kinematics(q)
    R, p, jid = kin.frame("panda_leftfinger")
    W = kin.angular_jacobian(jid)
    f = ca.Function("f", [q], [p, ca.horzcat(*[ca.cross(W[:, i], R[:, 2]) for i in range(7)])])
    model, data = robot.model, robot.model.createData()
    fid = robot.frame_id("panda_leftfinger")
    for qn in random_configurations(robot, rng, 50):
        qp = robot.pinocchio_q(qn)
        assert qp[7] == 0.03 and qp[8] == 0.03
        pin.forwardKinematics(model, data, qp)
        pin.updateFramePlacements(model, data)
        pin.computeJointJacobians(model, data, qp)
        J = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)[:, :7]
        z = data.oMf[fid].rotation[:, 2]
        Jaxis = np.cross(J[3:].T, z).T
        pz, Jz = f(qn)
        assert np.abs(np.asarray(pz).ravel() - data.oMf[fid].translation).max() <= TOL
        assert np.abs(np.asarray(Jz) - Jaxis).max() <= TOL
