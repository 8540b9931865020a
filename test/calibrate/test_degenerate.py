"""Degenerate designs give a named error that says which parameters and why."""
import numpy as np
import pytest

from mls_georef.calibrate.field import parse_field, simulate_problem
from mls_georef.calibrate.ghm import DegenerateGeometryError, adjust


def _doc(planes, stations):
    return {"field": {
        "name": "t", "planes": planes, "stations": stations,
        "mounting": {"lever_arm_m": [0.1, 0.0, 0.2], "boresight_deg": [90.0, 0.0, 90.0]},
        "sigma": {"laser_d_m": 0.002, "laser_a_deg": 0.02, "tls_se_m": 0.002, "tls_ze_deg": 0.02,
                  "tls_re_deg": 0.02, "pose_xyz_m": 0.01, "pose_rp_deg": 0.05, "pose_yaw_deg": 0.1},
        "tls": {"position_m": [4.0, 0.0, 1.5], "yaw_deg": 180.0}}}


def _plane(name, c, n):
    return {"name": name, "centre_m": c, "normal": n, "width_m": 0.6, "height_m": 0.9}


def _st(name, x, rpy):
    return {"name": name, "position_m": [x, 0.0, 1.3], "rpy_deg": rpy}


def test_all_planes_parallel_is_named(paper_field):
    # three parallel walls on the left (normal -y), stations of the same roll/pitch
    planes = [_plane(f"P{i}", [0.0, 2.0 + i, 0.6 + 0.7 * i], [0, -1, 0]) for i in range(3)]
    stations = [_st(f"ST{i}", 0.05 * i, [0.0, 0.0, 2.0 * i]) for i in range(3)]
    fs = parse_field(_doc(planes, stations))
    sim = simulate_problem(fs, None)
    with pytest.raises(DegenerateGeometryError) as e:
        adjust(sim.problem)
    msg = str(e.value)
    assert "rank-deficient" in msg and "parallel" in msg
    assert any(n in msg for n in ("dx", "dz", "alpha", "gamma"))


def test_one_station_is_named(fig6_fields):
    fs = fig6_fields[1].with_stations([0])
    with pytest.raises(DegenerateGeometryError, match="only one station"):
        adjust(simulate_problem(fs, None).problem)


def test_too_few_points_on_a_plane_is_named(fig6_fields):
    sim = simulate_problem(fig6_fields[1], None)
    p = sim.problem
    keep = p.laser.plane != 3
    from mls_georef.calibrate.observations import LaserObs, TlsPolarObs
    p.laser = LaserObs(p.laser.d[keep], p.laser.a[keep], p.laser.station[keep], p.laser.plane[keep],
                       p.laser.sigma_d[keep], p.laser.sigma_a[keep])
    t = p.tls_polar
    k = (t.plane != 3) | (np.cumsum(t.plane == 3) <= 2)
    p.tls_polar = TlsPolarObs(t.se[k], t.ze[k], t.re[k], t.plane[k], t.tls_station[k], t.tls_position,
                              t.tls_rotation, t.sigma_se[k], t.sigma_ze[k], t.sigma_re[k])
    with pytest.raises(DegenerateGeometryError, match="too few points on plane.*P4"):
        adjust(p)


def test_tls_points_on_a_line_are_caught_by_the_rank_analysis(fig6_fields):
    """No pre-check covers this: the normal of a plane whose points are collinear."""
    sim = simulate_problem(fig6_fields[1], None)
    p = sim.problem
    from mls_georef.calibrate.observations import LaserObs, TlsPolarObs
    keep = p.laser.plane != 3
    p.laser = LaserObs(p.laser.d[keep], p.laser.a[keep], p.laser.station[keep], p.laser.plane[keep],
                       p.laser.sigma_d[keep], p.laser.sigma_a[keep])
    t = p.tls_polar
    xyz = t.xyz()
    on4 = np.flatnonzero(t.plane == 3)
    # keep one row of the TLS grid on P4 (points along a line)
    row = on4[np.abs(xyz[on4] @ [0, 0, 1] - xyz[on4[0], 2]) < 1e-6]
    k = (t.plane != 3)
    k[row] = True
    assert row.size >= 3
    p.tls_polar = TlsPolarObs(t.se[k], t.ze[k], t.re[k], t.plane[k], t.tls_station[k], t.tls_position,
                              t.tls_rotation, t.sigma_se[k], t.sigma_ze[k], t.sigma_re[k])
    with pytest.raises(DegenerateGeometryError, match=r"rank-deficient.*P4\.n"):
        adjust(p)
