"""VCE on the paper-like field: Table 1's variance factors as truth, recovered from a wrong a-priori."""
import numpy as np

from mls_georef.calibrate.field import predict, simulate_problem
from mls_georef.calibrate.vce import estimate_variance_components


def test_vce_recovers_the_table1_groups_from_wrong_apriori(paper_field):
    sim = simulate_problem(paper_field, np.random.default_rng(21))
    start = {"laser_d": 4.0, "laser_a": 0.25, "tls_se": 2.0, "pose_xyz": 3.0, "pose_att": 0.5}
    v = estimate_variance_components(sim.problem, start)
    assert v.converged and v.iterations < 20
    checked = 0
    for g, ok in v.estimable.items():
        if not ok:
            continue
        r = v.redundancy[g]
        bound = 3 / np.sqrt(2 * r)
        # truth: the a-priori σ of the file are the truth, so σ̂/σ_truth = √factor
        assert abs(v.sigma_factor(g) - 1) < bound, (g, v.sigma_factor(g), bound)
        checked += 1
    assert {"laser_d", "laser_a", "tls_se", "pose_xyz", "pose_att"} <= {g for g, ok in v.estimable.items() if ok}
    assert checked >= 5
    # with the recovered factors the a-posteriori σ are again as predicted (VCE noise ~ 1/√(2r))
    s = v.result.sigma_calib(aposteriori=False)
    p = predict(paper_field).sigma
    assert np.all(np.abs(s / p - 1) < 3 / np.sqrt(2 * min(v.redundancy["pose_xyz"], v.redundancy["pose_att"])))


def test_tls_angle_groups_are_reported_not_separable(paper_field):
    """With one TLS station seeing the planes nearly face-on, ze/re barely move points off their
    plane: the Helmert matrix shows they cannot be told apart from se (research note lesson 2)."""
    sim = simulate_problem(paper_field, np.random.default_rng(22))
    v = estimate_variance_components(sim.problem)
    assert not v.estimable["tls_ze"]
    assert v.precision["tls_ze"] > 0.25 and v.precision["laser_d"] < 0.1
