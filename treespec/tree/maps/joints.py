"""``joints``: a subset of the parent's coordinates, z = x[idx].

From the root, joints are named as in ``robot.joints``; from other nodes they
are integer indices.
"""

from __future__ import annotations

from ...errors import SpecError, did_you_mean
from .base import EdgeMap, MapContext


class JointsSelect(EdgeMap):
    type = "joints"

    def check(self, ctx: MapContext) -> int:
        names = ctx.robot.joint_names if ctx.parent == "root" else []
        self.index, issues = [], []
        for i, item in enumerate(self.spec.joints):
            key = ("joints", i)
            if isinstance(item, int):
                if not 0 <= item < ctx.in_dim:
                    issues.append(ctx.smap.issue((*ctx.path, *key), f"index {item} is out of "
                                                 f"range for a parent of dimension {ctx.in_dim}"))
                self.index.append(item)
            elif item in names:
                self.index.append(names.index(item))
            else:
                hint = did_you_mean(item, names) if names else \
                    "; joints are named only when the parent is 'root', use indices here"
                issues.append(ctx.smap.issue((*ctx.path, *key), f"unknown joint '{item}'{hint}"))
        if issues:
            raise SpecError(issues)
        if len(set(self.index)) != len(self.index):
            raise SpecError(ctx.issue("joints", "a joint is selected twice"))
        return len(self.index)

    def expression(self, x, P):
        return x[self.index]

    def describe(self) -> str:
        return f"joints{self.index}"
