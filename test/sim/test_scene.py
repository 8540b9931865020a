"""Scene geometry against closed forms: ray casting, signed distance, mesh."""
from __future__ import annotations

import math

import numpy as np
import pytest

from mls_sim.scene import Scene, SceneError, load_scene
from mls_sim.scenario import default_scenario_path


def _scene():
    return Scene.from_dict({
        "ground": {"z_m": 0.0},
        "buildings": [{"x_min_m": 0, "x_max_m": 10, "y_min_m": 5, "y_max_m": 12, "eaves_height_m": 8,
                       "ridge_height_m": 12, "ridge_axis": "x"}],
        "walls": [{"from_m": [20, -3], "to_m": [20, 3], "height_m": 3, "ridge_height_m": 4}],
        "poles": [{"x_m": 3, "y_m": 2, "radius_m": 0.1, "height_m": 4}],
        "targets": [{"centre_m": [5, 4.95, 1.5], "normal": [0, -2, 0], "rotation_deg": 30}],
    })


def test_kinds_and_round_trip():
    sc = _scene()
    kinds = [s.kind for s in sc.surfaces]
    assert kinds == ["ground", "facade", "facade", "gable", "gable", "roof", "roof", "gable", "pole", "target"]
    again = Scene.from_dict(sc.to_dict())
    assert [s.name for s in again.surfaces] == [s.name for s in sc.surfaces]
    assert sc.to_dict()["targets"][0]["normal"] == [0.0, -1.0, 0.0]
    sc2 = load_scene(default_scenario_path())
    assert len(sc2.surfaces) > 50


def test_raycast_planes_and_cylinder_closed_form():
    sc = _scene()
    rng = np.random.default_rng(1)
    # rays from (x, -2, 1.5) toward the facade y = 5 at angle th in the horizontal plane
    n = 500
    x0 = rng.uniform(0.5, 9.5, n)
    th = rng.uniform(-0.3, 0.3, n)
    o = np.stack([x0, np.full(n, -2.0), np.full(n, 1.5)], -1)
    d = np.stack([np.sin(th), np.cos(th), np.zeros(n)], -1)
    r, sid, nrm = sc.raycast(o, d, 30.0)
    hx = x0 + 7.0 * np.tan(th)
    on_wall = (hx > 0) & (hx < 10)
    expect = np.where(on_wall, 7.0 / np.cos(th), np.inf)
    # the pole (x=3, y=2, r=0.1) shadows some rays: closed-form distance to the circle
    px, py = o[:, 0] - 3.0, o[:, 1] - 2.0
    b = px * d[:, 0] + py * d[:, 1]
    disc = b * b - (px * px + py * py - 0.01)
    tp = np.where(disc > 0, -b - np.sqrt(np.maximum(disc, 0)), np.inf)
    expect = np.minimum(expect, tp)
    # and the target in front of the facade (0.6 x 0.9 m rotated 30 deg): compare only where it is missed
    tgt = sid == 9
    assert tgt.sum() > 0
    np.testing.assert_allclose(r[~tgt], expect[~tgt], rtol=0, atol=1e-12)
    assert np.allclose(r[tgt], 6.95 / np.cos(th[tgt]))
    assert set(np.unique(sid[~tgt & np.isfinite(r)])) <= {1, 8}
    assert np.all(np.einsum("ij,ij->i", nrm[np.isfinite(r)], d[np.isfinite(r)]) < 0)   # facing the origin
    # down: the ground at z = 0, range = height
    r, sid, nrm = sc.raycast(np.array([[30.0, 0.0, 1.7]]), np.array([[0.0, 0.0, -1.0]]), 30.0)
    assert r[0] == pytest.approx(1.7, abs=1e-15) and sid[0] == 0 and np.allclose(nrm[0], [0, 0, 1])
    # beyond max range: no hit
    r, sid, _ = sc.raycast(np.array([[5.0, -30.0, 3.0]]), np.array([[0.0, 1.0, 0.0]]), 30.0)
    assert np.isinf(r[0]) and sid[0] == -1


