"""The whole backpack on a laptop: emulators -> drivers -> fusion -> georef -> recorder, every one a
separate process over DDS (`mls launch --sim`), checked against the simulator's truth."""
import os
import subprocess
import sys

import numpy as np
import pytest

from mls import contract
from mls import messages as M
from mls.bags import open_bag
from mls.config import parse_system
from mls.inputs import truth_trajectory
from mls.trajectory import from_odometry_messages

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def test_emulated_backpack_meets_the_accuracy_of_the_issues(tmp_path):
    from mls_fusion.evaluation import errors_against_truth
    from mls_georef.offline import scene_from_bag
    from mls_sim.simulate import simulate

    simulate(None, tmp_path / "sim", duration_s=32.0, truth_points=False, progress=False)
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(int(os.environ["MLS_TEST_DOMAIN_BASE"]) + 9)
    r = subprocess.run([sys.executable, "-m", "mls", "launch", "--sim", "--bag", str(tmp_path / "sim"), "--record",
                        str(tmp_path / "rec"), "--record-products", "--quiet"], env=env, capture_output=True,
                       text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert "stopped: rig=0, bridge=0, hokuyo=0, gnss=0, fusion=0, georef=0, recorder=0" in r.stdout

    with open_bag(tmp_path / "sim") as sim:
        origin = parse_system(sim.custom_data[contract.META_SYSTEM]).map_origin
        truth = truth_trajectory(sim, origin)
        scene = scene_from_bag(sim)
    with open_bag(tmp_path / "rec") as rec:
        assert rec.damage is None
        scans = [M.stamp_ns(m) for _, _, m in rec.messages(topics=["/scan"])]
        odom = list(rec.messages(topics=["/odometry"]))
        clouds = {M.stamp_ns(m): M.cloud_to_array(m) for _, _, m in rec.messages(topics=["/points"])}
        assert rec.topics["/gnss/baseline"].count > 0 and rec.topics["/imu/data_raw"].count > 0
        reporting = {st.name.split(":")[0] for _, _, m in rec.messages(topics=["/diagnostics"]) for st in m.status}
    assert {"bridge", "hokuyo", "gnss", "fusion", "georef", "recorder"} <= reporting, reporting   # every node

    # live /odometry within the fusion issue's accuracy (forward filter, after the alignment)
    t = np.array([M.stamp_ns(m) for _, _, m in odom])
    pos = np.array([[m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z] for _, _, m in odom])
    quat = np.array([[m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z,
                      m.pose.pose.orientation.w] for _, _, m in odom])
    live = from_odometry_messages(t, pos, quat, origin, "live").slice(truth.start_ns, truth.end_ns)
    e = errors_against_truth(live, truth)
    assert e["horizontal_rms_m"] <= 0.010 and e["vertical_rms_m"] <= 0.015, e
    assert e["roll_rms_deg"] <= 0.02 and e["pitch_rms_deg"] <= 0.02 and e["yaw_rms_deg"] <= 0.1, e

    # no scan dropped while the poses were on time: every scan inside the span of the poses has its cloud
    inside = [s for s in scans if t[0] + 100_000_000 <= s <= t[-1] - 200_000_000 and s <= truth.end_ns]
    missing = [s for s in inside if s not in clouds]
    assert len(inside) > 900 and not missing, f"{len(missing)} of {len(inside)} scans have no cloud"

    # the received /points against the simulator's scene: RMS <= 3 cm
    xyz = np.concatenate([np.c_[c["x"], c["y"], c["z"]] for c in clouds.values()]).astype(float)
    d, _ = scene.distance(xyz[::7])
    rms = float(np.sqrt(np.mean(d**2)))
    assert rms <= 0.03, f"live cloud RMS {rms:.4f} m against the scene"
