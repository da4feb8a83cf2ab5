"""Hand-written C for collision leaves: every pair in loops, with early exits.

A collision leaf's SX code is straight-line code for every (sphere, object)
pair, and all of it runs at every call: its C grows with the pairs and gcc's
time faster. The deployed policy instead calls one C function per collision
leaf (``templates/collision.c.in``, CasADi's external-function ABI, linked
into the deployed C as the learned leaves' C in :mod:`treespec.backend.learned_c` is):

    (frames of the leaf's links, params) -> (p_r, M_r, Phi)

The frames (origin, rotation, linear and angular Jacobians of each link that
carries spheres) come from the kinematics, a fixed cost per link; the spheres,
objects and pairs are tables. A body whose bounding sphere is beyond an
object's cutoff is skipped whole, and a pair beyond it costs one distance, so
the call time grows with the pairs near an object, not with all of them. The
numbers are those of :class:`treespec.tree.leaves.collision.Collision` (the tests
compare both).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..tree.geometry.distance import rotation_rpy
from ..tree.leaves.barrier import DELTA
from .ctext import code, fill_template, identifier, number
from .learned_c import build_external, c_table, sparsity_text

OBJECT_TYPES = {"sphere": 0, "box": 1, "cylinder": 2, "capsule": 3}


def links(leaf) -> list[str]:
    """The links that carry the leaf's spheres, in the order of the frames input."""
    return list(dict.fromkeys(s.link for s in leaf.group.spheres))


def kernel_prefix(tree, name: str) -> str:
    """The C name of collision leaf ``name``'s entry point (and of its tables)."""
    return f"{tree.name}_collision_{name}"


def frames_size(leaf, dof: int) -> int:
    """The size of the frames input: (12 + 6 dof) numbers per link (see link_frames)."""
    return (12 + 6 * dof) * len(links(leaf))


def link_frames(leaf, kin) -> ca.SX:
    """The frames input: per link t (3), R (9), Jv (3 x dof), Jw (3 x dof), column-major."""
    parts = []
    for link in links(leaf):
        R, t, jid = kin.frame(link)
        parts += [t, ca.vec(R), ca.vec(kin.point_jacobian(jid, t)),
                  ca.vec(kin.angular_jacobian(jid))]
    return ca.vertcat(*parts)


def _bodies(group):
    """Per body: first sphere, count, anchor sphere and bounding radius around it."""
    first, count, anchor, bound = [], [], [], []
    k = 0
    for n in group.bodies.values():
        spheres = group.spheres[k:k + n]
        offs = np.array([s.offset for s in spheres], float)
        radii = np.array([s.radius for s in spheres])
        # the anchor that gives the smallest sphere around all of the body's spheres
        reach = np.linalg.norm(offs[:, None] - offs[None], axis=2) + radii[None]
        a = int(np.argmin(reach.max(axis=1)))
        first.append(k)
        count.append(n)
        anchor.append(k + a)
        bound.append(float(reach[a].max()))
        k += n
    return first, count, anchor, bound


def kernel_source(prefix: str, tree, leaf) -> str:
    """C source of one collision leaf; the entry point is ``prefix`` (CasADi's ABI)."""
    group, spec, dof = leaf.group, leaf.spec, tree.robot.dof
    names = links(leaf)
    S = len(group.spheres)
    first, count, anchor, bound = _bodies(group)
    with_objects = {p.a for p in group.pairs if p.obj is not None}
    nbo = sum(1 for f in first if f in with_objects)  # object bodies come first
    objects = [leaf.objects[o] for o in group.obstacles]
    cut = {p.obj: p.cutoff for p in group.pairs if p.obj is not None}
    body_index = {b: i for i, b in enumerate(group.bodies)}
    self_pairs = list(dict.fromkeys((group.spheres[p.a].body, group.spheres[p.b].body)
                                    for p in group.pairs if p.obj is None))
    sizes, opos, orpy, oc, oR = [], [], [], [], []
    for obj in objects:
        s = obj.spec
        sizes += list(s.size) if s.type == "box" else [s.radius, getattr(s, "length", 0.0), 0.0]
        opos.append(obj.position.param.offset if obj.position.param else -1)
        orpy.append(obj.rpy.param.offset if obj.rpy.param else -1)
        oc += list(obj.position.const) if obj.position.param is None else [0.0] * 3
        rpy = obj.rpy.const if obj.rpy.param is None else np.zeros(3)
        oR += list(np.asarray(ca.DM(rotation_rpy(ca.DM(rpy)))).ravel())  # row-major
    src = [
        c_table(f"{prefix}_sl", [names.index(s.link) for s in group.spheres], "int"),
        c_table(f"{prefix}_so", [s.offset for s in group.spheres]),
        c_table(f"{prefix}_sr", [s.radius for s in group.spheres]),
        c_table(f"{prefix}_bfirst", first, "int"), c_table(f"{prefix}_bcount", count, "int"),
        c_table(f"{prefix}_banchor", anchor, "int"), c_table(f"{prefix}_bbound", bound),
        c_table(f"{prefix}_otype", [OBJECT_TYPES[o.type] for o in objects], "int"),
        c_table(f"{prefix}_osize", sizes), c_table(f"{prefix}_ocut", [cut[o] for o in
                                                                      group.obstacles]),
        c_table(f"{prefix}_opos", opos, "int"), c_table(f"{prefix}_orpy", orpy, "int"),
        c_table(f"{prefix}_oc", oc), c_table(f"{prefix}_oR", oR),
        c_table(f"{prefix}_pa", [body_index[a] for a, _ in self_pairs], "int"),
        c_table(f"{prefix}_pb", [body_index[b] for _, b in self_pairs], "int"),
    ]
    n_par = tree.params.size
    lstride = 12 + 6 * dof
    values = {
        "P": identifier(prefix), "DOF": number(dof), "NS": number(S), "NSX": number(max(S, 1)),
        "NB": number(len(first)), "NBO": number(nbo), "NL": number(len(names)),
        "NO": number(len(objects)), "NSP": number(len(self_pairs)), "NPAR": number(n_par),
        "LSTRIDE": number(lstride), "GAIN": number(float(spec.gain)),
        "METRIC": number(float(spec.metric)), "DELTA": number(float(DELTA)),
        "SELFCUT": number(float(spec.cutoff)),
        "SP_F": sparsity_text(frames_size(leaf, dof), 1), "SP_PAR": sparsity_text(n_par, 1),
        "SP_P": sparsity_text(dof, 1), "SP_M": sparsity_text(dof, dof),
        "SP_PHI": sparsity_text(1, 1),
    }
    return code("".join(src) + fill_template("collision.c.in", values))


def fast_collisions(tree) -> tuple[dict[str, ca.Function], str]:
    """External Functions (built) for every collision leaf, and their C source: the
    hand-written C evaluated by CasADi's virtual machine, for checking it.

    Raises :class:`~treespec.errors.NativeBuildError` when they cannot be built.
    """
    functions, sources = {}, []
    for name in tree.groups:
        prefix = kernel_prefix(tree, name)
        src = kernel_source(prefix, tree, tree.leaves[name])
        functions[name] = build_external(prefix, src)
        sources.append(src)
    return functions, "".join(sources)
