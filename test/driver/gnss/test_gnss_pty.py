"""The emulator on a real pty, read through pyserial by the link core; the device vanishing; TCP."""
from __future__ import annotations

import socket
import threading
import time

import pytest

from mls_driver.gnss import BaselineSolution, GnssDecoder, PositionSolution
from mls_driver.gnss.serial_reader import DeviceGone, GnssLinkError, GnssReader, SerialLink
from mls_sim.emulators.gnss import FaultPlan, PtyGnssEmulator, SimSolution, encode, synthetic_solutions

NS = 1_000_000_000


def _read_until(reader: GnssReader, want: int, timeout_s: float = 10.0) -> tuple[list, bytes]:
    sols, raw = [], b""
    t_end = time.monotonic() + timeout_s
    while len(sols) < want and time.monotonic() < t_end:
        data, s = reader.poll()
        raw += data
        sols += s
    return sols, raw


@pytest.mark.parametrize("fmt", ["nmea", "novatel", "ubx"])
def test_pty_stream_decodes_exactly(fmt, tmp_path):
    t0 = 1_765_000_000 * NS
    sims = list(synthetic_solutions(48.7733, 8.9121, 466.7, rate_hz=20.0, radius_m=15.0, period_s=5.0,
                                    start_ns=t0, duration_s=1.0))
    emu = PtyGnssEmulator(sims, fmt, speed=4.0, link=tmp_path / "gnss0", start_delay_s=0.2)
    link = SerialLink(str(tmp_path / "gnss0"), 115200, timeout_s=0.05).open()
    reader = GnssReader(link, GnssDecoder())
    with emu:
        sols, raw = _read_until(reader, 2 * len(sims) - 1)
        sols += reader.decoder.flush()
    link.close()
    pos = [s for s in sols if isinstance(s, PositionSolution)]
    assert [p.t_ns for p in pos] == [s.t_ns for s in sims]   # every epoch, stamped with its own epoch
    for p, s in zip(pos, sims):
        assert abs(p.lat_deg - s.lat_deg) < 1e-7 and abs(p.lon_deg - s.lon_deg) < 1e-7
    if fmt != "nmea":
        bases = [s for s in sols if isinstance(s, BaselineSolution)]
        assert [b.t_ns for b in bases] == [s.t_ns for s in sims]
    assert len(raw) == emu.stats.bytes_written and emu.stats.bytes_dropped == 0
    assert reader.decoder.counters.dropped == 0


def test_pty_faults_are_counted_and_the_device_going_away_is_reported():
    t0 = 1_765_000_000 * NS
    sims = list(synthetic_solutions(10.0, 20.0, 30.0, rate_hz=50.0, start_ns=t0, duration_s=4.0))
    faults = FaultPlan(bad_checksum=0.1, truncate=0.1, garbage=0.1, close_after_s=0.8, seed=3)
    emu = PtyGnssEmulator(sims, "all", speed=2.0, faults=faults, start_delay_s=0.2)
    link = SerialLink(emu.device, 115200, timeout_s=0.05).open()
    reader = GnssReader(link, GnssDecoder())
    emu.start()
    got = []
    with pytest.raises(DeviceGone, match=emu.device):
        t_end = time.monotonic() + 10
        while time.monotonic() < t_end:
            got += reader.poll()[1]
    emu.stop()
    c = reader.decoder.counters
    f = emu.stats.faults
    assert f.bad_checksum > 0 and f.truncated > 0 and f.garbage > 0
    assert c.checksum_errors + c.truncated + c.malformed >= f.bad_checksum + f.truncated - 1
    assert c.garbage_bytes > 0 and len(got) > 20
    assert not link.is_open
    with pytest.raises(GnssLinkError, match=emu.device):   # reopening a vanished pty: a named error
        SerialLink(emu.device).open()


def test_tcp_socket_url_and_peer_close():
    srv = socket.create_server(("127.0.0.1", 0))
    port = srv.getsockname()[1]
    s = SimSolution(1_765_000_000 * NS + 250_000_000, 1.0, 2.0, 3.0, baseline_enu_m=(0.5, 0.5, 0.0))
    data = b"".join(encode(s, "ubx"))

    def serve():
        conn, _ = srv.accept()
        time.sleep(0.2)  # pyserial's socket:// open() flushes what already arrived
        conn.sendall(data[:10])
        time.sleep(0.1)
        conn.sendall(data[10:])
        time.sleep(0.3)
        conn.close()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    reader = GnssReader(SerialLink(f"socket://127.0.0.1:{port}", timeout_s=0.05).open())
    sols = []
    with pytest.raises(DeviceGone, match=f"127.0.0.1:{port}") as gone:
        t_end = time.monotonic() + 5
        while time.monotonic() < t_end:
            sols += reader.poll()[1]
    th.join(2)
    srv.close()
    assert [x.t_ns for x in sols] == [s.t_ns, s.t_ns], (reader.decoder.counters, gone.value)


def test_emulator_over_tcp_and_its_going_away():
    t0 = 1_765_000_000 * NS
    sims = list(synthetic_solutions(48.0, 9.0, 400.0, rate_hz=20.0, start_ns=t0, duration_s=0.5))
    emu = PtyGnssEmulator(sims, "novatel", novatel_binary=True, speed=2.0, tcp=("127.0.0.1", 0), start_delay_s=0.3)
    assert emu.device.startswith("socket://127.0.0.1:")
    reader = GnssReader(SerialLink(emu.device, timeout_s=0.05).open(), GnssDecoder())
    got = []
    with emu:
        t_end = time.monotonic() + 10
        while len(got) < 2 * len(sims) and time.monotonic() < t_end:
            got += reader.poll()[1]
        assert [s.t_ns for s in got if isinstance(s, PositionSolution)] == [s.t_ns for s in sims]
        emu.close_device()
        with pytest.raises(DeviceGone, match=emu.device):
            while time.monotonic() < t_end:
                reader.poll()
