"""Reference clouds (local plane fit, two-pass nearest-point), scene references and control points."""
import math

import numpy as np
import pytest

from eval_synth import box_mesh
from mls_georef.evaluate.control import ControlPoints, control_residuals, read_control
from mls_georef.evaluate.evaluate import evaluate_cloud
from mls_georef.evaluate.io import EvalInputError
from mls_georef.evaluate.reference import CloudReference, MeshReference

UTM = np.array([364000.0, 5621000.0, 100.0])


def tilted_plane(rng, n, sigma, size=20.0):
    """Points near the plane z = 0.1 x + 0.05 y (unit normal n), with N(0, sigma) along n."""
    xy = rng.uniform(0, size, (n, 2))
    z = 0.1 * xy[:, 0] + 0.05 * xy[:, 1]
    nrm = np.array([-0.1, -0.05, 1.0]) / math.sqrt(1 + 0.01 + 0.0025)
    e = rng.normal(0, sigma, n) if sigma else np.zeros(n)
    return np.column_stack([xy, z]) + e[:, None] * nrm, e, nrm


def test_plane_fit_reference_recovers_a_known_offset():
    rng = np.random.default_rng(1)
    ref, _, nrm = tilted_plane(rng, 200_000, 0.002)                  # dense "TLS" reference
    pts, _, _ = tilted_plane(rng, 20_000, 0.0)
    pts = pts[(pts[:, :2] > 1).all(1) & (pts[:, :2] < 19).all(1)]
    pts = pts + 0.004 * nrm
    r = CloudReference(ref, method="plane", k=24, radius_m=0.5).signed_distance(pts)
    assert np.isfinite(r.distance_m).all()
    assert np.mean(r.distance_m) == pytest.approx(0.004, abs=1e-4)   # normals face up: sign +
    assert np.std(r.distance_m) < 0.001                              # the fit averages the 2 mm noise


def test_two_pass_precision_matches_the_per_pass_sigma():
    rng = np.random.default_rng(2)
    sigma = 0.005
    a, _, _ = tilted_plane(rng, 40_000, sigma)
    b, _, _ = tilted_plane(rng, 40_000, sigma)
    res = evaluate_cloud(a, CloudReference(b, method="nearest", k=12, radius_m=0.5), two_pass=True, clip=0.05)
    tp = res.report["two_pass"]
    assert tp["precision_m"] == pytest.approx(sigma, rel=0.05)
    assert "equal quality" in tp["assumption"]
    j = res.extra["reference_index"]
    ok = j >= 0
    assert ok.mean() > 0.99 and np.all(np.linalg.norm(a[ok] - b[j[ok]], axis=1) < 0.5)
    # a second pass 1 cm higher shows as the mean difference (A below B along the up normal: negative)
    res2 = evaluate_cloud(a, CloudReference(b + [0, 0, 0.01], method="nearest"), two_pass=True)
    assert res2.report["two_pass"]["mean_difference_m"] == pytest.approx(-0.01 / math.sqrt(1.0125), abs=5e-4)


def test_reference_cloud_without_overlap_is_counted_not_guessed():
    rng = np.random.default_rng(3)
    ref, _, _ = tilted_plane(rng, 20_000, 0.001, size=10.0)
    pts = np.array([[5.0, 5.0, 0.75], [50.0, 50.0, 0.0]])
    res = evaluate_cloud(pts, CloudReference(ref), clip=0.1)
    assert res.report["count"] == 1 and res.report["no_reference_count"] == 1
    with pytest.raises(EvalInputError):
        evaluate_cloud(pts, MeshReference(*box_mesh()), two_pass=True)
    far = evaluate_cloud(np.array([[10.0, 5, 8.01], [10, 5, 30]]), MeshReference(*box_mesh(), max_distance_m=1.0))
    assert far.report["count"] == 1 and far.report["no_reference_count"] == 1
    assert far.report["mean_m"] == pytest.approx(0.01)


def test_control_point_residuals_on_known_offsets(tmp_path):
    rng = np.random.default_rng(4)
    ground = np.column_stack([rng.uniform(0, 10, 50_000), rng.uniform(0, 10, 50_000), rng.normal(0, 0.003, 50_000)])
    wall = np.column_stack([np.full(20_000, 12.0) + rng.normal(0, 0.003, 20_000), rng.uniform(0, 10, 20_000),
                            rng.uniform(0, 3, 20_000)])
    cloud = np.concatenate([ground, wall]) + UTM
    csv = tmp_path / "cp.csv"
    csv.write_text("# surveyed\nname,x,y,z,sigma_xy,sigma_z\n"
                   f"G1,{UTM[0] + 2},{UTM[1] + 3},{UTM[2] - 0.01},0.01,0.005\n"
                   f"G2,{UTM[0] + 7},{UTM[1] + 7},{UTM[2] + 0.05},0.01,0.005\n"
                   f"W1,{UTM[0] + 12.01},{UTM[1] + 5},{UTM[2] + 1.5},0.004,0.01\n"
                   f"FAR,{UTM[0] + 50},{UTM[1] + 50},{UTM[2]},0.01,0.01\n")
    cps = read_control(csv)
    out = control_residuals(cloud, cps, radius_m=0.2)
    g, g2, w, far = out["points"]
    assert g["normal_residual_m"] == pytest.approx(0.01, abs=1e-3)          # cloud 1 cm above the check point
    assert g["control_sigma_normal_m"] == pytest.approx(0.005, abs=1e-4) and g["ok"] is True
    assert g2["normal_residual_m"] == pytest.approx(-0.05, abs=1e-3) and g2["ok"] is False   # 10 sigma
    assert abs(w["normal_residual_m"]) == pytest.approx(0.01, abs=1e-3)     # 1 cm off the wall
    assert w["control_sigma_normal_m"] == pytest.approx(0.004, abs=1e-4) and w["ok"] is True
    assert far["status"] == "no data"
    assert out["summary"]["used"] == 3 and out["summary"]["beyond_3sigma"] == 1
    assert out["summary"]["rms_m"] == pytest.approx(math.sqrt((0.01**2 + 0.05**2 + 0.01**2) / 3), abs=1e-3)
    bad = tmp_path / "bad.csv"
    bad.write_text("name,east,north\nA,1,2\n")
    with pytest.raises(EvalInputError, match="lacks column"):
        read_control(bad)
    assert isinstance(cps, ControlPoints)


