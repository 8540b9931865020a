"""`mls emulate gnss`: arguments, bag input, synthetic run; the full bag -> pty -> driver chain."""
from __future__ import annotations

import argparse
import time

import pytest

from mls import messages
from mls.bags import BagWriter
from mls_driver.gnss import BaselineSolution, GnssDecoder, GnssMessageConfig, PositionSolution, to_messages
from mls_driver.gnss.serial_reader import GnssReader, SerialLink
from mls_sim.emulators import gnss as emu_mod

NS = 1_000_000_000


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="mls emulate gnss")
    emu_mod.add_arguments(p)
    return p


def test_help_teaches_inputs_outputs_units_and_an_example(capsys):
    with pytest.raises(SystemExit):
        _parser().parse_args(["--help"])
    out = capsys.readouterr().out
    for word in ("--format", "--bag", "--rate", "--speed", "[Hz]", "[m]", "Example", "pty", "mls emulate gnss"):
        assert word in out, word


def test_bad_probability_is_a_named_error():
    args = _parser().parse_args(["--bad-checksum", "2"])
    with pytest.raises(emu_mod.GnssEmulatorError, match="--bad-checksum"):
        emu_mod.run(args)


def test_synthetic_run_writes_to_a_pty(capsys, tmp_path):
    args = _parser().parse_args(["--format", "ubx", "--duration", "0.3", "--speed", "0", "--radius", "5",
                                 "--link", str(tmp_path / "gnss0")])
    assert emu_mod.run(args) == 0
    out = capsys.readouterr().out
    assert "/dev/pts/" in out and "wrote 4 epochs, 9 frames" in out  # 4 PVT + 4 RELPOSNED + 1 TIMELS


def _write_bag(path, fixes):
    with BagWriter(path) as bag:
        for t, lat, lon, h, base in fixes:
            bag.write("/gnss/fix", t, messages.nav_sat_fix(t, lat, lon, h, [1e-4, 1e-4, 4e-4]))
            bag.write("/gnss/baseline", t, messages.baseline(t, base, [1e-5, 1e-5, 4e-5]))


def test_bag_to_pty_to_driver_reproduces_the_bag(tmp_path):
    """A simulated bag's /gnss/fix and /gnss/baseline -> UBX on a pty -> the driver core -> the same
    stamps (exact) and values (format resolution)."""
    t0 = 1_765_000_000 * NS + 50_000_000
    fixes = [(t0 + k * 100_000_000, 48.0 + k * 1e-6, 9.0 - k * 1e-6, 400.0 + 0.01 * k, (0.1 * k, 1.0, 0.02))
             for k in range(8)]
    _write_bag(tmp_path / "bag", fixes)
    sims = emu_mod.solutions_from_bag(tmp_path / "bag")
    assert [s.t_ns for s in sims] == [f[0] for f in fixes]
    assert sims[0].sigma_enu_m == pytest.approx((0.01, 0.01, 0.02)) and sims[0].fix == "fixed"
    emu = emu_mod.PtyGnssEmulator(sims, "ubx", speed=5.0, start_delay_s=0.2)
    reader = GnssReader(SerialLink(emu.device, timeout_s=0.05).open(), GnssDecoder())
    got = []
    with emu:
        t_end = time.monotonic() + 10
        while len(got) < 2 * len(fixes) and time.monotonic() < t_end:
            got += reader.poll()[1]
    reader.link.close()
    cfg = GnssMessageConfig(baseline_body_m=(0.0, 1.0, 0.0))
    fix_msgs = [m for s in got if isinstance(s, PositionSolution) for _, m in to_messages(s, cfg)]
    base_msgs = [m for s in got if isinstance(s, BaselineSolution) for tp, m in to_messages(s, cfg)
                 if tp == "/gnss/baseline"]
    assert [messages.stamp_ns(m) for m in fix_msgs] == [f[0] for f in fixes]
    assert [messages.stamp_ns(m) for m in base_msgs] == [f[0] for f in fixes]
    for m, (_, lat, lon, h, base) in zip(fix_msgs, fixes):
        assert abs(m.latitude - lat) <= 5e-8 and abs(m.longitude - lon) <= 5e-8 and abs(m.altitude - h) <= 5e-4
        assert m.status.status == messages.NAVSAT_STATUS_GBAS
    for m, f in zip(base_msgs, fixes):
        p = m.pose.pose.position
        assert (p.x, p.y, p.z) == pytest.approx(f[4], abs=5e-5)


def test_emulator_as_a_separate_process_feeds_the_driver(tmp_path):
    """The emulator in its own process (as node tests will run it), read through its --link symlink."""
    import subprocess
    import sys
    link = tmp_path / "gnss0"
    proc = subprocess.Popen([sys.executable, "-m", "mls", "emulate", "gnss", "--format", "nmea", "--rate", "20",
                             "--duration", "3", "--link", str(link)], stdout=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert "GNSS emulator (nmea) on /dev/pts/" in line and str(link) in line
        reader = GnssReader(SerialLink(str(link), timeout_s=0.05).open(), GnssDecoder())
        got = []
        t_end = time.monotonic() + 10
        while len(got) < 10 and time.monotonic() < t_end:
            got += [s for s in reader.poll()[1] if isinstance(s, PositionSolution)]
        assert len(got) >= 10
        steps = {b.t_ns - a.t_ns for a, b in zip(got, got[1:])}
        assert steps == {50_000_000} and all(s.t_ns % 50_000_000 == 0 for s in got)   # the 20 Hz grid, exact
        reader.link.close()
    finally:
        proc.terminate()
        proc.wait(5)
    assert proc.returncode == 0 and not link.is_symlink()   # SIGTERM stops it cleanly, link removed
