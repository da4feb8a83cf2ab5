"""``treespec view``: the robot at a configuration with its spheres and the scene.

A headless PNG (matplotlib, the ``plot`` extra): the kinematic chain as a line
through the joints' origins, every body sphere of the spec where its link puts
it, and every scene object (boxes, cylinders, capsules, spheres) at its pose
for the given parameters, so a person can check at a glance that the spheres
hug the arm and the obstacles are where they should be.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .figures import pyplot, save_figure


def _sphere_mesh(centre, radius, n: int = 10):
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, n), np.linspace(0, np.pi, n))
    return (centre[0] + radius * np.cos(u) * np.sin(v), centre[1] + radius * np.sin(u) * np.sin(v),
            centre[2] + radius * np.cos(v))


def _rotation(rpy) -> np.ndarray:
    import pinocchio as pin

    return np.asarray(pin.rpy.rpyToMatrix(*rpy))


def draw_object(ax, obj, pvec: np.ndarray, color: str = "#d9534f") -> None:
    """One scene object at its pose for the parameter vector ``pvec``."""
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    position, rpy = obj.pose(pvec)
    R, s = _rotation(rpy), obj.spec
    if s.type == "sphere":
        ax.plot_surface(*_sphere_mesh(position, s.radius), color=color, alpha=0.35, lw=0)
    elif s.type == "box":
        h = 0.5 * np.asarray(s.size)
        c = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h
        c = c @ R.T + position
        faces = [[0, 1, 3, 2], [4, 5, 7, 6], [0, 1, 5, 4], [2, 3, 7, 6], [0, 2, 6, 4],
                 [1, 3, 7, 5]]
        ax.add_collection3d(Poly3DCollection([c[f] for f in faces], facecolor=color,
                                             alpha=0.3, edgecolor="#8b1e1a", lw=0.5))
    else:  # cylinder or capsule along the local z axis
        a, z = np.meshgrid(np.linspace(0, 2 * np.pi, 16), np.linspace(-0.5, 0.5, 2) * s.length)
        pts = np.stack([s.radius * np.cos(a), s.radius * np.sin(a), z], -1) @ R.T + position
        ax.plot_surface(pts[..., 0], pts[..., 1], pts[..., 2], color=color, alpha=0.35, lw=0)
        if s.type == "capsule":
            for end in (-0.5, 0.5):
                ax.plot_surface(*_sphere_mesh(position + R[:, 2] * end * s.length, s.radius),
                                color=color, alpha=0.35, lw=0)
    ax.text(*position, obj.name, fontsize=7)


def draw_scene(tree, q: np.ndarray, path: str | Path, params: dict | None = None) -> Path:
    """The robot at ``q`` (joint order of the tree), its spheres and the scene, as a PNG."""
    import pinocchio as pin

    plt = pyplot()
    pvec = tree.params.pack(params or {})
    model = tree.robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, tree.robot.pinocchio_q(np.asarray(q, float)))
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    chain = np.array([data.oMi[j].translation for j in range(model.njoints)])
    for j in range(1, model.njoints):  # each joint to its parent
        p = model.parents[j]
        ax.plot(*zip(chain[p], chain[j], strict=True), color="#333333", lw=2)
    for body in tree.source.spec.bodies.values():
        oMf = data.oMf[tree.robot.frame_id(body.link)]
        for sphere in body.spheres:
            centre = oMf.act(np.asarray(sphere.offset, float))
            ax.plot_wireframe(*_sphere_mesh(centre, sphere.radius, 8), color="#337ab7",
                              lw=0.3, alpha=0.6)
    for obj in tree.scene.values():
        draw_object(ax, obj, pvec)
    everything = [chain] + [np.asarray(o.pose(pvec)[0])[None] for o in tree.scene.values()]
    pts = np.concatenate(everything)
    centre, half = pts.mean(0), max(0.3, 0.6 * np.ptp(pts, 0).max())
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)
    ax.set_zlim(max(0.0, centre[2] - half), centre[2] + half)
    ax.set_box_aspect((1, 1, 1))
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_zlabel("z (m)")
    n = sum(len(b.spheres) for b in tree.source.spec.bodies.values())
    ax.set_title(f"{tree.name}: {n} body spheres, {len(tree.scene)} scene objects", fontsize=9)
    return save_figure(fig, path)
