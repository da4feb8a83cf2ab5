"""Collision checks between the robot and its scene, with Pinocchio's geometry model.

The robot's collision geometry comes from its URDF (meshes resolved through
example-robot-data's share folder or the URDF's own folder); the spec's
``scene`` objects become coal shapes fixed in the world. Every robot geometry
is paired with every scene object except the geometries of links fixed to the
world (the base stands on the table it is mounted on). Distances and
collisions are computed by coal through ``pinocchio.computeCollisions``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..tree.robot import Robot


def _placement(position, rpy):
    import pinocchio as pin

    return pin.SE3(pin.rpy.rpyToMatrix(*rpy), np.asarray(position, dtype=float))


def _shape(obj):
    import coal

    if obj.type == "box":
        return coal.Box(*obj.size)
    if obj.type == "sphere":
        return coal.Sphere(obj.radius)
    if obj.type == "capsule":
        return coal.Capsule(obj.radius, obj.length)
    return coal.Cylinder(obj.radius, obj.length)


@dataclass
class CollisionChecker:
    """``collides(q)`` and ``distance(q)`` for treespec's q of one robot and scene."""

    robot: Robot
    geometry: Any  # pinocchio.GeometryModel (no type stubs)
    scene_names: list[str]

    @classmethod
    def from_tree(cls, tree, pvec: np.ndarray | None = None) -> CollisionChecker:
        """The robot's collision geometry against the scene's objects, placed at the
        parameters ``pvec`` (the defaults when None)."""
        import pinocchio as pin

        robot = tree.robot
        geom = robot.collision_model("collision checks")
        n_robot = geom.ngeoms
        fixed = {i for i in range(n_robot) if geom.geometryObjects[i].parentJoint == 0}
        names = []
        for name, obj in tree.scene.items():
            position, rpy = obj.pose(tree.params.defaults if pvec is None else pvec)
            gid = geom.addGeometryObject(pin.GeometryObject(
                name, 0, 0, _placement(position, rpy), _shape(obj.spec)))
            names.append(name)
            for i in range(n_robot):
                if i not in fixed:
                    geom.addCollisionPair(pin.CollisionPair(i, gid))
        return cls(robot, geom, names)

    def _data(self):
        import pinocchio as pin

        return self.robot.model.createData(), pin.GeometryData(self.geometry)

    def collides(self, q) -> bool:
        import pinocchio as pin

        data, gdata = self._data()
        return bool(pin.computeCollisions(self.robot.model, data, self.geometry, gdata,
                                          self.robot.pinocchio_q(np.asarray(q)), True))

    def first_collision(self, Q) -> int | None:
        """Index of the first configuration in Q (T, dof) that collides, or None."""
        for k, q in enumerate(np.atleast_2d(Q)):
            if self.collides(q):
                return k
        return None

    def clearances(self, q) -> dict[str, tuple[float, str]]:
        """Per scene object: the smallest distance to any robot geometry (m; negative
        inside) and the link that geometry belongs to."""
        import pinocchio as pin

        out: dict[str, tuple[float, str]] = {}
        if not self.geometry.collisionPairs:
            return out
        data, gdata = self._data()
        pin.computeDistances(self.robot.model, data, self.geometry, gdata,
                             self.robot.pinocchio_q(np.asarray(q)))
        objects = self.geometry.geometryObjects
        frames = self.robot.model.frames
        for pair, result in zip(self.geometry.collisionPairs, gdata.distanceResults,
                                strict=True):
            name, d = objects[pair.second].name, float(result.min_distance)
            if name not in out or d < out[name][0]:
                geom = objects[pair.first]
                link = frames[geom.parentFrame].name if geom.parentFrame < len(frames) \
                    else geom.name
                out[name] = (d, link)
        return out

    def distance(self, q) -> float:
        """Smallest distance between the robot and the scene (m; negative inside)."""
        import pinocchio as pin

        if not self.geometry.collisionPairs:
            return float("inf")
        data, gdata = self._data()
        pin.computeDistances(self.robot.model, data, self.geometry, gdata,
                             self.robot.pinocchio_q(np.asarray(q)))
        return float(min(r.min_distance for r in gdata.distanceResults))
