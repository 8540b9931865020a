"""The bridge decoder reading the emulator through a real pty with pyserial; a vanishing tty."""
import time

import pytest

from mls_driver.bridge.pipeline import BridgeGone, BridgeLink, BridgeProcessor
from mls_sim.emulators.bridge import BridgeEmulator, BridgeSim

NS = 1_000_000_000


def _read_for(link, proc, seconds, min_imu=300, max_s=10.0):
    """Read for ``seconds``, longer (up to max_s) until ``min_imu`` IMU messages came out."""
    outs = []
    t0 = time.monotonic()
    n_imu = 0
    while time.monotonic() - t0 < seconds or (n_imu < min_imu and time.monotonic() - t0 < max_s):
        new = proc.feed(link.read(), time.time_ns())
        n_imu += sum(o.topic == "/imu/data_raw" for o in new)
        outs += new
    return outs


def test_pty_stream_decodes_with_pyserial_and_counts_corruption():
    # start just before a GPS second so the two PPS that lock the clock come quickly
    while time.time_ns() % NS < 900_000_000:
        time.sleep(0.01)
    now = time.time_ns()
    emu = BridgeEmulator(BridgeSim(now, drift_ppm=20.0, corrupt_every=97)).start()
    try:
        link = BridgeLink(emu.port).open()
        proc = BridgeProcessor()
        outs = _read_for(link, proc, 2.5)
    finally:
        emu.stop()
    c = proc.decoder.counters
    last = max(o.event.ticks for o in outs)
    intact = [t for t in emu.truth if t.ticks <= last and not t.data.get("corrupted")]
    assert c["frames"] >= len(intact) - 2                         # every intact frame read (up to the last)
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


def test_bridge_cli_run_with_link(tmp_path):
    import argparse
    import threading

    from mls_sim.emulators import bridge as mod
    p = argparse.ArgumentParser()
    mod.add_arguments(p)
    link_path = str(tmp_path / "bridge")
    args = p.parse_args(["--link", link_path, "--duration", "2.5", "--pps-dropout", "0:0.5", "--drift-ppm", "-15"])
    assert args.pps_dropout == [(0.0, 0.5)] and args.drift_ppm == -15.0
    rc = []
    t = threading.Thread(target=lambda: rc.append(mod.run(args)))
    t.start()
    deadline = time.monotonic() + 3
    import os
    while not os.path.islink(link_path) and time.monotonic() < deadline:
        time.sleep(0.02)
    link = BridgeLink(link_path).open()
    proc = BridgeProcessor()
    got = []
    while t.is_alive():
        try:
            got += proc.feed(link.read(), time.time_ns())
        except BridgeGone:
            break
    t.join(3)
    assert rc == [0] and proc.decoder.counters["frames"] > 300 and not os.path.exists(link_path)
    assert mod.__doc__.splitlines()[0].startswith("Emulate the PPS/SCS trigger bridge")


def test_docs_bridge_protocol_matches_the_module_docstring():
    from pathlib import Path

    from mls_driver.bridge import protocol
    doc = Path(__file__).resolve().parents[3] / "docs" / "bridge-protocol.md"
    text = protocol.__doc__
    section = text[text.index("# Trigger-bridge protocol"):]
    assert doc.read_text().strip() == section.strip().replace("\\\\|", "\\|")
