"""The sphere fit's parts on geometry made to break them: overlapping shells, open
plates, primitives with caps, and the set cover on both of its incidence forms.

Each check is against something the fit does not use: the generalised winding number
(solid angles summed over every triangle) for inside, distances to dense samples of the
exact surface for the primitives, and a brute-force gain for the greedy cover."""

from __future__ import annotations

import numpy as np
import pytest

coal = pytest.importorskip("coal")

from treespec.tree.geometry import spheres as sp  # noqa: E402


def _box(lo, hi):
    V, F = sp._box_mesh(np.ones(3))
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return (V + 1) / 2 * (hi - lo) + lo, F


def _piece(V, F, shape=None):
    if shape is None:
        shape = coal.BVHModelOBBRSS()
        shape.beginModel(len(F), len(V))
        shape.addVertices(np.asarray(V, float))
        shape.addTriangles(np.asarray(F, int))
        shape.endModel()
    return sp.Piece(np.asarray(V, float), np.asarray(F, int), shape, coal.Transform3s())


def _two_boxes():
    """Two closed boxes that overlap, as one mesh (how CAD exports often hold a link)."""
    V1, F1 = _box([0, 0, 0], [0.2, 0.1, 0.1])
    V2, F2 = _box([0.1, -0.05, -0.05], [0.3, 0.15, 0.15])
    return np.concatenate([V1, V2]), np.concatenate([F1, F2 + len(V1)])


def _winding(V, F, Q):
    """The generalised winding number of the triangles about each point (brute force)."""
    a, b, c = (V[F[:, k]] for k in range(3))
    A, B, C = a[None] - Q[:, None], b[None] - Q[:, None], c[None] - Q[:, None]
    la, lb, lc = (np.linalg.norm(X, axis=2) for X in (A, B, C))
    num = (A * np.cross(B, C)).sum(2)
    den = la * lb * lc + (A * B).sum(2) * lc + (B * C).sum(2) * la + (C * A).sum(2) * lb
    return 2 * np.arctan2(num, den).sum(1) / (4 * np.pi)


def test_inside_holds_where_shells_overlap_and_for_inverted_meshes(rng):
    """Where two shells overlap, a ray crosses an even number of triangles (parity says
    outside); the nonzero rule agrees with the winding number there, on points all over
    the box, and for the same mesh with every triangle turned inside out."""
    V, F = _two_boxes()
    overlap = rng.uniform([0.11, 0.01, 0.01], [0.19, 0.09, 0.09], (200, 3))
    piece = _piece(V, F)
    assert sp._inside(piece, overlap).all()
    index = sp._RayIndex(V, F, sp.RAYS[0])
    assert (index.crossings(overlap) % 2 == 0).all()  # what parity would have said
    Q = rng.uniform([-0.05, -0.1, -0.1], [0.35, 0.2, 0.2], (2000, 3))
    truth = np.abs(_winding(V, F, Q)) > 0.5
    assert truth.sum() > 300 and (~truth).sum() > 300
    assert np.array_equal(sp._inside(_piece(V, F), Q), truth)
    assert np.array_equal(sp._inside(_piece(V, F[:, ::-1]), Q), truth)


