"""Spheres that cover a robot's collision geometry, link by link.

For each link, the URDF's collision geometry (meshes and primitives, loaded
through Pinocchio's geometry model) is sampled on its surface (area-weighted),
and candidate centres are scored: a grid inside each piece, and points on and
under the surface. A centre at depth ``d`` below the surface gets the radius
``d + overshoot``, so the sphere reaches at most ``overshoot`` past the geometry.
A greedy set cover then takes, one at a time, the candidate that covers the most
surface samples not yet covered, until the requested fraction is covered.

``fit_robot`` reports, per link, the fraction of a fresh set of 10,000 surface
samples inside the spheres and the largest overshoot, measured: points on
each sphere's surface that lie outside the link's geometry, and their
distance to it.

Time and memory grow with the triangles and the points, never with their product. The
inside test (the nonzero winding rule along rays) indexes each mesh once per ray
direction: in the plane across the ray, the triangles are binned into a grid, and a
point meets only the triangles of its cell. Distances to meshes are coal's BVH
queries, to primitives written out. Every figure is measured on the geometry the URDF
gives, nothing is simplified (benchmarks/bench_spheres.py: every arm of
example-robot-data, up to the SO-101's 399,000 triangles; docs/geometry.md).
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...errors import RobotError

DEFAULT_OVERSHOOT = 0.02  # m
DEFAULT_COVERAGE = 0.99
REFINE = 4  # random candidates around each of the deepest third of the grid points


@dataclass
class Piece:
    """One collision geometry of a link: triangles in the link's frame, and coal's object."""

    V: np.ndarray  # (n, 3)
    F: np.ndarray  # (m, 3) vertex indices
    shape: Any  # coal geometry, in the link frame through ``transform``
    transform: Any  # coal.Transform3s: piece frame -> link frame
    rays: list | None = None  # the inside test's index, one per ray (built when first used)

    def area(self) -> np.ndarray:
        a, b, c = (self.V[self.F[:, k]] for k in range(3))
        return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1)


@dataclass
class LinkFit:
    link: str
    spheres: list[tuple[np.ndarray, float]] = field(default_factory=list)  # (centre, radius)
    coverage: float = 0.0  # fraction of fresh surface samples inside a sphere
    overshoot: float = 0.0  # m, the farthest a sphere reaches outside the geometry
    triangles: int = 0  # of the link's collision geometry


def _box_mesh(half: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    V = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * half
    F = np.array([[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
                  [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]])
    return V, F


def _revolved(profile: list[tuple[float, float]], n: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """A closed surface of revolution about z from (radius, z) points, bottom to top."""
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    V: list[list[float]] = []
    F: list[list[int]] = []
    rings: list[list[int]] = []
    for r, z in profile:
        if r == 0:
            rings.append([len(V)])
            V.append([0.0, 0.0, z])
        else:
            rings.append(list(range(len(V), len(V) + n)))
            V += [[r * np.cos(a), r * np.sin(a), z] for a in ang]
    for lo, hi in zip(rings[:-1], rings[1:], strict=True):
        for k in range(n):
            a, b = lo[k % len(lo)], lo[(k + 1) % len(lo)]
            c, d = hi[k % len(hi)], hi[(k + 1) % len(hi)]
            if len(lo) > 1:
                F.append([a, b, d] if len(hi) > 1 else [a, b, c])
            if len(hi) > 1:
                F.append([a, d, c])
    return np.array(V), np.array(F)


def _primitive_mesh(shape) -> tuple[np.ndarray, np.ndarray]:
    kind = type(shape).__name__
    if kind == "Box":
        return _box_mesh(np.asarray(shape.halfSide, float))
    if kind == "Sphere":
        r = shape.radius
        t = np.linspace(-np.pi / 2, np.pi / 2, 17)
        return _revolved([(r * np.cos(a), r * np.sin(a)) for a in t])
    if kind == "Cylinder":
        r, h = shape.radius, shape.halfLength
        return _revolved([(0, -h), (r, -h), (r, h), (0, h)])
    if kind == "Capsule":
        r, h = shape.radius, shape.halfLength
        t = np.linspace(0, np.pi / 2, 9)
        low = [(r * np.sin(a), -h - r * np.cos(a)) for a in t]
        high = [(r * np.cos(a), h + r * np.sin(a)) for a in t]
        return _revolved(low + high)
    raise RobotError(f"collision geometry of type {kind} is not supported for sphere fitting "
                     "(meshes, boxes, spheres, cylinders and capsules are)")


def link_pieces(robot, allow_empty: bool = False) -> dict[str, list[Piece]]:
    """Each link's collision geometry, in the link's own frame (the URDF's <collision>);
    a URDF without any is an error unless ``allow_empty`` (then: no links)."""
    import coal

    geom = robot.collision_model("fitting spheres")
    out: dict[str, list[Piece]] = {}
    for g in geom.geometryObjects:
        frame = robot.model.frames[g.parentFrame]
        # geometry placements are relative to the parent joint; the link frame is too
        in_link = frame.placement.inverse() * g.placement
        shape = g.geometry
        if hasattr(shape, "num_tris"):
            V = np.asarray(shape.vertices(), float)
            F = np.array([[shape.tri_indices(i)[k] for k in range(3)]
                          for i in range(shape.num_tris)], dtype=int)
        else:
            V, F = _primitive_mesh(shape)
        T = coal.Transform3s()
        T.setRotation(in_link.rotation)
        T.setTranslation(in_link.translation)
        Vl = V @ in_link.rotation.T + in_link.translation
        out.setdefault(frame.name, []).append(Piece(Vl, F, shape, T))
    if not out and not allow_empty:
        raise RobotError(f"{robot.urdf_path}: the URDF has no collision geometry to fit "
                         "spheres to")
    return out


def _sample_triangles(tris: np.ndarray, areas: np.ndarray, n: int,
                      rng) -> tuple[np.ndarray, np.ndarray]:
    """n points on the triangles ``tris`` (m, 3, 3), uniformly by area, and the triangle
    each lies on, (n, 3, 3)."""
    idx = rng.choice(len(areas), size=n, p=areas / areas.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    t = tris[idx]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0]), t


def _triangles(piece: Piece) -> np.ndarray:
    return np.stack([piece.V[piece.F[:, k]] for k in range(3)], 1)


def sample_surface(pieces: list[Piece], n: int, rng) -> np.ndarray:
    """n points on the pieces' surfaces, uniformly by area."""
    areas = np.concatenate([p.area() for p in pieces])
    tris = np.concatenate([_triangles(p) for p in pieces])
    return _sample_triangles(tris, areas, n, rng)[0]


RAYS = (np.array([0.5773, 0.5774, 0.5775]), np.array([-0.6, 0.7, -0.3873]),
        np.array([0.1, -0.2, 0.9747]))  # off every axis and diagonal: no edge hit exactly


def _inside(piece: Piece, P: np.ndarray) -> np.ndarray:
    """Points inside the piece's surface by the nonzero rule: the winding number along
    a ray (crossings counted with the sign of the triangle's normal along the ray) is not
    zero, 3 rays voting. Parity would call the overlap of two shells outside: CAD
    exports often hold a link as overlapping closed parts (the UR10's forearm), and
    there parity finds sphere points 3 cm deep in the mesh to be outside it."""
    if piece.rays is None:
        piece.rays = [_RayIndex(piece.V, piece.F, d) for d in RAYS]
    votes = sum((index.winding(P) != 0).astype(int) for index in piece.rays)
    return np.asarray(votes) >= 2


CELL_TRIANGLES = 8  # triangles per cell of the inside test's grid, about
MAX_CELLS = 64  # a triangle whose box covers more cells is tested against every point


class _RayIndex:
    """The triangles of a mesh as a ray along ``d`` meets them, indexed once: in the
    plane across the ray, the triangles are binned by their bounding boxes into a grid of
    about CELL_TRIANGLES triangles a cell (CSR: cell -> triangles); a point is tested
    (barycentric coordinates, and the crossing beyond the point) only against the
    triangles of its cell, so a query costs what its points and their cells hold, not
    the points times the triangles. Triangles whose box covers more than MAX_CELLS cells
    are kept apart and compared with every point."""

    def __init__(self, V: np.ndarray, F: np.ndarray, d: np.ndarray):
        d = d / np.linalg.norm(d)
        u = np.cross(d, [1.0, 0.0, 0.0] if abs(d[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        self.u, self.w = u, np.cross(d, u)
        a, b, c = (V[F[:, k]] for k in range(3))
        normal = np.cross(b - a, c - a)
        along = normal @ d
        keep = np.abs(along) > 1e-15  # a triangle edge-on to the ray is never crossed
        self.a, self.normal, self.along = a[keep], normal[keep], along[keep]
        self.plane = np.stack([np.stack([x[keep] @ u, x[keep] @ self.w], 1)
                               for x in (a, b, c)], 1)  # (F, 3, 2)
        self.lo, self.hi = self.plane.min(1), self.plane.max(1)
        n = len(self.a)
        self.g = g = int(np.clip(np.sqrt(n / CELL_TRIANGLES), 1, 1024))
        if not n:
            return
        self.origin = self.lo.min(0)
        self.size = np.maximum(self.hi.max(0) - self.origin, 1e-12) / g
        c0, c1 = self._cell(self.lo), self._cell(self.hi)
        span = c1 - c0 + 1
        per = span[:, 0] * span[:, 1]
        self.big = np.flatnonzero(per > MAX_CELLS)
        per[self.big] = 0
        tri = np.repeat(np.arange(n), per)
        k = np.arange(len(tri)) - np.repeat(np.cumsum(per) - per, per)
        cell = (c0[tri, 0] + k % span[tri, 0]) * g + c0[tri, 1] + k // span[tri, 0]
        order = np.argsort(cell, kind="stable")
        self.tri = tri[order]
        self.start = np.searchsorted(cell[order], np.arange(g * g + 1))

    def _cell(self, X: np.ndarray) -> np.ndarray:
        return np.clip(((X - self.origin) / self.size).astype(int), 0, self.g - 1)

    def crossings(self, P: np.ndarray) -> np.ndarray:
        """How many triangles the ray from each point crosses."""
        i, j = self._hits(P)
        return np.bincount(i, minlength=len(P))

    def winding(self, P: np.ndarray) -> np.ndarray:
        """The ray's crossings counted +1 where it leaves through a triangle (its normal
        along the ray) and -1 where it enters: the winding number of a closed surface
        about each point, whatever the number of shells that overlap there."""
        i, j = self._hits(P)
        return np.bincount(i, weights=np.sign(self.along[j]), minlength=len(P)).astype(int)

    def _hits(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(point, triangle) index pairs of every crossing of a ray from a point."""
        if not len(self.a) or not len(P):
            return np.zeros(0, int), np.zeros(0, int)
        Q = np.stack([P @ self.u, P @ self.w], 1)
        outside = ((Q < self.origin) | (Q > self.origin + self.g * self.size)).any(1)
        pc = self._cell(Q)
        pcell = pc[:, 0] * self.g + pc[:, 1]
        counts = np.where(outside, 0, self.start[pcell + 1] - self.start[pcell])
        i = np.repeat(np.arange(len(Q)), counts)
        offs = np.arange(len(i)) - np.repeat(np.cumsum(counts) - counts, counts)
        j = self.tri[np.repeat(self.start[pcell], counts) + offs]
        if len(self.big):
            block = max(1, (1 << 22) // len(self.big))
            found_i, found_j = [i], [j]
            for s in range(0, len(Q), block):
                m = ((Q[s:s + block, None] >= self.lo[self.big][None]) &
                     (Q[s:s + block, None] <= self.hi[self.big][None])).all(2)
                bi, bj = np.nonzero(m)
                found_i.append(bi + s)
                found_j.append(self.big[bj])
            i, j = np.concatenate(found_i), np.concatenate(found_j)
        box = ((Q[i] >= self.lo[j]) & (Q[i] <= self.hi[j])).all(1)
        i, j = i[box], j[box]
        A, B, C = self.plane[j, 0], self.plane[j, 1], self.plane[j, 2]
        v0, v1, v2 = C - A, B - A, Q[i] - A
        d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
        d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
        den = d00 * d11 - d01 * d01
        ok = np.abs(den) > 1e-300
        den = np.where(ok, den, 1.0)
        beta = (d11 * d20 - d01 * d21) / den
        gamma = (d00 * d21 - d01 * d20) / den
        t = ((self.a[j] - P[i]) * self.normal[j]).sum(1) / self.along[j]
        hit = ok & (beta >= 0) & (gamma >= 0) & (beta + gamma <= 1) & (t > 0)
        return i[hit], j[hit]


def _primitive_distance(shape, X: np.ndarray) -> np.ndarray | None:
    """Distance from points in a primitive's own frame to its surface, from inside or
    outside; None for a mesh. Written out because coal's distance from a point inside a
    cylinder is its penetration depth along the radius only (a point 2 cm under a cap
    of a cylinder 5 cm in radius gets 5 cm), which made the spheres there too big."""
    kind = type(shape).__name__
    if kind == "Sphere":
        return np.abs(np.linalg.norm(X, axis=1) - shape.radius)
    if kind == "Box":
        e = np.abs(X) - np.asarray(shape.halfSide, float)
        out = np.linalg.norm(np.maximum(e, 0.0), axis=1)
        return np.where((e <= 0).all(1), -e.max(1), out)
    if kind == "Cylinder":
        e = np.stack([np.linalg.norm(X[:, :2], axis=1) - shape.radius,
                      np.abs(X[:, 2]) - shape.halfLength], 1)
        out = np.linalg.norm(np.maximum(e, 0.0), axis=1)
        return np.where((e <= 0).all(1), -e.max(1), out)
    if kind == "Capsule":
        h = shape.halfLength
        axis = np.stack([np.zeros(len(X)), np.zeros(len(X)), np.clip(X[:, 2], -h, h)], 1)
        return np.abs(np.linalg.norm(X - axis, axis=1) - shape.radius)
    return None


def _depth(piece: Piece, P: np.ndarray) -> np.ndarray:
    """Distance from each point to the piece's surface (unsigned): written out for the
    primitives, coal's BVH query for meshes."""
    import coal

    R = np.asarray(piece.transform.getRotation())
    t = np.asarray(piece.transform.getTranslation())
    exact = _primitive_distance(piece.shape, (np.asarray(P, float) - t) @ R)
    if exact is not None:
        return exact
    point, req = coal.Sphere(0.0), coal.DistanceRequest()
    out = np.empty(len(P))
    for i, p in enumerate(P):
        T = coal.Transform3s()
        T.setTranslation(p)
        out[i] = abs(coal.distance(piece.shape, piece.transform, point, T, req,
                                   coal.DistanceResult()))
    return out


def _candidates(pieces: list[Piece], per_axis: int, rng, step: float,
                discs: float) -> tuple[np.ndarray, np.ndarray]:
    """Points inside the link's geometry, and their depth in the piece holding them: a
    grid, and around its deepest third a few random points within half a cell (the
    medial axis seldom lies on a grid line; a point closer to a centre than that centre's
    depth is inside the same piece, so no inside test is needed for them); and points
    on and under the surface (``_surface_candidates``)."""
    centres, depths = [], []
    for piece in pieces:
        lo, hi = piece.V.min(0), piece.V.max(0)
        count = np.clip(np.ceil((hi - lo) / (GRID_STEP * step)), 1, per_axis).astype(int)
        axes = [np.linspace(lo[k], hi[k], count[k] + 2)[1:-1] for k in range(3)]
        G = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        G = G[_inside(piece, G)]
        if not len(G):
            continue
        D = _depth(piece, G)
        centres.append(G)
        depths.append(D)
        cell = (hi - lo) / (count + 1)
        deep = D >= np.quantile(D, 2.0 / 3.0)
        jitter = rng.uniform(-0.5, 0.5, (int(deep.sum()), REFINE, 3)) * cell
        near = np.linalg.norm(jitter, axis=2) < D[deep][:, None]
        J = (G[deep][:, None, :] + jitter)[near]
        if len(J):
            centres.append(J)
            depths.append(_depth(piece, J))
    C, D = _surface_candidates(pieces, step, max(SURFACE_CANDIDATES, 2 * discs), rng)
    centres.append(C)
    depths.append(D)
    return np.concatenate(centres), np.concatenate(depths)


GRID_STEP = 0.25  # the grid is no finer than this fraction of the overshoot: a centre
# moved by less than that changes a sphere's reach by less than the bound's tolerance
SURFACE_CANDIDATES = 1000  # surface points, each with points under it, per link, fewest
MAX_SURFACE_CANDIDATES = 20_000  # and most (2 per disc between)


def _surface_candidates(pieces: list[Piece], step: float, count: float,
                        rng) -> tuple[np.ndarray, np.ndarray]:
    """Points on the surface (depth 0) and under it along the normal, ``step`` and 2
    ``step`` deep, on either side (a mesh's triangles may face in or out; the inside test
    keeps the side that is inside). A sphere centred on the surface reaches no farther
    than its radius past it whatever the mesh, so every part of the surface can be
    covered within the bound: thin plates and shells the grid misses, and meshes whose
    inside cannot be told."""
    areas = [p.area() for p in pieces]
    total = sum(float(a.sum()) for a in areas)
    centres, depths = [], []
    for piece, area in zip(pieces, areas, strict=True):
        n = int(np.ceil(min(count, MAX_SURFACE_CANDIDATES) * float(area.sum()) /
                        max(total, 1e-300)))
        if not n or not area.sum():
            continue
        S, t = _sample_triangles(_triangles(piece), area, n, rng)
        normal = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        normal /= np.maximum(np.linalg.norm(normal, axis=1, keepdims=True), 1e-300)
        under = np.concatenate([S + k * step * normal for k in (-2, -1, 1, 2)])
        under = under[_inside(piece, under)]
        centres += [S, under]
        depths += [np.zeros(len(S)), _depth(piece, under) if len(under) else np.zeros(0)]
    return np.concatenate(centres), np.concatenate(depths)


def _balls(C: np.ndarray, R: np.ndarray, S: np.ndarray) -> np.ndarray:
    """balls[j, i]: sample i lies in sphere j (|s - c|^2 <= r^2, without an (m, n, 3)
    array; in float32 about the samples' centre, which is exact to well below a
    micrometre here)."""
    o = S.mean(0)
    S32, C32 = (S - o).astype(np.float32), (C - o).astype(np.float32)
    M = C32 @ S32.T  # |s - c|^2 <= r^2  <=>  2 s.c + r^2 - |c|^2 >= |s|^2, in place
    M *= 2.0
    M += (R * R - (C * C - 2.0 * C * o + o * o).sum(1)).astype(np.float32)[:, None]
    return M >= (S32 * S32).sum(1)[None]


def _covers(S: np.ndarray, C: np.ndarray, R: np.ndarray) -> np.ndarray:
    """covers[i, j]: sample i lies in sphere j."""
    return _balls(C, R, S).T


class _Incidence:
    """Which samples each candidate covers: a (candidates x samples) boolean array while
    that is at most DENSE_PAIRS entries, else compressed columns (candidate j covers
    the samples ``index[start[j]:start[j + 1]]``) computed a block of candidates at a
    time, so memory holds the pairs that meet (4 bytes each) and one block."""

    def __init__(self, S: np.ndarray, C: np.ndarray, R: np.ndarray):
        self.samples = len(S)
        self.dense: np.ndarray | None = None
        if len(S) * len(C) <= DENSE_PAIRS:
            self.dense = _balls(C, R, S)
            self.sizes = self.dense.sum(1)
            return
        block = max(1, DENSE_PAIRS // max(len(S), 1))
        counts, parts = [], []
        for s in range(0, len(C), block):
            j, i = np.nonzero(_balls(C[s:s + block], R[s:s + block], S))  # by candidate
            counts.append(np.bincount(j, minlength=len(C[s:s + block])))
            parts.append(i.astype(np.int32))
        self.start = np.zeros(len(C) + 1, np.int64)
        np.cumsum(np.concatenate(counts), out=self.start[1:])
        self.index = np.concatenate(parts)
        self.sizes = np.diff(self.start)

    def members(self, j: int) -> np.ndarray:
        if self.dense is not None:
            return np.flatnonzero(self.dense[j])
        return self.index[self.start[j]:self.start[j + 1]]

    def count(self) -> np.ndarray:
        """How many candidates cover each sample."""
        if self.dense is not None:
            return self.dense.sum(0)
        return np.bincount(self.index, minlength=self.samples)


DENSE_PAIRS = 1 << 26  # samples x candidates held as one boolean array, at most


def _greedy(S: np.ndarray, C: np.ndarray, R: np.ndarray, target: float) -> list[int]:
    """Candidates chosen, one at a time (the one that covers most samples not yet
    covered), until ``target`` of S is covered. With the dense incidence, each pick takes
    the samples it covers off every candidate's gain (the whole cover costs one pass over
    the array); with the compressed one, lazily: a gain only falls as the cover grows,
    so the candidate on top of a heap of gains known so far is counted again and taken
    if it still beats the next."""
    cover = _Incidence(S, C, R)
    covered = np.zeros(len(S), bool)
    done = 0
    chosen: list[int] = []
    if cover.dense is not None:
        gain = cover.sizes.astype(np.int64)
        while done < target * len(S) and len(chosen) < len(C):
            j = int(np.argmax(gain))
            if gain[j] == 0:
                break
            new = np.flatnonzero(cover.dense[j] & ~covered)
            chosen.append(j)
            covered[new] = True
            done += len(new)
            gain -= cover.dense[:, new].sum(1)
        return chosen
    heap = [(-int(n), j) for j, n in enumerate(cover.sizes) if n]
    heapq.heapify(heap)
    while done < target * len(S) and heap:
        _, j = heapq.heappop(heap)
        rows = cover.members(j)
        new = rows[~covered[rows]]
        if not len(new):
            continue
        if heap and len(new) < -heap[0][0]:
            heapq.heappush(heap, (-len(new), j))
            continue
        chosen.append(j)
        covered[new] = True
        done += len(new)
    return chosen


def _prune(S: np.ndarray, C: np.ndarray, R: np.ndarray, chosen: list[int],
           target: float) -> list[int]:
    """Drop spheres, smallest first, while the rest still cover ``target`` of S."""
    if not chosen:
        return chosen
    cover = _Incidence(S, C[chosen], R[chosen])
    count = cover.count()  # spheres covering each sample
    covered = int((count > 0).sum())
    keep = np.ones(len(chosen), bool)
    for k in sorted(range(len(chosen)), key=lambda k: R[chosen[k]]):
        rows = cover.members(k)
        lost = int((count[rows] == 1).sum())
        if keep.sum() > 1 and covered - lost >= target * len(S):
            keep[k] = False
            count[rows] -= 1
            covered -= lost
    return [c for c, kept in zip(chosen, keep, strict=True) if kept]


MAX_ROUNDS = 4  # fits that leave out the spheres reaching too far, then fit again
FILLS = 4  # gap fills of a fit, each on new samples
FIT_SAMPLES = (4000, 200_000)  # surface samples the cover is chosen on, fewest and most
SAMPLES_PER_DISC = 10  # of them per disc a sphere on the surface covers (radius ~overshoot)


def _discs(pieces: list[Piece], overshoot: float) -> float:
    """The link's area in discs of the smallest sphere's radius: how many spheres a
    thin link may need, and so how finely its surface is sampled. A fixed number of
    samples would be too few on a large link (Baxter's pedestal, 2.4 m^2): the cover
    fitted to them leaves gaps between them that fresh samples find."""
    area = sum(float(p.area().sum()) for p in pieces)
    return area / (np.pi * (0.95 * overshoot) ** 2)


def fit_link(link: str, pieces: list[Piece], rng, overshoot: float = DEFAULT_OVERSHOOT,
             coverage: float = DEFAULT_COVERAGE, per_axis: int = 16) -> LinkFit:
    """Spheres covering ``coverage`` of the link's surface, none reaching more than
    ``overshoot`` outside it. Both are measured, not assumed: the coverage on 10,000
    samples, with a margin of three standard errors of that estimate (so that fresh
    samples find it too); the overshoot of each chosen sphere on 200 points of its
    surface. A sphere found to reach too far (its centre outside a mesh that is not
    closed, where the inside test cannot be trusted) is left out of the candidates and
    the link is fitted again; the last of MAX_ROUNDS fits takes only spheres measured
    within the bound and those centred on the surface, which cannot reach past it."""
    discs = _discs(pieces, overshoot)
    C, depth = _candidates(pieces, per_axis, rng, overshoot, discs)
    R = depth + 0.95 * overshoot  # a margin under the limit for the measured overshoot
    fit_samples = int(np.clip(SAMPLES_PER_DISC * discs, *FIT_SAMPLES))
    S = sample_surface(pieces, fit_samples, rng)
    check = sample_surface(pieces, max(10_000, fit_samples), rng)
    target = min(1.0, coverage + 0.25 * (1 - coverage))  # fresh samples vary by ~0.1 %
    margin = 3.0 * np.sqrt(coverage * (1.0 - coverage) / len(check))
    allowed = np.ones(len(C), bool)
    reach = np.full(len(C), np.nan)  # measured, of the candidates chosen so far
    chosen = np.zeros(0, int)
    for round in range(MAX_ROUNDS):
        if round == MAX_ROUNDS - 1:  # spheres measured within the bound, or on the surface
            allowed &= (reach <= overshoot) | (depth == 0)
        idx = np.flatnonzero(allowed)
        if not len(idx):
            break
        chosen = idx[_prune(S, C[idx], R[idx], _greedy(S, C[idx], R[idx], target), target)]
        for _fill in range(FILLS):  # fill the gaps that fresh samples find, judged afresh
            inside = _covers(check, C[chosen], R[chosen]).any(1) if len(chosen) else \
                np.zeros(len(check), bool)
            if inside.mean() >= coverage + margin:
                break
            gaps = check[~inside]  # the greedy needs only the samples not yet covered
            need = np.ceil((coverage + 2.0 * margin) * len(check)) - inside.sum()
            more = idx[_greedy(gaps, C[idx], R[idx], min(1.0, need / len(gaps)))]
            chosen = np.concatenate([chosen, more])
            check = sample_surface(pieces, len(check), rng)
        fresh = chosen[np.isnan(reach[chosen])]
        reach[fresh] = sphere_overshoots(C[fresh], R[fresh], pieces, rng)
        too_far = chosen[reach[chosen] > overshoot]
        if not len(too_far):
            break
        allowed[too_far] = False
    chosen = chosen[~(reach[chosen] > overshoot)]  # none after the last round but by chance
    fit = LinkFit(link, [(C[i], float(R[i])) for i in chosen])
    fit.coverage = coverage_of(fit, sample_surface(pieces, 10_000, rng))
    fit.overshoot = float(reach[chosen].max()) if len(chosen) else 0.0
    fit.triangles = sum(len(p.F) for p in pieces)
    return fit


def coverage_of(fit: LinkFit, S: np.ndarray) -> float:
    if not fit.spheres:
        return 0.0
    C = np.array([c for c, _ in fit.spheres])
    R = np.array([r for _, r in fit.spheres])
    return float(_covers(S, C, R).any(1).mean())


OVERSHOOT_POINTS = 50_000  # sphere surface points measured at once


def sphere_overshoots(C: np.ndarray, R: np.ndarray, pieces: list[Piece], rng,
                      per_sphere: int = 200) -> np.ndarray:
    """For each sphere, the largest distance from a point of its surface (``per_sphere``
    random points) outside every piece to the link's geometry (m; 0 when none is)."""
    if not len(C):
        return np.zeros(0)
    block = max(1, OVERSHOOT_POINTS // per_sphere)
    if len(C) > block:  # a block of spheres at a time bounds the inside test's memory
        return np.concatenate([sphere_overshoots(C[s:s + block], R[s:s + block], pieces,
                                                 rng, per_sphere)
                               for s in range(0, len(C), block)])
    u = rng.normal(size=(len(C), per_sphere, 3))
    P = (C[:, None] + R[:, None, None] * u / np.linalg.norm(u, axis=2, keepdims=True))
    P = P.reshape(-1, 3)
    outside = np.ones(len(P), bool)
    for piece in pieces:
        outside &= ~_inside(piece, P)
    dist = np.zeros(len(P))
    if outside.any():
        dist[outside] = np.min([_depth(piece, P[outside]) for piece in pieces], axis=0)
    return dist.reshape(len(C), per_sphere).max(1)


def measured_overshoot(fit: LinkFit, pieces: list[Piece], rng, per_sphere: int = 200) -> float:
    """The largest distance from a point of a sphere's surface, outside every piece, to the
    link's geometry (m)."""
    if not fit.spheres:
        return 0.0
    C = np.array([c for c, _ in fit.spheres])
    R = np.array([r for _, r in fit.spheres])
    return float(sphere_overshoots(C, R, pieces, rng, per_sphere).max())


def fit_robot(robot, overshoot: float = DEFAULT_OVERSHOOT, coverage: float = DEFAULT_COVERAGE,
              links: list[str] | None = None, seed: int = 0) -> list[LinkFit]:
    """Spheres for every link with collision geometry (or the ``links`` named)."""
    rng = np.random.default_rng(seed)
    pieces = link_pieces(robot)
    names = links or list(pieces)
    unknown = [n for n in names if n not in pieces]
    if unknown:
        raise RobotError(f"no collision geometry on {', '.join(unknown)}; links with some: "
                         f"{', '.join(pieces)}")
    return [fit_link(n, pieces[n], rng, overshoot, coverage) for n in names]


def bodies_yaml(fits: list[LinkFit], header: str = "") -> str:
    """The fitted spheres as a spec's ``bodies:`` section (one body per link)."""
    lines = [f"# {line}" for line in header.splitlines()] + ["bodies:"]
    for fit in fits:
        lines.append(f"  {fit.link}:  # coverage {fit.coverage:.4f}, overshoot "
                     f"{fit.overshoot * 100:.2f} cm")
        lines.append(f"    link: {fit.link}")
        lines.append("    spheres:")
        for c, r in fit.spheres:
            lines.append(f"      - {{offset: [{c[0]:.4f}, {c[1]:.4f}, {c[2]:.4f}], "
                         f"radius: {r:.4f}}}")
    return "\n".join(lines) + "\n"
