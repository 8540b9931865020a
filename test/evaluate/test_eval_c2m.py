"""Signed cloud-to-mesh distance against closed-form answers, an independent brute force, known
displacements (closed box, open wavy surface), UTM-sized coordinates and the box's exact SDF."""
import numpy as np
import pytest

from eval_reference_impl import brute_unsigned
from eval_synth import box_mesh, face_normals, sample_displaced, wavy_mesh
from mls_georef.evaluate.c2m import (EDGE_AB, EDGE_BC, FACE, VERT_A, MeshError, TriangleMesh, c2m)

UTM = np.array([364000.0, 5621000.0, 100.0])


def box_points(rng, n, size=(20.0, 10.0, 8.0), margin=0.3, offset=0.003, noise=0.005):
    """Points on the 4 facades and the roof, >= margin from the edges, displaced along the outward
    normal by the known d_true (the evaluation note's small case)."""
    sx, sy, sz = size
    face = rng.integers(0, 5, n)
    u, v = rng.uniform(0, 1, n), rng.uniform(0, 1, n)
    lin = lambda a, L: margin + a * (L - 2 * margin)  # noqa: E731
    P = np.zeros((n, 3))
    N = np.zeros((n, 3))
    for k, (fix, val, nrm) in enumerate([(1, 0.0, (0, -1, 0)), (1, sy, (0, 1, 0)), (0, 0.0, (-1, 0, 0)),
                                         (0, sx, (1, 0, 0)), (2, sz, (0, 0, 1))]):
        m = face == k
        free = [a for a in range(3) if a != fix]
        L = [size[a] for a in free]
        P[m, free[0]] = lin(u[m], L[0])
        P[m, free[1]] = lin(v[m], L[1])
        P[m, fix] = val
        N[m] = nrm
    d = offset + rng.normal(0, noise, n)
    return P + d[:, None] * N, d


def figures(d):
    return d.mean(), np.median(d), np.sqrt(np.mean(d * d))


def test_closed_form_face_edge_vertex():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2]])
    P = np.array([[0.2, 0.2, 0.5], [0.5, -0.3, 0.4], [-0.3, -0.4, 0.0], [0.7, 0.7, -0.2]])
    r = c2m(P, V, F)
    assert r.distance_m == pytest.approx([0.5, 0.5, 0.5, -np.sqrt(0.08 + 0.04)], abs=1e-12)
    assert list(r.feature) == [FACE, EDGE_AB, VERT_A, EDGE_BC]
    assert r.closest_point == pytest.approx(np.array([[0.2, 0.2, 0], [0.5, 0, 0], [0, 0, 0], [0.5, 0.5, 0]]), abs=1e-12)


@pytest.mark.parametrize("cover", [None, 0.7])
def test_matches_independent_brute_force(cover):
    rng = np.random.default_rng(3)
    V = rng.normal(size=(120, 3)) * 4
    F = rng.integers(0, 120, size=(90, 3))
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    P = np.concatenate([rng.normal(size=(300, 3)) * 5, rng.normal(size=(30, 3)) * 40])  # incl. far points
    mesh = TriangleMesh(V, F, cover_radius_m=cover)
    for k in (1, 8):                          # k = 1 forces the fallback paths
        d = mesh.distance(P, k=k).distance_m
        assert np.abs(np.abs(d) - brute_unsigned(P, V, F)).max() < 1e-9


def test_closed_box_known_offsets():
    V, F = box_mesh()
    rng = np.random.default_rng(7)
    P, d_true = box_points(rng, 20000)
    d = c2m(P, V, F).distance_m
    assert np.abs(d - d_true).max() < 1e-9
    for got, want in zip(figures(d), figures(d_true)):
        assert abs(got - want) < 1e-5          # 0.01 mm
    assert abs(d.mean() - 0.003) < 0.0002 and abs(d.std() - 0.005) < 0.0002


def test_open_wavy_surface_known_offsets():
    V, F = wavy_mesh()
    rng = np.random.default_rng(11)
    P, d_true, _ = sample_displaced(V, F, 30000, rng)
    d = c2m(P, V, F).distance_m
    assert np.abs(d - d_true).max() < 1e-9
    for got, want in zip(figures(d), figures(d_true)):
        assert abs(got - want) < 1e-5


