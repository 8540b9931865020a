"""The python API (truth as mls.trajectory.Trajectory) and the command line."""
from __future__ import annotations

import numpy as np
import pytest
import yaml

from mls import contract
from mls import messages as M
from mls.bags import open_bag
from mls.trajectory import from_odometry_messages
from mls.cli import main as mls_main
from mls_sim.simulate import motion_from_bag, truth_from_bag, truth_trajectory


def test_truth_trajectory_is_the_bag_truth(short_bag):
    out, res = short_bag
    with open_bag(out) as bag:
        odo = [m for _, _, m in bag.messages([contract.TRUTH_ODOMETRY.name])]
    t = np.array([M.stamp_ns(m) for m in odo])
    p = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for m in odo])
    q = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z,
                   m.pose.pose.orientation.w] for m in odo])
    from_bag = from_odometry_messages(t, p, q, res.scenario.origin)
    tr = truth_trajectory(res.scenario, t)
    assert np.abs(tr.pos_map - from_bag.pos_map).max() < 1e-12
    assert (tr.att_bn.inv() * from_bag.att_bn).magnitude().max() < 1e-9
    tb = truth_from_bag(out)
    assert np.array_equal(tb.t_ns, t) and np.abs(tb.pos_map - p).max() < 1e-12
    # sampled anywhere, exactly (between grid stamps too)
    mid = t[:-1] + 2_500_000
    assert np.abs(motion_from_bag(out).pose(motion_from_bag(out).t_s(mid))[0]
                  - truth_trajectory(res.scenario, mid).pos_map).max() < 1e-12
    # R_b^map = R_map<-n R_b^n
    assert (tr.att_bmap().inv() * from_bag.att_bmap()).magnitude().max() < 1e-9


def test_cli_writes_and_reports(tmp_path, capsys):
    out = tmp_path / "bag"
    assert mls_main(["simulate", "-o", str(out), "--duration", "1.2", "--seed", "4", "--no-truth-points", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert str(out) in text and "/scan" in text and "mean range" in text and "% of steps return" in text
    with open_bag(out) as bag:
        assert contract.TRUTH_POINTS.name not in bag.topics
        assert yaml.safe_load(bag.custom_data[contract.META_SCENARIO])["seed"] == 4


@pytest.mark.parametrize("argv, what", [
    (["{bad}", "-o", "{out}"], "imu.rate_hz"),
    (["-o", "{out}", "--duration", "-3"], "duration_s"),
    (["-o", "{exists}"], "already exists"),
])
def test_cli_errors_are_one_line(tmp_path, capsys, argv, what):
    bad = tmp_path / "bad.yaml"
    bad.write_text("imu: {rate_hz: -1.0}\n")
    (tmp_path / "exists").mkdir()
    argv = [a.format(bad=bad, out=tmp_path / "o", exists=tmp_path / "exists") for a in argv]
    assert mls_main(["simulate", *argv]) == 2
    err = capsys.readouterr().err.strip()
    assert what in err and "\n" not in err and "Traceback" not in err
