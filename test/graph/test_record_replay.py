"""Record and replay across processes over DDS: what the recorder writes is what the bag held."""
import os
import signal
import subprocess
import sys
import time

import numpy as np

import pytest

from mls import bags, contract
from mls import messages as M

pytestmark = pytest.mark.ros


def _env(domain_offset: int) -> dict:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(int(os.environ["MLS_TEST_DOMAIN_BASE"]) + domain_offset)
    return env


def _source_bag(path, n_scans=60):
    with bags.BagWriter(path) as w:
        w.add_topic(contract.SCAN)
        w.add_topic(contract.IMU_RAW)
        t0 = 1_800_000_000_000_000_000
        for i in range(n_scans):
            t = t0 + i * 25_000_000
            w.write("/scan", t + 20_000_000, M.laser_scan(t, np.arange(1081, dtype=np.float32) * 0.01 + i))
            for k in range(5):
                ti = t + k * 5_000_000
                w.write("/imu/data_raw", ti + 1_000_000, M.imu(ti, [0.0, 0.0, float(i * 5 + k)], [0.0, 0.0, 9.81]))


def _mls(*args, env):
    return subprocess.Popen([sys.executable, "-m", "mls", *args], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def test_replayed_bag_is_recorded_unchanged(tmp_path):
    _source_bag(tmp_path / "src")
    env = _env(1)
    rec = _mls("record", "-o", str(tmp_path / "rec"), "/scan", "/imu/data_raw", "--min-free-mb", "1", env=env)
    time.sleep(1.0)
    rep = _mls("replay", str(tmp_path / "src"), "--wait-subscribers", "1", "--wait-timeout", "20", env=env)
    out, err = rep.communicate(timeout=60)
    assert rep.returncode == 0, err
    time.sleep(1.0)
    rec.send_signal(signal.SIGINT)
    rout, rerr = rec.communicate(timeout=30)
    assert rec.returncode == 0, rerr
    assert "terminate called" not in rerr + err
    with bags.open_bag(tmp_path / "rec") as bag:
        assert bag.damage is None
        scans = [m for _, _, m in bag.messages(topics=["/scan"])]
        imus = [m for _, _, m in bag.messages(topics=["/imu/data_raw"])]
        assert contract.META_SYSTEM in bag.custom_data
    assert len(scans) == 60 and len(imus) == 300
    assert [float(s.ranges[0]) for s in scans] == [float(i) for i in range(60)]
    assert [m.angular_velocity.z for m in imus] == [float(i) for i in range(300)]
    assert M.stamp_ns(scans[7]) == 1_800_000_000_000_000_000 + 7 * 25_000_000


def test_recorder_refuses_a_nearly_full_disk(tmp_path):
    env = _env(2)
    rec = _mls("record", "-o", str(tmp_path / "rec"), "--min-free-mb", str(10**9), env=env)
    out, err = rec.communicate(timeout=30)
    assert rec.returncode == 2
    assert "free on the disk" in err and "Traceback" not in err
    assert not (tmp_path / "rec").exists()


def test_killed_recorder_leaves_a_bag_that_recover_restores(tmp_path):
    _source_bag(tmp_path / "src", n_scans=800)  # ~4 MB: several complete 1 MiB chunks
    env = _env(3)
    rec = _mls("record", "-o", str(tmp_path / "rec"), "/scan", "/imu/data_raw", "--min-free-mb", "1", env=env)
    time.sleep(1.0)
    rep = _mls("replay", str(tmp_path / "src"), "--rate", "8", "--wait-subscribers", "1", "--wait-timeout", "20",
               env=env)
    assert rep.wait(timeout=60) == 0
    time.sleep(0.5)
    rec.send_signal(signal.SIGKILL)
    rec.wait(timeout=10)
    assert not (tmp_path / "rec" / "metadata.yaml").exists()
    fix = subprocess.run([sys.executable, "-m", "mls", "bag", "recover", str(tmp_path / "rec"), "-o",
                          str(tmp_path / "fixed")], env=env, capture_output=True, text=True, timeout=60)
    assert fix.returncode == 0, fix.stderr
    with bags.open_bag(tmp_path / "fixed") as bag:
        assert bag.damage is None
        scans = [float(m.ranges[0]) for _, _, m in bag.messages(topics=["/scan"])]
        assert contract.META_SYSTEM in bag.custom_data  # from the sidecar written at start
    assert len(scans) >= 500  # every complete chunk
    assert scans == [float(i) for i in range(len(scans))]


def test_recorder_splits_long_recordings_and_each_part_carries_the_metadata(tmp_path):
    _source_bag(tmp_path / "src", n_scans=240)  # 6 s
    env = _env(7)
    rec = _mls("record", "-o", str(tmp_path / "rec"), "/scan", "/imu/data_raw", "--max-duration", "2",
               "--min-free-mb", "1", env=env)
    time.sleep(1.0)
    rep = _mls("replay", str(tmp_path / "src"), "--wait-subscribers", "1", "--wait-timeout", "20", env=env)
    assert rep.wait(timeout=60) == 0
    time.sleep(1.0)
    rec.send_signal(signal.SIGINT)
    assert rec.wait(timeout=30) == 0
    parts = sorted(tmp_path.glob("rec_*"))
    assert len(parts) >= 3
    scans = []
    for part in parts:
        with bags.open_bag(part) as bag:
            assert bag.damage is None and contract.META_SYSTEM in bag.custom_data
            scans += [float(m.ranges[0]) for _, _, m in bag.messages(topics=["/scan"])]
    assert scans == [float(i) for i in range(240)]


def test_recorder_stops_cleanly_when_the_disk_fills(tmp_path):
    disk = tmp_path / "small"
    disk.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(disk)]).returncode:
        pytest.skip("needs root to mount a 16 MB tmpfs as the full disk")
    try:
        _source_bag(tmp_path / "src", n_scans=3000)  # ~20 MB: more than the disk holds
        env = _env(8)
        rec = _mls("record", "-o", str(disk / "rec"), "/scan", "/imu/data_raw", "--min-free-mb", "8", env=env)
        time.sleep(1.0)
        rep = _mls("replay", str(tmp_path / "src"), "--rate", "4", "--wait-subscribers", "1", "--wait-timeout", "20",
                   env=env)
        out, err = rec.communicate(timeout=120)
        rep.kill()
        rep.wait()
        assert rec.returncode == 1 and "nearly full" in out + err, out + err
        assert "Traceback" not in err
        with bags.open_bag(disk / "rec") as bag:   # closed cleanly: complete metadata, readable
            assert bag.damage is None
            scans = [float(m.ranges[0]) for _, _, m in bag.messages(topics=["/scan"])]
        assert len(scans) > 100 and np.all(np.diff(scans) > 0)   # intact, in order (4x rate: drops allowed)
    finally:
        subprocess.run(["umount", "-l", str(disk)])
