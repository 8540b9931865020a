"""Offline helpers: the fast /imu/data_raw decoder and the named errors of run_bag."""
import numpy as np
import pytest

from mls import contract
from mls import messages as msgs
from mls.bags import BagWriter, serialize
from mls_fusion.offline import FusionRunError, imu_from_cdr, run_bag


@pytest.mark.parametrize("frame", ["base_link", "", "a_much_longer_frame_name_x"])
def test_imu_cdr_fast_path_matches_the_typestore(frame):
    m = msgs.imu(1_781_234_567_890_123_456, (0.1, -0.2, 0.3), (1.5, -2.5, 9.8), frame_id=frame)
    t, g, a = imu_from_cdr(serialize(m, contract.IMU_RAW.msgtype))
    assert t == 1_781_234_567_890_123_456
    assert np.array_equal(g, [0.1, -0.2, 0.3]) and np.array_equal(a, [1.5, -2.5, 9.8])


def test_run_bag_without_system_names_what_is_missing(tmp_path):
    bag = tmp_path / "empty"
    with BagWriter(bag) as w:
        w.add_topic(contract.IMU_RAW)
        w.write(contract.IMU_RAW.name, 1, msgs.imu(1, (0, 0, 0), (0, 0, 9.8)))
    with pytest.raises(FusionRunError, match="no system configuration"):
        run_bag(bag, progress=False)