def test_scene_reference_agrees_with_the_scene_distance():
    try:
        import mls_sim.scene as scene_mod
    except Exception as exc:       # the simulator is developed alongside; its own tests cover it
        pytest.skip(f"mls_sim.scene does not import ({type(exc).__name__}: {exc})")
    scene = scene_mod.Scene.from_dict({
        "ground": {"z_m": 0.0, "x_min_m": -20, "x_max_m": 40, "y_min_m": -20, "y_max_m": 30},
        "buildings": [{"name": "b", "x_min_m": 0, "x_max_m": 20, "y_min_m": 0, "y_max_m": 10,
                       "eaves_height_m": 6, "ridge_height_m": 9, "ridge_axis": "x"}]})
    V, F, sid = scene.to_mesh()
    ref = MeshReference(V, F, np.asarray(scene.kinds())[sid])
    rng = np.random.default_rng(5)
    # points 0.3 m inside each face's extent, displaced along the outward normal (never near a junction)
    P = np.concatenate([np.column_stack([rng.uniform(1, 19, 2000), np.full(2000, 0.0), rng.uniform(1, 5, 2000)]),
                        np.column_stack([rng.uniform(-15, -2, 2000), rng.uniform(-15, 25, 2000), np.zeros(2000)])])
    d_true = rng.normal(0.003, 0.005, len(P))
    P[:2000, 1] -= d_true[:2000]
    P[2000:, 2] += d_true[2000:]
    res = evaluate_cloud(P, ref, clip=0.05)
    want, _ = scene.distance(P)
    assert np.abs(res.distance_m - want).max() < 1e-6
    assert np.abs(res.distance_m - d_true).max() < 1e-6
    kinds = res.report["surface_kinds"]
    assert kinds["facade"]["all"]["count"] == 2000 and kinds["ground"]["all"]["count"] == 2000


def test_scene_from_a_simulated_bag_metadata(tmp_path):
    try:
        from mls_sim.scene import Scene
    except Exception as exc:
        pytest.skip(f"mls_sim.scene does not import ({type(exc).__name__}: {exc})")
    from mls.bags import BagWriter
    from mls_georef.evaluate.reference import load_reference
    scene = Scene.from_dict({"ground": {"z_m": 0.5}})
    with BagWriter(tmp_path / "bag", custom_data={"mls.scene": scene.to_yaml()}) as w:
        w.add_topic("/points", "sensor_msgs/msg/PointCloud2")
    ref = load_reference(tmp_path / "bag", kind="scene")
    d = ref.signed_distance(np.array([[1.0, 2.0, 0.75], [3.0, -4.0, 0.25]])).distance_m
    assert d == pytest.approx([0.25, -0.25], abs=1e-12)
    with BagWriter(tmp_path / "plain") as w:
        w.add_topic("/points", "sensor_msgs/msg/PointCloud2")
    with pytest.raises(EvalInputError, match="no mls.scene"):
        load_reference(tmp_path / "plain", kind="scene")


def test_huge_and_tiny_triangles_are_sampled_within_budget():
    from eval_reference_impl import brute_unsigned
    from mls_georef.evaluate.c2m import SAMPLE_BUDGET, TriangleMesh
    rng = np.random.default_rng(8)
    ground_v = np.array([[-500.0, -500, 0], [500, -500, 0], [500, 500, 0], [-500, 500, 0]])
    small_v = rng.uniform(-5, 5, (300, 3)) + [0, 0, 1]
    V = np.concatenate([ground_v, small_v])
    F = np.concatenate([[[0, 1, 2], [0, 2, 3]], 4 + rng.integers(0, 300, (200, 3))])
    F = F[(F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])]
    m = TriangleMesh(V, F)
    assert len(m.samples) <= max(4 * len(F), SAMPLE_BUDGET) + 2 * len(F) and m.cover_radius < 10.0
    P = np.concatenate([rng.uniform(-400, 400, (200, 3)) * [1, 1, 0.01], rng.uniform(-6, 6, (200, 3))])
    assert np.abs(np.abs(m.distance(P).distance_m) - brute_unsigned(P, V, F)).max() < 1e-9
