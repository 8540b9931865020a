"""Benchmark: signed C2M of 1,000,000 points against a ~100,000-triangle mesh (the evaluation note's
large case: a 100 m x 100 m sinusoidal surface, 224 x 224 vertices = 99,458 triangles, points
displaced vertically by +3 mm + N(0, 5 mm)). Prints seconds, the ratio to CloudCompare's measured
2.7 s wall (shared/research/evaluation.md §3.6), and runs CloudCompare's CLI when it is installed.

    .venv/bin/python bench/bench_c2m.py [--points 1000000] [--grid 224] [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from mls_georef.evaluate.c2m import TriangleMesh  # noqa: E402

CC_WALL_S = 2.7
OPEN3D_S = 1.8


def surface(x, y):
    return 2.0 * np.sin(x / 7.0) * np.cos(y / 11.0) + 0.5 * np.sin(x / 2.3 + y / 3.1)


def make_case(n_grid: int, n_points: int, seed: int = 0):
    g = np.linspace(0.0, 100.0, n_grid)
    X, Y = np.meshgrid(g, g, indexing="xy")
    V = np.column_stack([X.ravel(), Y.ravel(), surface(X, Y).ravel()])
    i = np.arange(n_grid - 1)
    I, J = np.meshgrid(i, i, indexing="xy")
    v0 = (J * n_grid + I).ravel()
    v1, v2, v3 = v0 + 1, v0 + n_grid, v0 + n_grid + 1
    F = np.concatenate([np.column_stack([v0, v1, v3]), np.column_stack([v0, v3, v2])])   # CCW seen from +z
    rng = np.random.default_rng(seed)
    x, y = rng.uniform(0.5, 99.5, n_points), rng.uniform(0.5, 99.5, n_points)
    # the point on the *mesh* (piecewise linear) below (x, y), then displaced vertically
    z_mesh = _mesh_height(V, n_grid, x, y)
    P = np.column_stack([x, y, z_mesh + 0.003 + rng.normal(0.0, 0.005, n_points)])
    return V, F, P


def _mesh_height(V, n, x, y):
    h = 100.0 / (n - 1)
    i = np.minimum((x / h).astype(int), n - 2)
    j = np.minimum((y / h).astype(int), n - 2)
    u, w = x / h - i, y / h - j
    z = V[:, 2].reshape(n, n)
    z00, z10, z01, z11 = z[j, i], z[j, i + 1], z[j + 1, i], z[j + 1, i + 1]
    upper = w > u                     # triangle (v0, v3, v2)
    return np.where(upper, z00 + u * (z11 - z01) + w * (z01 - z00), z00 + u * (z10 - z00) + w * (z11 - z10))


def write_ply(path: Path, xyz: np.ndarray, faces: np.ndarray | None = None) -> None:
    head = ["ply", "format binary_little_endian 1.0", f"element vertex {len(xyz)}",
            "property double x", "property double y", "property double z"]
    if faces is not None:
        head += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
    head.append("end_header")
    with open(path, "wb") as fh:
        fh.write(("\n".join(head) + "\n").encode())
        fh.write(np.ascontiguousarray(xyz, "<f8").tobytes())
        if faces is not None:
            rec = np.zeros(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
            rec["n"], rec["v"] = 3, faces
            fh.write(rec.tobytes())


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--points", type=int, default=1_000_000)
    ap.add_argument("--grid", type=int, default=224)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--k", type=int, default=None, help="first-pass candidates (default: the mesh's auto value)")
    a = ap.parse_args()
    V, F, P = make_case(a.grid, a.points)
    print(f"case: {len(P):,} points, {len(F):,} triangles, {os.cpu_count()} CPU, "
          f"load average {os.getloadavg()[0]:.1f} (figures are only comparable on an idle machine)")
    best = np.inf
    for _ in range(a.repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        mesh = TriangleMesh(V, F)
        t1 = time.perf_counter()
        r = mesh.distance(P, k=a.k)
        t2, c2 = time.perf_counter(), time.process_time()
        best = min(best, t2 - t0)
        print(f"  build {t1 - t0:.2f} s + query {t2 - t1:.2f} s = {t2 - t0:.2f} s wall, {c2 - c0:.2f} s CPU "
              f"(k = {a.k or mesh.k_auto})")
    d = r.distance_m
    print(f"mls C2M: {best:.2f} s (best of {a.repeat}); ratio to CloudCompare 2.7 s wall: {best / CC_WALL_S:.2f}; "
          f"to Open3D 1.8 s: {best / OPEN3D_S:.2f}; target <= 3 s: {'PASS' if best <= 3.0 else 'FAIL'}")
    print(f"  mean {d.mean() * 1e3:.3f} / median {np.median(d) * 1e3:.3f} / std {d.std() * 1e3:.3f} / "
          f"RMS {np.sqrt(np.mean(d * d)) * 1e3:.3f} mm")
    cc = shutil.which("CloudCompare")
    if cc is None:
        print("CloudCompare: not installed (Debian package cloudcompare); skipped")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        write_ply(tmp / "cloud.ply", P)
        write_ply(tmp / "mesh.ply", V, F)
        cmd = [cc, "-SILENT", "-NO_TIMESTAMP", "-AUTO_SAVE", "OFF", "-C_EXPORT_FMT", "PLY", "-PLY_EXPORT_FMT",
               "BINARY_LE", "-O", str(tmp / "cloud.ply"), "-O", str(tmp / "mesh.ply"), "-C2M_DIST",
               "-SAVE_CLOUDS", "FILE", str(tmp / "cc.ply")]
        t0 = time.perf_counter()
        subprocess.run(cmd, env={**os.environ, "QT_QPA_PLATFORM": "offscreen"}, check=True,
                       stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        tcc = time.perf_counter() - t0
        from mls_georef.evaluate.io import read_cloud
        cloud = read_cloud(tmp / "cc.ply")
        dcc = cloud.fields["scalar_C2M_signed_distances"].astype(float)
        print(f"CloudCompare here: {tcc:.2f} s wall (incl. PLY I/O); mls/CC = {best / tcc:.2f}; "
              f"max |d_mls - d_cc| = {np.abs(d - dcc).max() * 1e3:.4f} mm")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
