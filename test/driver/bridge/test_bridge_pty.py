"""The bridge decoder reading the emulator through a real pty with pyserial; a vanishing tty."""
import time

import pytest

from mls_driver.bridge.pipeline import BridgeGone, BridgeLink, BridgeProcessor
from mls_sim.emulators.bridge import BridgeEmulator, BridgeSim

NS = 1_000_000_000


def _read_for(link, proc, seconds):
    outs = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        outs += proc.feed(link.read(), time.time_ns())
    return outs


def test_pty_stream_decodes_with_pyserial_and_counts_corruption():
    # start just before a GPS second so the first PPS comes quickly
    now = time.time_ns()
    emu = BridgeEmulator(BridgeSim(now, drift_ppm=20.0, corrupt_every=97)).start()
    try:
        link = BridgeLink(emu.port).open()
        proc = BridgeProcessor()
        outs = _read_for(link, proc, 2.6)
    finally:
        emu.stop()
    c = proc.decoder.counters
    sent = emu.sim.frames_sent
    assert c["frames"] + emu.sim.corrupted >= sent - 5          # all but the damaged (and the last in flight)
    assert emu.sim.corrupted > 5 and (c["bad_crc"] + c["bad_length"] + c["seq_gaps"]) > 0
    topics = {o.topic for o in outs}
    assert {"/imu/data_raw", "/time/pps", "/time/scs", "/imu/mag"} <= topics
    # IMU stamps equal the emulator's truth (both run on the host clock) to a few microseconds
    truth = {t.ticks: t.t_ns for t in emu.truth if t.kind == "imu"}
    errs = [abs(o.stamp_ns - truth[o.event.ticks]) for o in outs if o.topic == "/imu/data_raw"]
    assert len(errs) > 200 and max(errs) < 5_000
    # each /time/pps maps the PPS to a whole second
    for o in outs:
        if o.topic == "/time/pps":
            assert (o.msg.time_ref.nanosec < 20_000) or (o.msg.time_ref.nanosec > NS - 20_000)


def test_tty_gone_is_reported_and_reopen_backs_off():
    emu = BridgeEmulator(BridgeSim(time.time_ns())).start()
    link = BridgeLink(emu.port).open()
    assert link.read() is not None
    port = emu.port
    emu.hang_up()
    with pytest.raises(BridgeGone, match="bridge"):
        for _ in range(50):
            link.read()
    sleeps = []
    with pytest.raises(BridgeGone, match=port):
        link.reopen(max_attempts=3, backoff_s=0.01, sleep=sleeps.append)
    assert sleeps == [0.01, 0.02] and link.counters["link_drops"] == 1
