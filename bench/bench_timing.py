"""Stamp accuracy of the Hokuyo and trigger-bridge drivers, and their decoders' throughput.

Runs the emulator cores and the driver cores in virtual time (20 ppm bridge drift, 1 ms host
jitter, Hokuyo period 30 ppm long), prints the /scan and IMU stamp errors against the emulators'
truth, the hold-over error after 60 s without PPS and the re-lock jump, then the decoding
throughput of each decoder on one core as a multiple of the device's real data rate.

    .venv/bin/python bench/bench_timing.py [--duration 60]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mls_driver.bridge.clock import ClockModel  # noqa: E402
from mls_driver.bridge.protocol import BridgeDecoder, PpsEvent  # noqa: E402
from mls_driver.hokuyo import scip  # noqa: E402
from mls_sim.emulators.bridge import BridgeSim, virtual_rig  # noqa: E402
from mls_sim.emulators.hokuyo import HokuyoDevice, RotationTiming  # noqa: E402

NS = 1_000_000_000


def pct(a: np.ndarray) -> str:
    a = np.abs(a)
    return f"p50 {np.percentile(a, 50) / 1e3:7.3f} us  p99 {np.percentile(a, 99) / 1e3:7.3f} us  " \
           f"max {a.max() / 1e3:7.3f} us  (n={a.size})"


def stamping(duration: float) -> None:
    r = virtual_rig(duration_s=duration, drift_ppm=20.0, host_jitter_s=0.001, hokuyo_drift_ppm=30.0)
    print(f"/scan stamp error (SCS, {duration:.0f} s, 20 ppm, 1 ms host jitter): {pct(r.scan_err_ns)}"
          f"   [limit p99 50 us]")
    print(f"IMU stamp error                                         : {pct(r.imu_err_ns)}   [limit p99 20 us]")
    print(f"  bridge drift estimate {r.clock.drift_ppm:.4f} ppm (true 20), scan period "
          f"{r.stamper.period_s * 1e3:.6f} ms (true {0.025 * (1 + 30e-6) * 1e3:.6f})")
    r = virtual_rig(duration_s=min(duration, 20.0), with_scs=False)
    e = r.scan_err_ns[200:] - 370_000_000
    print(f"/scan fallback without SCS (host timer, vs host-time truth): {pct(e)}")


def holdover(ramp_ppm_s: float) -> None:
    t0 = 1_765_000_000 * NS + 250_000_000
    sim = BridgeSim(t0, drift_ppm=20.0, drift_rate_ppm_s=ramp_ppm_s,
                    pps_dropouts=[(t0 + 60 * NS, t0 + 120 * NS)])
    clock, dec = ClockModel(), BridgeDecoder()
    err_end = sigma_end = jump = err_before = None
    for raw, tr in sim.frames_until(t0 + 125 * NS):
        for ev in dec.feed(raw):
            clock.note_ticks(ev.ticks)
            if isinstance(ev, PpsEvent):
                before = clock.ticks_to_time_ns(ev.ticks) if clock.usable else None
                res = clock.update_pps(ev)
                if jump is None and tr.t_ns >= t0 + 120 * NS and res in ("accepted", "reset"):
                    jump, err_before = clock.ticks_to_time_ns(ev.ticks) - before, before - tr.t_ns
            elif tr.kind == "imu" and t0 + 119 * NS < tr.t_ns < t0 + 120 * NS:
                err_end = clock.ticks_to_time_ns(ev.ticks) - tr.t_ns
                sigma_end = clock.uncertainty_ns(ev.ticks)
    print(f"hold-over 60 s, drift 20 ppm + {ramp_ppm_s} ppm/s: error {err_end / 1e3:8.3f} us "
          f"(published 1-sigma {sigma_end / 1e3:.3f} us) [limit 20 us; untracked drift: 1200 us]; "
          f"re-lock jump {jump / 1e3:.3f} us for an error of {err_before / 1e3:.3f} us")


def rate(fn, nbytes: int, min_s: float = 1.0) -> float:
    n, t_start = 0, time.perf_counter()
    while True:
        fn()
        n += 1
        dt = time.perf_counter() - t_start
        if dt > min_s:
            return n * nbytes / dt


def throughput() -> None:
    timing = RotationTiming()
    for intensity in (False, True):
        dev = HokuyoDevice(timing)
        cmd = scip.md_command(0, 1080, 1, 0, 0, intensity)
        dev.handle(cmd, 0)
        stream = b"".join(dev.scan_response()[0] for _ in range(40))       # one second of scans
        real = len(stream)                                                  # bytes per second at 40 Hz

        def decode():
            sp = scip.ResponseSplitter()
            for r in sp.feed(stream):
                scip.decode_stream_scan(r, cmd, intensity, 1081)
        bps = rate(decode, len(stream))
        print(f"SCIP {'ME' if intensity else 'MD'} decoder: {bps / 1e6:7.2f} MB/s = {bps / real:6.1f} x the "
              f"sensor's {real / 1e3:.0f} kB/s  [need >= 50 x]")
    t0 = 1_765_000_000 * NS
    sim = BridgeSim(t0, drift_ppm=20.0)
    frames = sim.frames_until(t0 + 10 * NS)
    stream = b"".join(f for f, _ in frames)
    real = len(stream) / 10.0

    def decode_bridge():
        d = BridgeDecoder()
        for i in range(0, len(stream), 4096):
            d.feed(stream[i:i + 4096])
    bps = rate(decode_bridge, len(stream))
    print(f"bridge decoder: {bps / 1e6:7.2f} MB/s = {bps / real:6.1f} x the bridge's {real / 1e3:.1f} kB/s "
          f"({len(frames) / 10:.0f} frames/s)  [need >= 50 x]")


def live(seconds: float) -> None:
    """Both emulators on real links (Hokuyo TCP on loopback, bridge on a pty read with pyserial)."""
    import threading

    from mls_driver.bridge.pipeline import BridgeGone, BridgeLink, BridgeProcessor
    from mls_driver.hokuyo.client import HokuyoClient, HokuyoParams
    from mls_driver.hokuyo.stamping import ScanStamper
    from mls_sim.emulators.bridge import BridgeEmulator
    from mls_sim.emulators.hokuyo import HokuyoEmulator

    now = time.time_ns()
    timing = RotationTiming(drift_ppm=30.0, scs_phase_s=0.003125, boot_ns=now)
    bridge = BridgeEmulator(BridgeSim(now, timing, drift_ppm=20.0)).start()
    hok = HokuyoEmulator("127.0.0.1", 0, timing).start()
    params = HokuyoParams(ip_address="127.0.0.1", ip_port=hok.port)
    stamper, proc = ScanStamper(scs_phase_s=0.003125), BridgeProcessor()
    lock, stop = threading.Lock(), threading.Event()
    imu_stamps = []

    def read_bridge():
        link = BridgeLink(bridge.port).open()
        while not stop.is_set():
            try:
                data = link.read()
            except BridgeGone:
                return
            for o in proc.feed(data, time.time_ns()):
                if o.topic == "/time/scs":
                    with lock:
                        stamper.add_scs(o.msg.time_ref.sec * NS + o.msg.time_ref.nanosec, o.event.rotation, o.stamp_ns)
                elif o.topic == "/imu/data_raw":
                    imu_stamps.append((o.event.ticks, o.stamp_ns))
    th = threading.Thread(target=read_bridge, daemon=True)
    th.start()
    client = HokuyoClient(params)
    errs = []
    t_cpu = time.process_time()
    try:
        client.start()
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            raw = client.read_scan()
            with lock:
                stamp, mode = stamper.stamp(raw)
            if proc.clock.usable and mode == "scs":
                k = next(k for k, t in reversed(hok.sent) if t == raw.timer_raw_ms)
                errs.append(stamp - timing.step_time_ns(k, raw.first_step))
        client.stop()
    finally:
        stop.set()
        hok.stop()
        bridge.stop()
        th.join(2)
    cpu = time.process_time() - t_cpu
    truth = {t.ticks: t.t_ns for t in bridge.truth if t.kind == "imu"}
    ie = np.array([s - truth[k] for k, s in imu_stamps if k in truth], float)
    print(f"live (TCP + pty, {seconds:.0f} s): /scan stamp error {pct(np.asarray(errs[5:], float))}")
    print(f"live IMU stamp error (causal, as published)   : {pct(ie)}")
    print(f"  "
          f"link drops {client.counters['link_drops']}, decoder {proc.decoder.counters['frames']} frames, "
          f"CPU {100 * cpu / seconds:.0f} % of one core for both drivers and emulators")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="virtual seconds of the stamping run")
    ap.add_argument("--live", type=float, default=10.0, help="seconds of the real-link run (0 = skip)")
    a = ap.parse_args()
    stamping(a.duration)
    holdover(0.0)
    holdover(0.002)
    throughput()
    if a.live > 0:
        live(a.live)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
