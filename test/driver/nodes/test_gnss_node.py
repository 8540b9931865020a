"""gnss_node as a separate process against the GNSS emulator on a pty (NMEA + NovAtel + UBX
interleaved), recorded by `mls record`: started before its device exists, the device killed and
restarted, SIGINT; the published solutions against the emulator's static truth, and /gnss/raw
against an independent decode of the same bytes."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from mls import bags, contract
from mls import messages as M
from mls_driver.gnss import GnssDecoder, PositionSolution

pytestmark = [pytest.mark.ros, pytest.mark.slow]   # ~15-30 s: real processes, a device killed and back

LAT, LON, H = 48.7733, 8.9121, 432.1
TOPICS = ["/gnss/fix", "/gnss/baseline", "/gnss/heading", "/gnss/raw", "/diagnostics"]


def _emulator(procs, env, link, name):
    emu = procs(name, "-m", "mls", "emulate", "gnss", "--format", "all", "--link", str(link), "--lat", str(LAT),
                "--lon", str(LON), "--height", str(H), "--radius", "0", "--rate", "10", env=env)
    assert emu.wait_output("GNSS emulator (all) on", 20), emu.text()
    return emu


def test_gnss_node_publishes_epoch_stamped_solutions_and_survives_its_receiver_vanishing(tmp_path, procs, kit):
    env = kit.ros_env(11)
    link = tmp_path / "gnss0"
    prefix, remap = kit.isolate(TOPICS)
    rec = kit.recorder(procs, tmp_path / "bag", [prefix + t for t in TOPICS], env)
    node = procs("gnss_node", "-m", "mls_driver.gnss.node", "--ros-args", *remap, "-p", f"port:={link}",
                 "-p", "backoff_max_s:=0.5", env=env)
    assert node.wait_output("GNSS receiver on", 30), node.text()
    # the recorder must hear the node's diagnostics before the device appears (discovery can take
    # seconds on a loaded machine), then: no device yet, the node waits and says so
    assert rec.wait_output(f"subscribed {prefix}/diagnostics", 30), rec.text()
    time.sleep(2.5)
    emu = _emulator(procs, env, link, "emulator1")
    t_up = time.time_ns()
    time.sleep(3.5)
    emu.kill()                                      # SIGKILL: the pty vanishes under the node
    link.unlink(missing_ok=True)                    # as udev removes an unplugged tty (else the stale
                                                    # link may reach a recycled /dev/pts/N of another test)
    t_kill = time.time_ns()
    time.sleep(2.5)
    assert node.alive()
    t_relaunch = time.time_ns()
    emu2 = _emulator(procs, env, link, "emulator2")
    t_back = time.time_ns()
    time.sleep(3.5)
    assert node.alive()
    kit.assert_clean_exit(node, node.stop())
    assert rec.stop() == 0
    emu2.stop()

    with bags.open_bag(tmp_path / "bag") as bag:
        assert bag.damage is None
        msgs = list(bag.messages())
        types = {name[len(prefix):]: info.msgtype for name, info in bag.topics.items()}
    by = kit.by_topic(msgs, prefix, TOPICS)
    for tp in TOPICS:
        assert by[tp], f"nothing on {tp}"
        assert types[tp] == contract.BY_NAME[tp].msgtype

    fixes = [m for _, m in by["/gnss/fix"]]
    for m in fixes:
        assert m.header.frame_id == contract.Frame.GNSS
        assert M.stamp_ns(m) % 100_000_000 == 0                  # the solution's own 10 Hz epoch
        assert abs(m.latitude - LAT) < 1e-7 and abs(m.longitude - LON) < 1e-7 and abs(m.altitude - H) < 0.01
        assert m.status.status == M.NAVSAT_STATUS_GBAS
        assert m.position_covariance[0] > 0 and m.position_covariance[8] > 0
    rx_minus_stamp = np.array([t - M.stamp_ns(m) for t, m in by["/gnss/fix"]])
    assert np.all(np.abs(rx_minus_stamp) < 1_500_000_000)    # (the emulator writes epochs up to 1 s early)
    assert [t for t, _ in by["/gnss/fix"] if t > t_back], "no fix after the receiver came back"
    for _, m in by["/gnss/baseline"]:
        assert m.header.frame_id == contract.Frame.GNSS_ENU
        p = m.pose.pose.position
        assert abs(math.atan2(p.x, p.y)) < 1e-3 and abs(p.z) < 1e-3 and 0.8 < math.hypot(p.x, p.y) < 1.1
    for _, m in by["/gnss/heading"]:
        assert m.header.frame_id == contract.Frame.BASE_LINK
        q = m.orientation
        assert math.isclose(q.x ** 2 + q.y ** 2 + q.z ** 2 + q.w ** 2, 1.0, rel_tol=1e-6)

    # /gnss/raw holds the bytes as read: an independent decode of them gives the published epochs
    raw = b"".join(bytes(np.asarray(m.data, dtype=np.uint8)) for _, m in by["/gnss/raw"])
    assert b"$GNGGA" in raw or b"$GPGGA" in raw
    assert b"\xb5\x62" in raw and b"#BESTPOSA" in raw
    dec = GnssDecoder(reference_ns=time.time_ns())
    sols = dec.feed(raw) + dec.flush()
    replayed = sorted(s.t_ns for s in sols if isinstance(s, PositionSolution))
    published = sorted(M.stamp_ns(m) for m in fixes)
    assert set(published) <= set(replayed) and len(published) >= len(replayed) - 3

    dev = kit.diag_statuses(msgs, "gnss: device", str(link))
    absent = [s for s in dev if s[0] < t_up - 100_000_000]   # (the pty exists just before t_up)
    assert absent and all(s[1] == M.DIAG_ERROR and s[2].startswith("device not connected:") for s in absent)
    up = [s for s in dev if t_up + 1_500_000_000 < s[0] < t_kill]
    assert up and all(s[1] == M.DIAG_OK for s in up)
    down = [s for s in dev if t_kill + 1_200_000_000 < s[0] < t_relaunch]
    assert down and all(s[1] == M.DIAG_ERROR and s[2].startswith("device not connected:") for s in down)
    last = [s for s in dev if s[0] > t_back + 1_500_000_000][-1]
    assert last[1] == M.DIAG_OK and int(last[3]["reconnects"]) >= 1
    sol = kit.diag_statuses(msgs, "gnss: solution", str(link))[-1]
    assert sol[1] == M.DIAG_OK and sol[3]["solution_type"] == "fixed" and sol[3]["baseline_solution_type"] == "fixed"
    assert sol[3]["leap_seconds_source"] == "NAV-TIMELS" and "leap_seconds_disagreement" not in sol[3]
    assert int(sol[3]["positions"]) >= len(set(published))
    assert int(sol[3]["checksum_errors"]) + int(sol[3]["truncated"]) <= 4   # frames cut by the two kills