def _exact_surface(kind, shape, n, rng):
    """Dense samples of a primitive's exact surface (not its tessellation)."""
    if kind == "Box":
        h = np.asarray(shape.halfSide)
        P = rng.uniform(-h, h, (n, 3))
        axis = rng.integers(0, 3, n)
        P[np.arange(n), axis] = h[axis] * rng.choice([-1, 1], n)
        return P
    if kind == "Sphere":
        u = rng.normal(size=(n, 3))
        return shape.radius * u / np.linalg.norm(u, axis=1, keepdims=True)
    r, h = shape.radius, shape.halfLength
    t = rng.uniform(0, 2 * np.pi, n)
    ring = np.stack([np.cos(t), np.sin(t)], 1)
    if kind == "Cylinder":
        side = np.column_stack([r * ring, rng.uniform(-h, h, n)])
        rho = r * np.sqrt(rng.random(n))
        caps = np.column_stack([rho[:, None] * ring, h * rng.choice([-1, 1], n)])
        return np.concatenate([side, caps])
    u = rng.normal(size=(n, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    ends = r * u + np.outer(np.sign(u[:, 2]), [0, 0, h])
    side = np.column_stack([r * ring, rng.uniform(-h, h, n)])
    return np.concatenate([ends, side])


@pytest.mark.parametrize("shape", [coal.Box(0.1, 0.2, 0.3), coal.Sphere(0.07),
                                   coal.Cylinder(0.05, 0.2), coal.Capsule(0.04, 0.15)],
                         ids=["box", "sphere", "cylinder", "capsule"])
def test_primitive_depths_match_the_exact_surface(shape, rng):
    """Distances from points inside and around each primitive (a point under a
    cylinder's cap included, where coal's own answer is the radius) against the nearest
    of 400,000 samples of its exact surface."""
    from scipy.spatial import cKDTree

    kind = type(shape).__name__
    tree = cKDTree(_exact_surface(kind, shape, 200_000, rng))
    X = rng.uniform(-0.2, 0.2, (500, 3))
    if kind == "Cylinder":
        X[0] = [0.0, 0.0, 0.08]  # 2 cm under the cap, 5 cm from the side
    got = sp._primitive_distance(shape, X)
    want = tree.query(X)[0]
    assert np.all(got <= want + 1e-9) and np.all(want - got < 2.5e-3)
    if kind == "Cylinder":
        assert abs(got[0] - 0.02) < 1e-12


def _plate():
    """An open square plate, 0.2 m, one triangle thick: nothing is inside it."""
    V = np.array([[0, 0, 0], [0.2, 0, 0], [0.2, 0.2, 0], [0, 0.2, 0]], float)
    return V, np.array([[0, 1, 2], [0, 2, 3]])


@pytest.mark.parametrize("make", ["two_boxes", "plate", "cylinder"])
def test_fits_cover_hard_geometry_within_the_bound(make, rng):
    """Overlapping shells, an open plate (no inside at all: the grid finds no candidate)
    and a cylinder primitive: >= 99 % of fresh samples covered, and no sphere point
    outside the geometry (by the winding number) farther than 2 cm from it (by coal)."""
    if make == "two_boxes":
        pieces = [_piece(*_two_boxes())]
    elif make == "plate":
        pieces = [_piece(*_plate())]
    else:
        shape = coal.Cylinder(0.05, 0.3)
        pieces = [_piece(*sp._primitive_mesh(shape), shape=shape)]
    fit = sp.fit_link("link", pieces, rng)
    assert fit.spheres and fit.coverage >= 0.99
    assert sp.coverage_of(fit, sp.sample_surface(pieces, 20_000, rng)) >= 0.99
    C = np.array([c for c, _ in fit.spheres])
    R = np.array([r for _, r in fit.spheres])
    u = rng.normal(size=(len(C), 300, 3))
    P = (C[:, None] + R[:, None, None] * u / np.linalg.norm(u, axis=2, keepdims=True))
    P = P.reshape(-1, 3)
    piece = pieces[0]
    if make == "cylinder":
        outside = (np.linalg.norm(P[:, :2], axis=1) > 0.05) | (np.abs(P[:, 2]) > 0.15)
    else:
        outside = np.abs(_winding(piece.V, piece.F, P)) < 0.5
    point, far = coal.Sphere(0.0), 0.0
    for p in P[outside]:
        T = coal.Transform3s()
        T.setTranslation(p)
        far = max(far, abs(coal.distance(piece.shape, coal.Transform3s(), point, T,
                                          coal.DistanceRequest(), coal.DistanceResult())))
    assert far <= 0.02, far


@pytest.mark.parametrize("dense", [True, False])
def test_the_greedy_cover_takes_the_best_candidate_each_time(dense, rng, monkeypatch):
    """On either incidence form (the dense array, or compressed columns with lazy gains),
    each pick covers as many uncovered samples as the best candidate would, counted by
    brute force, and the picks reach the target."""
    if not dense:
        monkeypatch.setattr(sp, "DENSE_PAIRS", 0)
    S = rng.uniform(-1, 1, (1500, 3))
    C = rng.uniform(-1, 1, (400, 3))
    R = rng.uniform(0.05, 0.4, 400)
    cover = sp._Incidence(S, C, R)
    assert (cover.dense is not None) == dense
    chosen = sp._greedy(S, C, R, 0.95)
    brute = np.linalg.norm(S[:, None] - C[None], axis=2) <= R[None]
    covered = np.zeros(len(S), bool)
    for j in chosen:
        gains = (brute & ~covered[:, None]).sum(0)
        assert gains[j] == gains.max() > 0
        covered |= brute[:, j]
    assert covered.mean() >= 0.95
    kept = sp._prune(S, C, R, chosen, 0.9)
    assert set(kept) <= set(chosen) and brute[:, kept].any(1).mean() >= 0.9
