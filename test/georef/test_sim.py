"""On the simulator's bags (mls_sim): the true trajectory (/truth/odometry) and the true calibration
reproduce the true surfaces up to the scanner's noise, and the propagated sigma is consistent with
the true 3-D errors (/truth/points) for a trajectory whose errors follow its stated covariance."""
import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

pytest.importorskip("mls_sim.simulate")

from mls import contract  # noqa: E402
from mls.bags import open_bag  # noqa: E402
from mls.earth import MapOrigin  # noqa: E402
from mls.messages import stamp_ns  # noqa: E402
from mls.trajectory import Trajectory  # noqa: E402
from mls_georef.calibration import parse_calibration  # noqa: E402
from mls_georef.offline import (georeference_bag, scene_distance_summary, scene_from_bag,  # noqa: E402
                                truth_summary, truth_trajectory_from_bag)
from mls_georef.params import georef_params  # noqa: E402


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    from mls_sim.scenario import load_scenario
    from mls_sim.simulate import simulate

    doc = load_scenario().data
    doc["walk"]["legs"] = [{"kind": "stand", "duration_s": 1.0}, {"kind": "straight", "length_m": 4.0},
                           {"kind": "arc", "length_m": 4.0, "turn_deg": 15.0}]
    doc["duration_s"] = 8.0
    out = tmp_path_factory.mktemp("sim") / "bag"
    simulate(doc, out, seed=7, truth_points=True, progress=False)
    bag = open_bag(out)
    cd = bag.custom_data
    origin = MapOrigin(**yaml.safe_load(cd[contract.META_MAP_ORIGIN]))
    truth = truth_trajectory_from_bag(bag, origin)
    # the same as reading /truth/odometry by hand
    m0 = next(iter(bag.messages(topics=[contract.TRUTH_ODOMETRY.name])))[2]
    assert truth.t_ns[0] == stamp_ns(m0) and truth.pos_map[0, 0] == m0.pose.pose.position.x
    bag.close()
    return {"path": out, "custom": cd, "truth": truth, "origin": origin,
            "cal": parse_calibration(cd[contract.META_TRUTH_CALIBRATION], "mls.truth_calibration"),
            "scenario": yaml.safe_load(cd[contract.META_SCENARIO])}


def _sigma_d(d, hok):
    return hok["range_noise_m"] + hok["range_noise_slope_mm_per_m"] * 1e-3 * np.maximum(d - hok["range_noise_knee_m"], 0)


def test_true_trajectory_normal_distances_match_scanner_noise(sim_bag):
    """Normal distances to the true surfaces = σ_d·|cos i| within 5 %, and the 3-D error against
    the true hit point lies along the beam (its perpendicular part RMS < 0.1 mm): equation,
    conventions and per-step timing are exact. (Measured: a 0.1 ms timing error makes the
    perpendicular RMS 0.16 mm, 1 ms 1.5 mm; a 0.05° boresight slip biases the facades by 0.8 σ.)"""
    from mls_georef.georef import georeference_body
    from mls_sim.scene import scene_from_yaml

    params = georef_params({"edge_filter": {"enabled": False}})
    cal = sim_bag["cal"]
    cloud = georeference_bag(sim_bag["path"], sim_bag["truth"], cal, params, progress=False)
    # the error is the range noise along the beam: laser origin p + RΔ, beam towards the point
    o = georeference_body(cloud.t_ns, np.tile(cal.lever_arm_m, (len(cloud), 1)), sim_bag["truth"])
    u = cloud.xyz - o
    u /= np.linalg.norm(u, axis=1)[:, None]
    e = cloud.extra["truth_error"]
    along = np.einsum("ij,ij->i", e, u)
    perp = e - along[:, None] * u
    assert np.sqrt(np.mean(np.sum(perp**2, axis=1))) < 1e-4
    np.testing.assert_allclose(along, cloud.range_m - cloud.extra["truth_range"], atol=2e-4)
    scene = scene_from_yaml(sim_bag["custom"][contract.META_SCENE])
    cloud = cloud.subset(np.arange(len(cloud)) % 3 == 0)   # every third point keeps the test fast
    dist, sid = scene.distance(cloud.xyz)
    inc = cloud.extra["truth_incidence"]
    c = np.abs(np.cos(inc))
    m = (sid == cloud.extra["truth_surface_id"]) & (c > 0.2)
    assert m.sum() > 0.9 * len(cloud) > 40_000
    z = dist[m] / (_sigma_d(cloud.range_m[m].astype(float), sim_bag["scenario"]["hokuyo"]) * c[m])
    assert np.sqrt(np.mean(z**2)) == pytest.approx(1.0, abs=0.05)
    # per range bin, and per surface: no bias beyond the noise
    for lo, hi in ((0, 2), (2, 5), (5, 10), (10, 30)):
        b = (cloud.range_m[m] >= lo) & (cloud.range_m[m] < hi)
        if b.sum() > 2000:
            assert np.sqrt(np.mean(z[b] ** 2)) == pytest.approx(1.0, abs=0.05), (lo, hi)
    for s in np.unique(sid[m]):
        b = sid[m] == s
        if b.sum() > 2000:
            assert abs(np.mean(z[b])) < 0.1, s
    print("RMS normal distance / (σ_d |cos i|):", np.sqrt(np.mean(z**2)))


