"""GNSS decoding throughput vs the receivers' real data rates (one core, pure Python).

For each stream (emulator output of a 10 Hz receiver): decode it in 256-byte chunks (a serial
read) through GnssDecoder.feed (framing, checksums, decoding, stamping, solution records) and
report frames/s and bytes/s, the ratio to the device's own rate at 10 Hz (must be >= 50x), and
the ratio to a saturated 115200-baud line (the most a serial port could ever deliver).
Also: to_messages (record -> contract message) per solution, and the real captures.

    .venv/bin/python bench/bench_gnss_decode.py [--epochs 3000]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mls_driver.gnss import GnssDecoder, GnssMessageConfig, to_messages  # noqa: E402
from mls_sim.emulators.gnss import SimSolution, encode, synthetic_solutions  # noqa: E402

RATE_HZ = 10.0
BAUD_BYTES_S = 115200 / 10   # 8N1: 10 bits per byte
REQUIRED = 50.0


def _stream(fmt: str, n: int, binary: bool = False) -> tuple[bytes, int]:
    sims = list(synthetic_solutions(48.7733, 8.9121, 466.7, rate_hz=RATE_HZ, radius_m=20.0,
                                    start_ns=1_765_000_000 * 10 ** 9, duration_s=(n - 1) / RATE_HZ))
    frames = [f for s in sims for f in encode(s, fmt, novatel_binary=binary)]
    return b"".join(frames), len(frames)


def _time_decode(data: bytes, chunk: int = 256, repeat: int = 3) -> tuple[float, int, GnssDecoder]:
    best = float("inf")
    for _ in range(repeat):
        dec = GnssDecoder(reference_ns=1_765_000_000 * 10 ** 9)
        t0 = time.perf_counter()
        n = 0
        for i in range(0, len(data), chunk):
            n += len(dec.feed(data[i:i + chunk]))
        n += len(dec.flush())
        best = min(best, time.perf_counter() - t0)
    return best, n, dec


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--epochs", type=int, default=3000, help="10 Hz epochs per stream (default 3000 = 300 s)")
    args = ap.parse_args()
    rows = [("NMEA GGA+GST+RMC+ZDA+HDT", "nmea", False), ("UBX NAV-PVT+NAV-RELPOSNED v1", "ubx", False),
            ("NovAtel BESTPOSA+HEADING2A", "novatel", False), ("NovAtel BESTPOSB+HEADING2B", "novatel", True)]
    print(f"GNSS decode throughput, one core, {args.epochs} epochs at {RATE_HZ:g} Hz per stream, 256-byte reads")
    print(f"{'stream':32s} {'frames/s':>10s} {'MB/s':>7s} {'device frames/s':>15s} {'device B/s':>10s} "
          f"{'x device':>9s} {'x 115200 bd':>11s}")
    worst = float("inf")
    for name, fmt, binary in rows:
        data, nframes = _stream(fmt, args.epochs, binary)
        dt, nsol, dec = _time_decode(data)
        assert dec.counters.frames == nframes and dec.counters.dropped == 0, dec.counters
        fps, bps = nframes / dt, len(data) / dt
        dev_fps = nframes / args.epochs * RATE_HZ
        dev_bps = len(data) / args.epochs * RATE_HZ
        ratio = fps / dev_fps
        worst = min(worst, ratio)
        print(f"{name:32s} {fps:10.0f} {bps / 1e6:7.2f} {dev_fps:15.0f} {dev_bps:10.0f} {ratio:8.0f}x "
              f"{bps / BAUD_BYTES_S:10.0f}x")

    # stamps: each solution's stamp vs its true epoch (10 Hz grid + a random sub-ms offset per epoch,
    # which NovAtel's ms time tags cannot carry; NMEA and UBX carry it exactly)
    import random
    rng = random.Random(7)
    t0 = 1_765_000_000 * 10 ** 9
    sims = [SimSolution(t0 + k * 100_000_000 + rng.randrange(1_000_000), 48.0, 9.0, 400.0,
                        baseline_enu_m=(0.0, 1.0, 0.0)) for k in range(args.epochs)]
    for name, fmt, binary, quantum in (("NMEA", "nmea", False, 1), ("UBX", "ubx", False, 1),
                                       ("NovAtel", "novatel", True, 1_000_000)):
        dec = GnssDecoder()
        sols = dec.feed(b"".join(f for s in sims for f in encode(s, fmt, novatel_binary=binary))) + dec.flush()
        by_t = {}
        for s in sols:
            by_t.setdefault(type(s).__name__, []).append(s.t_ns)
        errs = [abs(t - (e.t_ns + quantum // 2) // quantum * quantum) for ts in by_t.values()
                for t, e in zip(ts, sims)]
        assert all(len(ts) == len(sims) for ts in by_t.values())
        print(f"stamps {name:8s}: {len(errs)} solutions, max |stamp - epoch| = {max(errs)} ns"
              + ("  (vs the epoch rounded to the format's 1 ms)" if quantum > 1 else "  (vs the true epoch)"))

    # record -> message cost, per solution (the node's other per-epoch work)
    data, _ = _stream("ubx", 500)
    sols = GnssDecoder().feed(data)
    cfg = GnssMessageConfig(baseline_body_m=(0.0, 1.0, 0.0))
    t0 = time.perf_counter()
    nmsg = sum(len(to_messages(s, cfg)) for s in sols)
    dt = time.perf_counter() - t0
    print(f"to_messages: {len(sols) / dt:.0f} solutions/s ({nmsg} messages; device: 20 solutions/s -> "
          f"{len(sols) / dt / 20:.0f}x)")

    cap = Path("/work/shared/data/captures")
    if cap.is_dir():
        files = sorted(cap.glob("*/*.log")) + [cap / "novatel/swri_bestpos_bestvel_psrdop2_first5.bin"]
        blob = b"".join(f.read_bytes() for f in files) * 20
        dt, nsol, dec = _time_decode(blob)
        print(f"real captures x20 ({len(blob)} B, {dec.counters.frames} frames, mixed NMEA/UBX/NovAtel): "
              f"{dec.counters.frames / dt:.0f} frames/s, {len(blob) / dt / 1e6:.2f} MB/s")
    print(f"worst ratio to the device rate: {worst:.0f}x (required >= {REQUIRED:g}x): "
          f"{'OK' if worst >= REQUIRED else 'TOO SLOW'}")
    return 0 if worst >= REQUIRED else 1


if __name__ == "__main__":
    sys.exit(main())