def test_utm_sized_coordinates_give_the_origin_answer():
    V, F = box_mesh()
    rng = np.random.default_rng(5)
    P, d_true = box_points(rng, 5000)
    at_origin = c2m(P, V, F).distance_m
    shifted = c2m(P + UTM, V + UTM, F)
    assert np.abs(shifted.distance_m - at_origin).max() < 1e-8
    assert np.abs(shifted.distance_m - d_true).max() < 1e-8
    assert np.abs(shifted.closest_point - UTM - c2m(P, V, F).closest_point).max() < 1e-8
    # the trap it avoids: the same inputs rounded to float32 lose millimetres
    p32 = (P + UTM).astype(np.float32).astype(np.float64)
    assert np.abs(c2m(p32, V + UTM, F).distance_m - d_true).max() > 1e-3


def box_sdf(P, size=(20.0, 10.0, 8.0)):
    h = np.array(size) / 2
    q = np.abs(P - h) - h
    out = np.linalg.norm(np.maximum(q, 0), axis=1)
    return np.where(np.all(q <= 0, axis=1), np.max(q, axis=1), out)


@pytest.mark.parametrize("sign", ["pseudo", "triangle"])
def test_sign_and_distance_equal_the_box_sdf_near_edges_and_corners(sign):
    V, F = box_mesh()
    rng = np.random.default_rng(9)
    corners = np.array([[x, y, z] for x in (0, 20) for y in (0, 10) for z in (0, 8)], float)
    P = np.concatenate([rng.uniform([-1, -1, -1], [21, 11, 9], (20000, 3)),
                        corners[rng.integers(0, 8, 5000)] + rng.normal(0, 0.3, (5000, 3))])
    d = c2m(P, V, F, sign=sign).distance_m
    assert np.abs(d - box_sdf(P)).max() < 1e-9


def test_pseudo_normal_sign_at_a_sharp_apex():
    """A needle-sharp pyramid: near its apex the closest point is the apex vertex, where a single
    face normal can point away from the point; the pseudo-normal sign must match inside/outside."""
    V = np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0], [0, 0, 3.0]])
    F = np.array([[0, 1, 4], [1, 2, 4], [2, 3, 4], [3, 0, 4], [0, 2, 1], [0, 3, 2]])
    n = face_normals(V, F)
    assert np.all(np.einsum("ij,ij->i", n, V[F].mean(1) - [0, 0, 0.75]) > 0)   # outward CCW
    rng = np.random.default_rng(2)
    P = V[4] + rng.normal(0, 0.2, (4000, 3))
    inside = np.all(np.einsum("ij,nj->ni", n, P) - np.einsum("ij,ij->i", n, V[F[:, 0]]) < 0, axis=1)
    d = c2m(P, V, F, sign="pseudo").distance_m
    ok = np.abs(d) > 1e-9
    assert np.all((d[ok] < 0) == inside[ok])
    # CloudCompare's convention (the closest triangle's own normal) gets many of these wrong
    d_tri = c2m(P, V, F, sign="triangle").distance_m
    assert np.sum((d_tri < 0) != inside) > 100
    assert np.abs(np.abs(d[:300]) - brute_unsigned(P[:300], V, F)).max() < 1e-9


def test_bad_meshes_are_named_errors():
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    with pytest.raises(MeshError, match="out of range"):
        TriangleMesh(V, np.array([[0, 1, 3]]))
    with pytest.raises(MeshError, match="non-finite"):
        TriangleMesh(V * np.nan, np.array([[0, 1, 2]]))
    with pytest.raises(MeshError, match="non-zero area"):
        TriangleMesh(V, np.array([[0, 1, 1]]))
    with pytest.raises(MeshError, match=r"\(N, 3\)"):
        TriangleMesh(V, np.array([[0, 1, 2]])).distance(np.zeros((4, 2)))


def test_max_distance_stops_early_only_for_far_points():
    V, F = box_mesh()
    rng = np.random.default_rng(17)
    P = rng.uniform([-30, -30, -30], [50, 40, 40], (3000, 3))
    mesh = TriangleMesh(V, F)
    full = mesh.distance(P)
    capped = mesh.distance(P, max_distance_m=2.0)
    near = np.abs(full.distance_m) <= 2.0
    assert np.all(full.exact) and np.all(capped.exact[near]) and not np.all(capped.exact)
    ex = capped.exact
    assert np.array_equal(capped.distance_m[ex], full.distance_m[ex])
    assert np.all(np.abs(capped.distance_m[~ex]) >= np.maximum(2.0, np.abs(full.distance_m[~ex])))  # upper bound
    assert np.abs(full.distance_m - box_sdf(P)).max() < 1e-9