def _gauss_markov(rng, n, sigma, corr):
    x = np.empty((n, 3))
    x[0] = sigma * rng.standard_normal(3)
    w = sigma * np.sqrt(1 - corr**2)
    for i in range(1, n):
        x[i] = corr * x[i - 1] + w * rng.standard_normal(3)
    return x


def test_sigma_consistent_with_true_errors(sim_bag):
    """A trajectory whose errors are drawn from its own stated covariance (time-correlated, 0.1 s),
    the true calibration: RMS of the true 3-D errors / RMS sigma within [0.8, 1.25], overall and
    per range bin."""
    truth = sim_bag["truth"]
    grid = truth.t_ns[::2]  # 100 Hz
    rng = np.random.default_rng(11)
    n = len(grid)
    sp = np.array([0.010, 0.010, 0.020])
    sa = np.radians(np.array([0.05, 0.05, 0.15]))
    corr = np.exp(-0.01 / 0.1)
    dp = _gauss_markov(rng, n, 1.0, corr) * sp
    dth = _gauss_markov(rng, n, 1.0, corr) * sa
    att = Rotation.from_rotvec(dth) * truth.att_bn[::2]          # δθ in the n-frame (Trajectory convention)
    est = Trajectory(grid, truth.origin, truth.pos_map[::2] + dp, att, np.tile(np.diag(sp**2), (n, 1, 1)),
                     np.tile(np.diag(sa**2), (n, 1, 1)), None, "perturbed")
    params = georef_params({"edge_filter": {"enabled": False}, "noise": {"include_calibration": False}})
    cloud = georeference_bag(sim_bag["path"], est, sim_bag["cal"], params, progress=False)
    cons = truth_summary(cloud)["sigma_consistency"]
    print(cons)
    assert 0.8 <= cons["ratio"] <= 1.25
    assert len(cons["bins"]) >= 3
    for b in cons["bins"]:
        assert 0.8 <= b["ratio"] <= 1.25, b


def test_scene_distance_summary(sim_bag):
    bag = open_bag(sim_bag["path"])
    scene = scene_from_bag(bag)
    bag.close()
    cloud = georeference_bag(sim_bag["path"], sim_bag["truth"], sim_bag["cal"], progress=False)
    summ = scene_distance_summary(cloud, scene, max_points=60_000)
    assert summ["points"] == 60_000 and summ["evaluated_of"] == len(cloud)
    # true trajectory: only the range noise (5 mm along the beam, projected on the normals)
    assert summ["rms_m"] < 0.005 and abs(summ["mean_m"]) < 3e-4
    assert "ground" in summ["by_kind"] and summ["by_kind"]["ground"]["rms_m"] < 0.005
