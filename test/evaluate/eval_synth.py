"""Known-truth test data for the evaluation tests (the evaluation note's §3.2 generator pattern):
meshes with outward counter-clockwise winding and clouds displaced along the face normals by a
known signed distance, so the true distance of every point is known exactly."""
from __future__ import annotations

import numpy as np


def grid_faces(nu: int, nv: int, base: int = 0) -> np.ndarray:
    """Two CCW triangles per cell of an nu x nv vertex grid indexed base + j*nu + i (i along u)."""
    i, j = np.meshgrid(np.arange(nu - 1), np.arange(nv - 1), indexing="xy")
    v0 = (base + j * nu + i).ravel()
    v1, v2, v3 = v0 + 1, v0 + nu, v0 + nu + 1
    return np.concatenate([np.column_stack([v0, v1, v3]), np.column_stack([v0, v3, v2])])


def box_mesh(size=(20.0, 10.0, 8.0), n=(21, 11, 9)):
    """Closed box [0,sx]x[0,sy]x[0,sz] of grid-subdivided faces, outward CCW, vertices merged."""
    sx, sy, sz = size
    nx, ny, nz = n
    xs, ys, zs = np.linspace(0, sx, nx), np.linspace(0, sy, ny), np.linspace(0, sz, nz)
    faces, verts = [], []

    def add(P):                       # P: (nv, nu, 3) grid; CCW w.r.t. the u x v normal
        base = sum(len(v) for v in verts)
        verts.append(P.reshape(-1, 3))
        faces.append(grid_faces(P.shape[1], P.shape[0], base))

    U, V = np.meshgrid(xs, ys, indexing="xy")
    add(np.stack([U, V, np.full_like(U, sz)], -1))            # roof: u=x, v=y -> +z
    add(np.stack([U, V, np.zeros_like(U)], -1)[:, ::-1])      # floor: u=-x -> normal -z
    U, W = np.meshgrid(xs, zs, indexing="xy")
    add(np.stack([U, np.zeros_like(U), W], -1))               # south y=0: u=x, v=z -> x cross z = -y
    add(np.stack([U, np.full_like(U, sy), W], -1)[:, ::-1])   # north: u=-x -> +y
    Vv, W = np.meshgrid(ys, zs, indexing="xy")
    add(np.stack([np.full_like(Vv, sx), Vv, W], -1))          # east x=sx: u=y, v=z -> +x
    add(np.stack([np.zeros_like(Vv), Vv, W], -1)[:, ::-1])    # west: u=-y -> -x
    V = np.concatenate(verts)
    F = np.concatenate(faces)
    uniq, inv = np.unique(np.round(V, 9), axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)[F]


def wavy_mesh(n: int = 61, size: float = 30.0):
    """Open terrain-like surface z = f(x, y) on [0, size]^2, CCW seen from above (normal up)."""
    g = np.linspace(0.0, size, n)
    X, Y = np.meshgrid(g, g, indexing="xy")
    Z = 1.5 * np.sin(X / 3.0) * np.cos(Y / 4.0) + 0.3 * np.sin(X / 1.3 + Y / 1.7)
    return np.column_stack([X.ravel(), Y.ravel(), Z.ravel()]), grid_faces(n, n)


def face_normals(V, F):
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def sample_displaced(V, F, n_points: int, rng, offset_m=0.003, noise_m=0.005, margin=0.1, face_mask=None):
    """Points on random triangles (barycentric margin from the edges), displaced along the face
    normal by d_true = offset + N(0, noise). Returns (points, d_true, triangle)."""
    cand = np.arange(len(F)) if face_mask is None else np.nonzero(face_mask)[0]
    tri = rng.choice(cand, n_points)
    b = rng.dirichlet((1, 1, 1), n_points) * (1 - 3 * margin) + margin
    P = np.einsum("nk,nkj->nj", b, V[F[tri]])
    d = offset_m + rng.normal(0.0, noise_m, n_points)
    return P + d[:, None] * face_normals(V, F)[tri], d, tri
