"""The operator's tools: `mls status` summarises the graph's /diagnostics, `mls replay --clock`
publishes bag time on /clock, `mls view` renders a processed survey."""
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from mls import bags, contract
from mls import messages as M


def _env(offset):
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(int(os.environ["MLS_TEST_DOMAIN_BASE"]) + offset)
    return env


@pytest.mark.ros
def test_status_shows_each_node_and_its_state():
    env = _env(14)
    node = subprocess.Popen([sys.executable, "-m", "mls_fusion.node"], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        r = subprocess.run([sys.executable, "-m", "mls", "status", "--once", "--wait", "6"], env=env,
                           capture_output=True, text=True, timeout=60)
    finally:
        node.send_signal(signal.SIGINT)
        node.communicate(timeout=30)
    assert r.returncode == 0, r.stderr
    line = next(ln for ln in r.stdout.splitlines() if "fusion: ekf" in ln)
    assert "WARN" in line and "waiting for alignment" in line and "state=initializing" in line
    assert "free disk:" in r.stdout


@pytest.mark.ros
def test_replay_clock_follows_the_bag_receive_times(tmp_path):
    import threading

    t0 = 1_800_000_000_000_000_000
    with bags.BagWriter(tmp_path / "src") as w:
        w.add_topic(contract.IMU_RAW)
        for i in range(400):                      # 2 s at 200 Hz
            t = t0 + i * 5_000_000
            w.write("/imu/data_raw", t, M.imu(t, [0, 0, 0], [0, 0, 9.81]))
    env = _env(15)
    rec = subprocess.Popen([sys.executable, "-m", "mls", "record", "-o", str(tmp_path / "rec"), "/clock",
                            "--min-free-mb", "1"], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    subscribed = threading.Event()

    def watch():
        for line in rec.stderr:
            if "subscribed /clock" in line:
                subscribed.set()

    threading.Thread(target=watch, daemon=True).start()
    rep = subprocess.Popen([sys.executable, "-m", "mls", "replay", str(tmp_path / "src"), "--clock", "50", "--loop"],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert subscribed.wait(60), "the recorder never discovered /clock"
        time.sleep(3.0)                           # more than one pass of the 2 s bag
    finally:
        rep.send_signal(signal.SIGINT)
        rep.communicate(timeout=30)
        time.sleep(0.5)
        rec.send_signal(signal.SIGINT)
        rec.wait(timeout=30)
    with bags.open_bag(tmp_path / "rec") as bag:
        clock = np.array([M.stamp_ns(m.clock) for _, _, m in bag.messages(topics=["/clock"])])
    assert len(clock) >= 60                         # ~50 Hz for 3 s
    assert clock.min() >= t0 and clock.max() <= t0 + 400 * 5_000_000
    steps = np.diff(clock)
    assert np.median(steps[steps > 0]) == pytest.approx(20_000_000, rel=0.3)   # 50 Hz of bag time


@pytest.mark.slow
def test_view_renders_a_processed_survey(tmp_path):
    from mls.process import process
    from mls_sim.simulate import simulate

    simulate(None, tmp_path / "bag", duration_s=26.0, truth_points=False, progress=False)
    process(tmp_path / "bag", tmp_path / "products", progress=False)
    r = subprocess.run([sys.executable, "-m", "mls", "view", str(tmp_path / "products"), "--max-points", "50000"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for name in ("top_height.png", "top_sigma.png", "side.png", "trajectory.png"):
        f = tmp_path / "products" / "views" / name
        assert f.stat().st_size > 10_000 and f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = subprocess.run([sys.executable, "-m", "mls", "view", str(tmp_path / "nothing")], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and "no cloud" in r.stderr and "Traceback" not in r.stderr
