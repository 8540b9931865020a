"""Both emulators on real links (Hokuyo over TCP, bridge over a pty) sharing one rotation timing:
the scans' stamps from their SCS edges against the emulators' truth; config from system.yaml."""
import threading
import time

import numpy as np

from mls.config import default_system_path, load_system
from mls_driver.bridge.pipeline import BridgeGone, BridgeLink, BridgeProcessor
from mls_driver.hokuyo.client import HokuyoClient, HokuyoParams
from mls_driver.hokuyo.stamping import MODE_HOST_TIMER, MODE_SCS, ScanStamper, build_scan
from mls_sim.emulators.bridge import BridgeEmulator, BridgeSim
from mls_sim.emulators.hokuyo import HokuyoEmulator, RotationTiming

NS = 1_000_000_000


def test_scans_stamped_from_scs_over_real_links():
    cfg = load_system(default_system_path())
    while time.time_ns() % NS < 900_000_000:      # two PPS soon after the start
        time.sleep(0.01)
    now = time.time_ns()
    timing = RotationTiming(drift_ppm=25.0, scs_phase_s=float(cfg["hokuyo"]["scs_phase_s"]), boot_ns=now - 5 * NS)
    bridge = BridgeEmulator(BridgeSim(now, timing, drift_ppm=20.0)).start()
    hok = HokuyoEmulator("127.0.0.1", 0, timing).start()
    params = HokuyoParams(ip_address="127.0.0.1", ip_port=hok.port)
    stamper = ScanStamper.from_config(cfg, params)
    proc = BridgeProcessor.from_config(cfg)
    lock = threading.Lock()
    stop = threading.Event()

    def read_bridge():
        link = BridgeLink(bridge.port).open()
        while not stop.is_set():
            try:
                data = link.read()
            except BridgeGone:
                return
            host = time.time_ns()
            for o in proc.feed(data, host):
                if o.topic == "/time/scs":
                    with lock:
                        stamper.add_scs(o.msg.time_ref.sec * NS + o.msg.time_ref.nanosec, o.event.rotation,
                                        o.stamp_ns)
    th = threading.Thread(target=read_bridge, daemon=True)
    th.start()
    client = HokuyoClient(params)
    errs, modes = [], []
    try:
        client.start()
        t_end = time.monotonic() + 10.0          # until 40 stamped scans (a loaded machine is slower)
        while time.monotonic() < t_end and len(errs) < 40:
            raw = client.read_scan()
            with lock:
                stamp, mode = stamper.stamp(raw)
            if proc.clock.usable:
                k = next(k for k, t in reversed(hok.sent) if t == raw.timer_raw_ms)
                errs.append(stamp - timing.step_time_ns(k, raw.first_step))
                modes.append(mode)
                msg = build_scan(raw, stamp, params, stamper.period_s)
        client.stop()
    finally:
        stop.set()
        hok.stop()
        bridge.stop()
        th.join(2)
    errs, modes = np.abs(np.asarray(errs, float)), np.asarray(modes)
    # until the bridge's first SCS edge after its lock the scans are host-timer stamped (hundreds of
    # µs off, for as many scans as a loaded machine takes); from the first paired scan on, every scan
    # is paired, and those are what this test measures
    first = int(np.argmax(modes == MODE_SCS))
    assert modes[first] == MODE_SCS and np.all(modes[first:] != MODE_HOST_TIMER), list(modes)
    paired = errs[modes == MODE_SCS]
    assert paired.size > 20 and modes[-1] == MODE_SCS
    assert np.percentile(paired, 99) < 50_000
    assert msg.header.frame_id == "laser" and len(msg.ranges) == 1081
