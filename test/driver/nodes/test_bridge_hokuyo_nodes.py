"""bridge_node + hokuyo_node as separate processes against one emulator process (the bridge on a pty
with the Hokuyo on TCP, sharing the rotation timing), recorded by `mls record`: contract topics,
types, frames and values; the SCS stamping chain across processes; the device vanishing (emulator
SIGKILLed) and coming back; SIGINT -> exit 0 with a clean stderr."""
from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from mls import bags, contract
from mls import messages as M

pytestmark = [pytest.mark.ros, pytest.mark.slow]   # ~15-30 s: real processes, a device killed and back

SCS_PHASE_NS = 3_125_000          # config/system.yaml hokuyo.scs_phase_s, the emulator's default too
TOPICS = ["/scan", "/imu/data_raw", "/imu/mag", "/time/pps", "/time/scs", "/diagnostics"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _emulator(procs, env, link, port, name):
    emu = procs(name, "-m", "mls", "emulate", "bridge", "--link", str(link), "--hokuyo-port", str(port), env=env)
    assert emu.wait_output("bridge emulator: frames on", 20), emu.text()
    return emu


def test_bridge_and_hokuyo_nodes_publish_survive_the_device_vanishing_and_stop_cleanly(tmp_path, procs, kit):
    env = kit.ros_env(10)
    port, link = _free_port(), tmp_path / "bridge"
    params = tmp_path / "nodes.yaml"
    params.write_text(f"hokuyo:\n  ros__parameters:\n    ip_address: 127.0.0.1\n    ip_port: {port}\n"
                      f"    backoff_max_s: 1.0\n    frame_id: laser\n")
    prefix, remap = kit.isolate(TOPICS)
    rec = kit.recorder(procs, tmp_path / "bag", [prefix + t for t in TOPICS], env)
    emu = _emulator(procs, env, link, port, "emulator1")
    t_start = time.time_ns()
    bridge = procs("bridge_node", "-m", "mls_driver.bridge.node", "--ros-args", *remap, "-p", f"port:={link}",
                   "-p", "backoff_max_s:=1.0", env=env)
    hokuyo = procs("hokuyo_node", "-m", "mls_driver.hokuyo.node", "--ros-args", *remap, "--params-file", str(params),
                   env=env)
    assert bridge.wait_output("bridge on", 30) and hokuyo.wait_output("hokuyo 127.0.0.1", 30)
    time.sleep(6.0)                             # two PPS to lock the clock model, then SCS stamping
    emu.kill()                                  # both devices vanish: pty closed, TCP reset
    link.unlink(missing_ok=True)                    # as udev removes an unplugged tty (else the stale
                                                    # link may reach a recycled /dev/pts/N of another test)
    t_kill = time.time_ns()
    time.sleep(3.5)
    assert bridge.alive() and hokuyo.alive()
    t_relaunch = time.time_ns()
    emu2 = _emulator(procs, env, link, port, "emulator2")
    t_back = time.time_ns()
    time.sleep(7.5)
    assert bridge.alive() and hokuyo.alive()
    t_end = time.time_ns()
    rc_h, rc_b = hokuyo.stop(), bridge.stop()
    kit.assert_clean_exit(bridge, rc_b)
    kit.assert_clean_exit(hokuyo, rc_h)
    assert rec.stop() == 0
    emu2.stop()

    with bags.open_bag(tmp_path / "bag") as bag:
        msgs = list(bag.messages())
        assert bag.damage is None
        types = {name[len(prefix):]: info.msgtype for name, info in bag.topics.items()}
    by = kit.by_topic(msgs, prefix, TOPICS)
    for tp in TOPICS[:-1]:
        assert by[tp], f"nothing on {tp}"
        assert types[tp] == contract.BY_NAME[tp].msgtype

    # /scan: the contract's layout
    scans = [m for _, m in by["/scan"]]
    s0 = scans[-1]
    assert s0.header.frame_id == contract.Frame.LASER and len(s0.ranges) == contract.HOKUYO_STEPS
    assert s0.angle_min == pytest.approx(-0.75 * math.pi, abs=1e-6)
    assert s0.angle_increment == pytest.approx(2 * math.pi / 1440, rel=1e-6)
    assert s0.time_increment == pytest.approx(0.025 / 1440, rel=1e-3) and s0.scan_time == pytest.approx(0.025, rel=1e-3)
    r = np.asarray(s0.ranges)
    assert np.isfinite(r).mean() > 0.5 and np.nanmin(r) >= s0.range_min and np.nanmax(r) <= s0.range_max
    # stamped from the SCS edges: stamp = time_ref of an edge + scs_phase (first step 0), to the ns
    # when the edge came first, within 2 us when it was extrapolated from earlier edges (a loaded
    # host delays /time/scs); host-clock stamps would be off by the link delay (~0.1-1 ms)
    edges = np.array(sorted(int(m.time_ref.sec) * 10**9 + int(m.time_ref.nanosec) for _, m in by["/time/scs"]))

    def paired(window):
        st = np.array([M.stamp_ns(m) for t, m in by["/scan"] if window[0] <= t <= window[1]])
        assert len(st) > 40, window
        i = np.clip(np.searchsorted(edges, st) - 1, 0, len(edges) - 1)
        err = np.abs(st - edges[i] - SCS_PHASE_NS)
        return np.mean(err <= 2_000), np.mean(err <= 1), st

    ok1, exact1, st1 = paired((t_kill - 2_500_000_000, t_kill))
    ok2, exact2, st2 = paired((t_back + 5_000_000_000, t_end))
    assert st1[0] > t_start
    assert ok1 > 0.9 and ok2 > 0.9 and exact1 + exact2 > 1.0, (ok1, ok2, exact1, exact2)
    d = np.diff(st1)
    assert np.median(d) == pytest.approx(25_000_000, rel=1e-3)
    assert [t for t, _ in by["/scan"] if t > t_back], "no /scan after the sensor came back"

    # IMU / mag / PPS / SCS
    imu = [m for _, m in by["/imu/data_raw"]]
    assert imu[0].header.frame_id == contract.Frame.BASE_LINK
    acc = np.array([[m.linear_acceleration.x, m.linear_acceleration.y, m.linear_acceleration.z] for m in imu])
    assert abs(np.linalg.norm(acc, axis=1).mean() - 9.80665) < 0.3
    ist = np.array([M.stamp_ns(m) for t, m in by["/imu/data_raw"] if t < t_kill])
    assert np.median(np.diff(ist)) == pytest.approx(5_000_000, rel=1e-3)
    assert [t for t, _ in by["/imu/data_raw"] if t > t_back], "no IMU after the bridge came back"
    mag = by["/imu/mag"][-1][1]
    assert mag.header.frame_id == contract.Frame.BASE_LINK
    assert 1e-5 < math.sqrt(mag.magnetic_field.x ** 2 + mag.magnetic_field.y ** 2 + mag.magnetic_field.z ** 2) < 1e-4
    for _, m in by["/time/pps"]:
        ns = int(m.time_ref.nanosec)
        assert min(ns, 10**9 - ns) < 2_000, ns        # the edge is a whole GPS (and UTC) second
        assert m.source.startswith("pps:")
    assert all(m.source.startswith("scs:") for _, m in by["/time/scs"])

    # diagnostics: the vanished device is an ERROR with a reconnect counter; stamp mode and lock
    for name, nick in (("hokuyo: device", f"127.0.0.1:{port}"), ("bridge: device", str(link))):
        st = kit.diag_statuses(msgs, name, nick)
        down = [s for s in st if t_kill + 1_500_000_000 < s[0] < t_relaunch]
        assert down, nick
        assert all(s[1] == M.DIAG_ERROR and s[2].startswith("device not connected:") for s in down), (nick, down)
        up = [s for s in st if s[0] > t_back + 5_000_000_000]
        assert up and up[-1][1] == M.DIAG_OK and int(up[-1][3]["reconnects"]) >= 1, (nick, up[-1:])
    stamping = kit.diag_statuses(msgs, "hokuyo: stamping", f"127.0.0.1:{port}")
    assert stamping[-1][3]["stamp mode"] == "scs" and stamping[-1][1] == M.DIAG_OK
    clock = kit.diag_statuses(msgs, "bridge: clock", str(link))
    assert clock[-1][3]["lock state"] == "locked" and abs(float(clock[-1][3]["drift ppm"]) - 20.0) < 2.0