def test_compiled_and_numpy_ray_casts_agree():
    sc = load_scene(default_scenario_path())
    rng = np.random.default_rng(5)
    o = rng.uniform([-5, -4, 0.3], [50, 4, 3], (20000, 3))
    d = rng.standard_normal((20000, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    a = sc.raycast(o, d, 30.0)
    b = sc.raycast(o, d, 30.0, engine="numpy")
    assert np.array_equal(a[1], b[1])
    fin = np.isfinite(a[0])
    assert np.array_equal(fin, np.isfinite(b[0])) and np.abs(a[0][fin] - b[0][fin]).max() < 1e-12
    assert np.abs(a[2] - b[2]).max() < 1e-12
    assert 0.3 < fin.mean() < 0.95


def test_signed_distance_is_exact():
    sc = _scene()
    p = np.array([[5.0, 3.0, 5.0],      # 2 m in front of the north building's south facade
                  [3.0, 2.3, 2.0],      # 0.2 m outside the pole
                  [3.0, 2.05, 1.0],     # inside the pole
                  [5.0, 8.0, 0.5],      # inside the building: nearest is the ground (0.5)
                  [25.0, 0.0, 0.2]])
    d, sid = sc.distance(p)
    assert d[0] == pytest.approx(2.0) and sc.surfaces[sid[0]].kind == "facade"
    assert d[1] == pytest.approx(0.2) and sid[1] == 8
    assert d[2] == pytest.approx(-0.05) and sid[2] == 8
    assert abs(d[3]) == pytest.approx(0.5)
    assert d[4] == pytest.approx(0.2) and sid[4] == 0
    # beside a wall's edge: Euclidean distance to the edge
    d, sid = sc.distance(np.array([[21.0, 4.0, 1.0]]))
    assert sid[0] == 0 or d[0] == pytest.approx(math.hypot(1.0, 1.0))


def test_mesh_winding_area_and_sagitta():
    sc = _scene()
    V, F, I = sc.to_mesh()
    assert V.dtype == np.float64 and F.dtype == np.int64 and len(I) == len(F)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    area = 0.5 * np.linalg.norm(n, axis=1)
    nh = n / (2 * area[:, None])
    cent = V[F].mean(1)
    # ground up; building faces point away from the building centre; pole faces away from its axis
    assert np.all(nh[I == 0, 2] > 0.999)
    bsel = (I >= 1) & (I <= 6)
    assert np.all(np.einsum("ij,ij->i", nh[bsel], cent[bsel] - [5.0, 8.5, 5.0]) > 0)
    psel = I == 8
    out = cent[psel] - [3.0, 2.0, 0.0]
    out[np.abs(nh[psel, 2]) > 0.5] = nh[psel][np.abs(nh[psel, 2]) > 0.5]
    out[:, 2] = np.where(np.abs(nh[psel, 2]) > 0.5, out[:, 2], 0.0)
    assert np.all(np.einsum("ij,ij->i", nh[psel], out) > 0)
    # the target's area is 0.6 x 0.9 and its normal the given one
    assert area[I == 9].sum() == pytest.approx(0.54)
    assert np.allclose(nh[I == 9], [0, -1, 0])
    # a pentagon gable: rectangle 6 x 3 plus a triangle 6 x 1 / 2
    assert area[I == 7].sum() == pytest.approx(18 + 3)
    # cylinder chords: sagitta <= 1 mm
    k = np.count_nonzero((I == 8) & (np.abs(nh[:, 2]) < 0.5)) // 2
    assert 0.1 * (1 - math.cos(math.pi / k)) <= 1e-3


def test_bad_scene_names_the_key():
    with pytest.raises(SceneError, match=r"buildings\[0\]"):
        Scene.from_dict({"buildings": [{"x_min_m": 1, "x_max_m": 0, "y_min_m": 0, "y_max_m": 1, "eaves_height_m": 3}]})
    with pytest.raises(SceneError, match=r"targets\[0\].normal"):
        Scene.from_dict({"targets": [{"centre_m": [0, 0, 1], "normal": [0, 0, 0]}]})
    with pytest.raises(SceneError, match="wrong unit"):
        Scene.from_dict({"poles": [{"x_m": 0, "y_m": 0, "radius_mm": 50, "height_m": 2}]})
