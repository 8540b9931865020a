"""The Hokuyo emulator's bag source and CLI, and the scan driver fed by a bag over TCP."""
import argparse
import math
import socket
import threading
import time

import numpy as np
import pytest

from mls import contract, messages
from mls.bags import BagWriter
from mls_driver.hokuyo.client import HokuyoClient, HokuyoParams
from mls_driver.hokuyo.stamping import ranges_to_m
from mls_sim.emulators import hokuyo as emu_mod


@pytest.fixture
def bag(tmp_path):
    path = tmp_path / "scans"
    rng = np.random.default_rng(2)
    scans = []
    with BagWriter(path) as w:
        w.add_topic(contract.SCAN)
        for i in range(5):
            r = rng.uniform(0.1, 25.0, 1081).astype(np.float32)
            r[::50] = np.nan
            r[7] = np.inf
            r[9] = 0.01        # below range_min
            w.write(contract.SCAN.name, 10**18 + i * 25_000_000, messages.laser_scan(10**18 + i * 25_000_000, r))
            scans.append(r)
    return path, scans


def test_bag_source_converts_metres_to_mm_and_invalid_to_zero(bag):
    path, scans = bag
    src = emu_mod.bag_source(str(path))
    for i, r in enumerate(scans):
        mm, _ = src(i)
        ok = np.isfinite(r) & (r >= 0.023)
        assert np.array_equal(mm[ok], np.round(r[ok].astype(np.float64) * 1000).astype(int))
        assert np.all(mm[~ok] == 0)
    assert np.array_equal(src(5)[0], src(0)[0])       # looped


def test_bag_served_over_tcp_round_trips_to_the_same_metres(bag):
    path, scans = bag
    e = emu_mod.HokuyoEmulator("127.0.0.1", 0, source=emu_mod.bag_source(str(path))).start()
    try:
        c = HokuyoClient(HokuyoParams(ip_address="127.0.0.1", ip_port=e.port))
        c.start()
        raw = c.read_scan()
        c.stop()
    finally:
        e.stop()
    k = next(k for k, t in e.sent if t == raw.timer_raw_ms)
    r = scans[k % 5]
    got = ranges_to_m(raw.ranges_mm)
    ok = np.isfinite(r) & (r >= 0.023)
    assert np.allclose(got[ok], r[ok], atol=0.0006) and np.isnan(got[~ok]).all()


def test_missing_bag_is_a_named_error(tmp_path):
    from mls.errors import MlsError
    with pytest.raises(MlsError, match="no such bag"):
        emu_mod.bag_source(str(tmp_path / "nope"))


def test_cli_arguments_and_run():
    p = argparse.ArgumentParser()
    emu_mod.add_arguments(p)
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    args = p.parse_args(["--port", str(port), "--drift-ppm", "50", "--duration", "1.5"])
    assert args.host == "127.0.0.1" and args.drift_ppm == 50.0 and args.bag is None
    rc = []
    t = threading.Thread(target=lambda: rc.append(emu_mod.run(args)))
    t.start()
    time.sleep(0.3)
    c = HokuyoClient(HokuyoParams(ip_address="127.0.0.1", ip_port=port))
    info = c.start()
    a, b = c.read_scan(), c.read_scan()
    c.stop()
    t.join(5)
    assert rc == [0] and info.pp["MODL"] == "UTM-30LX-EW" and b.timer_ms - a.timer_ms in (24, 25, 26)
    assert emu_mod.__doc__.splitlines()[0].startswith("Emulate a Hokuyo")
