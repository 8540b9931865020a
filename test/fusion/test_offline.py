"""Offline helpers: the fast /imu/data_raw and /imu/mag decoders and the named errors of run_bag."""
import numpy as np
import pytest

from mls import contract
from mls import messages as msgs
from mls.bags import BagWriter, serialize
from mls_fusion.offline import FusionRunError, event_from_cdr, imu_from_cdr, mag_from_cdr, run_bag


@pytest.mark.parametrize("frame", ["base_link", "", "a_much_longer_frame_name_x"])
def test_imu_cdr_fast_path_matches_the_typestore(frame):
    m = msgs.imu(1_781_234_567_890_123_456, (0.1, -0.2, 0.3), (1.5, -2.5, 9.8), frame_id=frame)
    t, g, a = imu_from_cdr(serialize(m, contract.IMU_RAW.msgtype))
    assert t == 1_781_234_567_890_123_456
    assert np.array_equal(g, [0.1, -0.2, 0.3]) and np.array_equal(a, [1.5, -2.5, 9.8])


@pytest.mark.parametrize("frame", ["imu", "", "a_much_longer_frame_name_xyz"])
def test_mag_cdr_fast_path_matches_the_typestore(frame):
    m = msgs.magnetic_field(1_781_234_567_890_123_456, (2.1e-5, -3.5e-6, -4.2e-5), (1e-14, 1e-14, 1e-14),
                            frame_id=frame)
    t, f = mag_from_cdr(serialize(m, contract.IMU_MAG.msgtype))
    assert t == 1_781_234_567_890_123_456 and np.array_equal(f, [2.1e-5, -3.5e-6, -4.2e-5])


def test_truncated_or_big_endian_inputs_are_counted_not_raised():
    raw = serialize(msgs.imu(5, (0.1, 0.2, 0.3), (0, 0, 9.8)), contract.IMU_RAW.msgtype)
    bad: dict = {}
    assert event_from_cdr(contract.IMU_RAW.name, raw[:60], bad) is None
    assert event_from_cdr(contract.IMU_MAG.name, b"\x00\x00\x00\x00" + raw[4:20], bad) is None
    assert bad == {f"{contract.IMU_RAW.name}_undecodable": 1, f"{contract.IMU_MAG.name}_undecodable": 1}


def test_run_bag_without_system_names_what_is_missing(tmp_path):
    bag = tmp_path / "empty"
    with BagWriter(bag) as w:
        w.add_topic(contract.IMU_RAW)
        w.write(contract.IMU_RAW.name, 1, msgs.imu(1, (0, 0, 0), (0, 0, 9.8)))
    with pytest.raises(FusionRunError, match="no system configuration"):
        run_bag(bag, progress=False)


def test_diagnostics_report_state_ages_and_counters():
    import numpy as np
    from scipy.spatial.transform import Rotation

    from mls_fusion.diagnostics import LEVEL_ERROR, LEVEL_OK, LEVEL_WARN, diagnostic_status
    from mls_fusion.filter import FusionFilter
    from synth import H_M, LAT_DEG, LON_DEG, T0_NS, static_imu

    f = FusionFilter()
    assert diagnostic_status(f, T0_NS)[0] == LEVEL_ERROR
    t, g, a = static_imu(Rotation.identity(), 1.0, 200.0)
    f.add_imu(T0_NS, g[0], a[0])
    f.initialize(T0_NS, LAT_DEG, LON_DEG, H_M, np.zeros(3), Rotation.identity())
    f.add_imu_batch(t, g, a)
    f.add_gnss(t[-1] - 20_000_000, LAT_DEG, LON_DEG, H_M, np.eye(3) * 1e-4)
    level, msg, vals = diagnostic_status(f, int(t[-1]))
    assert level == LEVEL_OK and vals["imu_age_s"] == "0.000" and vals["gnss_age_s"] == "0.020"
    assert vals["baseline_age_s"] == "never" and int(vals["imu_used"]) == len(t)
    level, msg, _ = diagnostic_status(f, int(t[-1]) + 3_000_000_000)
    assert level == LEVEL_WARN and msg.startswith("no ")
