"""ADIS16488 / HMC5883L conversion (data-sheet scale factors), mounting, IMU stamping against truth."""
import math

import numpy as np
import pytest

from mls_driver.bridge.clock import ClockModel
from mls_driver.bridge.imu import ImuConverter, MagConverter, encode_hmc
from mls_driver.bridge.pipeline import BridgeProcessor
from mls_driver.bridge.protocol import BridgeDecoder, BridgeEncoder, ImuRawEvent, MagRawEvent
from mls_sim.emulators.bridge import BridgeSim, virtual_rig

NS = 1_000_000_000


def _clock():
    c = ClockModel()
    for i in range(5):
        c.update_pps(i * c.tick_hz, 2000 * 604800 + i)
    return c


def test_adis_scale_factors_from_register_words():
    c = _clock()
    conv = ImuConverter(rate_hz=200.0)
    # OUT word = 1 (LOW 0): 0.02 deg/s gyro, 0.8 mg accel; delta angle OUT=1: 720/2^15 deg over 5 ms
    ev = ImuRawEvent(2 * c.tick_hz, 1, 0, 100, (1 << 16, 0, -(1 << 16)), (0, 1 << 16, 0),
                     (1 << 16, 0, 0), (0, 0, 1 << 16))
    s = conv.convert(ev, c)
    assert s.gyro_inst[0] == pytest.approx(math.radians(0.02)) and s.gyro_inst[2] == pytest.approx(-math.radians(0.02))
    assert s.accel_inst[1] == pytest.approx(0.8e-3 * 9.80665)
    assert s.gyro[0] == pytest.approx(math.radians(720 / 2 ** 15) / 0.005)
    assert s.accel[2] == pytest.approx((200 / 2 ** 15) / 0.005)
    assert s.temp_c == pytest.approx(25 + 100 * 0.00565)
    assert s.dt_s == pytest.approx(0.005)


def test_mean_rate_uses_the_measured_interval_and_stamps_its_end():
    c = _clock()
    conv = ImuConverter(rate_hz=200.0, latency_s=0.001)
    t1 = 3 * c.tick_hz
    conv.convert(ImuRawEvent(t1, 10, 0, 0, (0,) * 3, (0,) * 3, (0,) * 3, (0,) * 3), c)
    d = int(0.0051 * c.tick_hz)        # a 5.1 ms interval
    s = conv.convert(ImuRawEvent(t1 + d, 11, 0, 0, (0,) * 3, (0,) * 3, (1 << 20, 0, 0), (0,) * 3), c)
    assert s.dt_s == pytest.approx(0.0051, rel=1e-6)
    assert s.gyro[0] == pytest.approx(math.radians((1 << 20) * 720 / 2 ** 31) / 0.0051, rel=1e-6)
    assert s.stamp_ns == c.ticks_to_time_ns(t1 + d) - 1_000_000


def test_mounting_rotation_into_base_link():
    c = _clock()
    conv = ImuConverter(mounting_rpy_deg=(0, 0, 90))     # sensor x points along base_link y
    ev = ImuRawEvent(c.tick_hz, 1, 0, 0, (0,) * 3, (0,) * 3, (1 << 24, 0, 0), (0, 0, 1 << 24))
    s = conv.convert(ev, c)
    assert abs(s.gyro[0]) < 1e-12 and s.gyro[1] > 0 and s.accel[2] > 0
    mag = MagConverter(mounting_rpy_deg=(180, 0, 0))     # upside down: z flips, y flips
    _, f = mag.convert(MagRawEvent(c.tick_hz, 0, 1090, 1090, 1, 1), c)
    assert f == pytest.approx([0, -1e-4, -1e-4])


def test_hmc5883l_gain_byte_order_and_overflow():
    c = _clock()
    enc = BridgeEncoder()
    raw = enc.mag(c.tick_hz, 1370, -685, 2047, 1, 0)     # x, y, z at gain code 0 (1370 LSB/G)
    ev = BridgeDecoder().feed(raw)[0]
    _, f = MagConverter().convert(ev, c)
    assert f == pytest.approx([1e-4, -0.5e-4, 2047 / 1370 * 1e-4])
    conv = MagConverter()
    assert conv.convert(MagRawEvent(c.tick_hz, -4096, 0, 0, 1, 1), c) is None and conv.counters["overflows"] == 1
    assert encode_hmc([1e-4, 0, -2e-4], 1) == (1090, 0, -4096)     # -2180 counts is outside -2048..2047


