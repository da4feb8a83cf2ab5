"""Shared checks of the maps that read a URDF frame (point, axis, rotation)."""

from __future__ import annotations

from ...errors import SpecError, did_you_mean
from .base import EdgeMap, MapContext

# the known-list holds links and joints alike; this command lists them apart
FRAMES_HINT = " (`treespec robot <robot>` lists the links, joints and frames apart)"


class FrameMap(EdgeMap):
    from_config = True
    dim: int  # the output dimension, fixed per subclass

    def check(self, ctx: MapContext) -> int:
        self.check_frame(ctx)
        return self.dim

    def check_frame(self, ctx: MapContext) -> None:
        issues = []
        if ctx.parent != "root":
            issues.append(ctx.issue(None, f"a {self.type} map reads the configuration, so its "
                                    f"node's parent must be 'root', not '{ctx.parent}'"))
        if ctx.robot.model is None:
            issues.append(ctx.issue("frame", f"a {self.type} map needs a URDF robot; "
                                    "this spec's robot is a point system"))
        elif self.spec.frame not in ctx.robot.frame_names:
            issues.append(ctx.issue("frame", f"unknown frame '{self.spec.frame}'"
                                    + did_you_mean(self.spec.frame, ctx.robot.frame_names)
                                    + FRAMES_HINT))
        if issues:
            raise SpecError(issues)

    def describe(self) -> str:
        return f"{self.type}({self.spec.frame})"
