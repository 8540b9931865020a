"""Live and offline can never drift apart: a raw bag replayed (reliable) into the fusion and georef
nodes gives the poses of `mls process --forward-only` (float64, to 1 nm) and the same clouds (to one
float32 step), all over DDS between separate processes."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml

from mls import contract
from mls import messages as M
from mls.bags import open_bag
from mls.config import parse_system

pytestmark = [pytest.mark.ros, pytest.mark.slow]


def _env(offset: int) -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(int(os.environ["MLS_TEST_DOMAIN_BASE"]) + offset)
    return env


def _start(args, env, log):
    return subprocess.Popen([sys.executable, *args], env=env, stdout=log, stderr=subprocess.STDOUT, text=True)


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    from mls_sim.simulate import simulate

    d = tmp_path_factory.mktemp("replay_eq")
    simulate(None, d / "bag", duration_s=24.0, truth_points=False, progress=False)
    with open_bag(d / "bag") as b:
        system = yaml.safe_load(b.custom_data[contract.META_SYSTEM])
        # the fusion node holds inputs 1 s to restore publication order, so poses come ~1 s after
        # their scans: the georef node must wait longer than that before it gives a scan up
        system["georef"] = {"pose_timeout_s": 5.0}
        (d / "system.yaml").write_text(yaml.safe_dump(system))
        (d / "calibration.yaml").write_text(b.custom_data[contract.META_CALIBRATION])
    return d


def test_replayed_bag_gives_the_offline_forward_poses_and_clouds(sim_bag, tmp_path):
    from mls_fusion.offline import run_bag
    from mls_georef.calibration import load_calibration
    from mls_georef.offline import georeference_bag
    from mls_georef.params import params_from_system

    env = _env(4)
    log = open(tmp_path / "nodes.log", "w")
    sysf, calf = sim_bag / "system.yaml", sim_bag / "calibration.yaml"
    fusion = _start(["-m", "mls_fusion.node", "--ros-args", "-p", "reliable:=true", "-p", "reorder_hold_s:=1.0",
                     "-p", f"system_config:={sysf}"], env, log)
    georef = _start(["-m", "mls_georef.node", "--ros-args", "-p", "reliable:=true", "-p", f"system_config:={sysf}",
                     "-p", f"calibration_file:={calf}"], env, log)
    rec = _start(["-m", "mls", "record", "-o", str(tmp_path / "live"), "/odometry", "/points", "/tf", "/tf_static",
                  "/diagnostics", "--min-free-mb", "1",
                  "--config", str(sysf), "--calibration", str(calf)], env, log)
    try:
        time.sleep(2.0)
        rep = subprocess.run([sys.executable, "-m", "mls", "replay", str(sim_bag / "bag"), "--topics", "/imu/data_raw",
                              "/imu/mag", "/gnss/fix", "/gnss/baseline", "/scan", "--wait-subscribers", "1",
                              "--wait-timeout", "30"], env=env, capture_output=True, text=True, timeout=120)
        assert rep.returncode == 0, rep.stderr
        time.sleep(3.0)   # the reorder hold and the last clouds
    finally:
        for p in (rec, fusion, georef):
            p.send_signal(signal.SIGINT)
        codes = [p.wait(timeout=30) for p in (rec, fusion, georef)]
        log.close()
    assert codes == [0, 0, 0], (tmp_path / "nodes.log").read_text()[-3000:]

    with open_bag(tmp_path / "live") as live:
        odom = {M.stamp_ns(m): m for _, _, m in live.messages(topics=["/odometry"])}
        clouds = {M.stamp_ns(m): M.cloud_to_array(m) for _, _, m in live.messages(topics=["/points"])}
        tf = [t for _, _, m in live.messages(topics=["/tf"]) for t in m.transforms]
        static = {t.child_frame_id: t for _, _, m in live.messages(topics=["/tf_static"]) for t in m.transforms}
        diag = {st.name for _, _, m in live.messages(topics=["/diagnostics"]) for st in m.status}
    _check_tf(tf, static, odom, calf, sysf)
    assert any(n.startswith("fusion") for n in diag) and any(n.startswith("georef") for n in diag), diag
    with open_bag(sim_bag / "bag") as bag:
        system = parse_system(bag.custom_data[contract.META_SYSTEM])
        fwd = run_bag(bag, system, forward_only=True, progress=False).trajectory
        offline_cloud = georeference_bag(bag, fwd, load_calibration(calf), params_from_system(system),
                                         progress=False, truth=False)

    # poses: every live pose is an offline forward pose, to 1 nm
    pos = {int(t): p for t, p in zip(fwd.t_ns, fwd.pos_map)}
    assert len(odom) > 0.9 * len(pos)
    worst = max(np.abs(np.array([m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z])
                       - pos[t]).max() for t, m in odom.items())
    assert worst <= 1e-9, f"live poses differ from the offline forward ones by up to {worst:.3e} m"

    # clouds: the live clouds equal the offline cloud of the same scans, to one float32 step
    assert len(clouds) > 0.9 * len(np.unique(offline_cloud.scan_stamp_ns))
    by_scan = {}
    for i, t in enumerate(offline_cloud.scan_stamp_ns):
        by_scan.setdefault(int(t), []).append(i)
    checked = 0
    for t, pts in clouds.items():
        idx = np.array(by_scan[t])
        ref = offline_cloud.xyz[idx].astype(np.float32)
        got = np.c_[pts["x"], pts["y"], pts["z"]]
        assert got.shape == ref.shape
        step = np.spacing(np.abs(ref).astype(np.float32))
        assert np.all(np.abs(got - ref) <= step), f"scan {t}: clouds differ by more than one float32 step"
        checked += 1
    assert checked == len(clouds)


def _check_tf(tf, static, odom, calf, sysf):
    """/tf carries odom -> base_link equal to /odometry; /tf_static the static tree of the contract."""
    from scipy.spatial.transform import Rotation

    from mls.config import load_system
    from mls_georef.calibration import load_calibration

    assert {t.header.frame_id for t in tf} == {"odom"} and {t.child_frame_id for t in tf} == {"base_link"}
    for t in tf[:: max(1, len(tf) // 50)]:
        o = odom[M.stamp_ns(t.header)].pose.pose
        assert (t.transform.translation.x, t.transform.translation.y) == (o.position.x, o.position.y)
    assert set(static) == {"odom", "laser", "gnss", "map"}
    assert static["odom"].header.frame_id == "map" and static["odom"].transform.rotation.w == 1.0
    cal = load_calibration(calf)
    lt = static["laser"].transform
    np.testing.assert_allclose([lt.translation.x, lt.translation.y, lt.translation.z], cal.lever_arm_m, atol=1e-12)
    q = [lt.rotation.x, lt.rotation.y, lt.rotation.z, lt.rotation.w]
    np.testing.assert_allclose(Rotation.from_quat(q).as_matrix(), cal.R_sb, atol=1e-12)
    gt = static["gnss"].transform.translation
    np.testing.assert_allclose([gt.x, gt.y, gt.z], load_system(sysf)["gnss"]["antenna_lever_arm_m"], atol=1e-12)
    origin = load_system(sysf).map_origin
    et = static["map"]
    assert et.header.frame_id == "earth"
    np.testing.assert_allclose([et.transform.translation.x, et.transform.translation.y, et.transform.translation.z],
                               origin.ecef, atol=1e-6)