@pytest.fixture(scope="module")
def rig():
    return virtual_rig(duration_s=20.0, drift_ppm=20.0, host_jitter_s=0.001)


def test_imu_stamps_within_20us_p99(rig):
    err = np.abs(rig.imu_err_ns)
    assert err.size > 3000
    assert np.percentile(err, 99) < 20_000


def test_processor_outputs_contract_messages_matching_truth():
    sim = BridgeSim(1_765_000_000 * NS + 100_000_000, drift_ppm=20.0)
    proc = BridgeProcessor(imu_latency_s=0.0)
    outs, truth, imu_by_seq = [], {}, {}
    for raw, tr in sim.frames_until(sim.t + 6 * NS):
        truth[(tr.kind, tr.ticks)] = tr
        if tr.kind == "imu":
            imu_by_seq[tr.data["seq"]] = tr
        outs += proc.feed(raw, tr.t_ns + 1_000_000)
    topics = {o.topic for o in outs}
    assert topics == {"/imu/data_raw", "/imu/mag", "/time/pps", "/time/scs"}
    imu = [o for o in outs if o.topic == "/imu/data_raw"]
    for o in imu[-50:]:
        tr = imu_by_seq[o.event.seq_cnt]
        assert abs(o.stamp_ns - tr.t_ns) < 2000
        got = [o.msg.angular_velocity.x, o.msg.angular_velocity.y, o.msg.angular_velocity.z]
        assert got == pytest.approx(tr.data["gyro"], abs=1e-5)
        acc = [o.msg.linear_acceleration.x, o.msg.linear_acceleration.y, o.msg.linear_acceleration.z]
        assert acc == pytest.approx(tr.data["accel"], abs=1e-4)
        assert o.msg.orientation_covariance[0] == -1
    scs = [o for o in outs if o.topic == "/time/scs"]
    for o in scs[-10:]:
        tr = truth[("scs", o.event.ticks)]
        t_ref = o.msg.time_ref.sec * NS + o.msg.time_ref.nanosec
        assert abs(t_ref - tr.t_ns) < 2000 and o.msg.source == f"scs:{tr.data['rotation']}"
    d = proc.diagnostics()
    assert d["lock state"] == "locked" and float(d["drift ppm"]) == pytest.approx(20, abs=0.5)


def test_simulator_motion_source_and_corruption_on_request():
    t0 = 1_765_000_000 * NS

    def motion(a_ns, b_ns):          # a constant yaw rate and a level, still sensor
        return (0.0, 0.0, 0.25), (0.0, 0.0, 9.80665)
    sim = BridgeSim(t0, motion=motion, mag_field_t=lambda t: (1e-5, 0.0, -4e-5))
    proc = BridgeProcessor()
    outs = []
    for raw, tr in sim.frames_until(t0 + 3 * NS):
        outs += proc.feed(raw, tr.t_ns)
    sim.corrupt_next(3)
    for raw, tr in sim.frames_until(t0 + 3 * NS + 100_000_000):
        outs += proc.feed(raw, tr.t_ns)
    imu = [o for o in outs if o.topic == "/imu/data_raw"]
    assert imu and all(abs(o.msg.angular_velocity.z - 0.25) < 2e-5 for o in imu)
    assert all(abs(o.msg.linear_acceleration.z - 9.80665) < 5e-4 for o in imu)
    mag = [o for o in outs if o.topic == "/imu/mag"][-1].msg.magnetic_field
    assert (mag.x, mag.z) == pytest.approx((1e-5, -4e-5), abs=1e-7)
    c = proc.decoder.counters
    assert sim.corrupted == 3 and c["bad_crc"] + c["bad_length"] + c["unknown_type"] >= 2
