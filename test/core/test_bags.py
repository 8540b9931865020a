"""Bag round trips, custom data, bare .mcap input, and salvage of a torn bag."""
import numpy as np
import pytest

from mls import bags, contract
from mls import messages as M


def _write(path, n=400):
    meta = {contract.META_MAP_ORIGIN: "lat_deg: 50.7\nlon_deg: 7.1\nh_m: 100.0\n"}
    with bags.BagWriter(path, custom_data=meta) as w:
        w.add_topic(contract.SCAN)
        w.add_topic(contract.IMU_RAW)
        for i in range(n):
            t = 1_700_000_000_000_000_000 + i * 25_000_000
            w.write("/scan", t, M.laser_scan(t, np.full(1081, i, np.float32)))
            w.write("/imu/data_raw", t + 1, M.imu(t, [0, 0, i], [0, 0, 9.81]))
    return meta


def test_round_trip_keeps_values_order_and_custom_data(tmp_path):
    meta = _write(tmp_path / "b", 50)
    with bags.open_bag(tmp_path / "b") as bag:
        assert bag.damage is None
        assert bag.topics["/scan"].count == 50 and bag.topics["/imu/data_raw"].msgtype == "sensor_msgs/msg/Imu"
        assert bag.custom_data == meta
        scans = [(t, m) for topic, t, m in bag.messages(topics=["/scan"])]
    assert [float(m.ranges[0]) for _, m in scans] == list(range(50))
    assert all(t == M.stamp_ns(m) for t, m in scans)


def test_bare_mcap_reads_with_custom_data(tmp_path):
    meta = _write(tmp_path / "b", 10)
    mcap = next((tmp_path / "b").glob("*.mcap"))
    with bags.open_bag(mcap) as bag:
        assert bag.message_count == 20
        assert bag.custom_data == meta


def test_torn_bag_is_salvaged_up_to_the_damage(tmp_path):
    _write(tmp_path / "b", 400)  # ~3.5 MB: several 1 MiB chunks
    mcap = next((tmp_path / "b").glob("*.mcap"))
    (tmp_path / "b" / "metadata.yaml").unlink()
    data = mcap.read_bytes()
    mcap.write_bytes(data[: int(len(data) * 0.8)])
    bag = bags.open_bag(tmp_path / "b")
    assert bag.damage and "incomplete" in bag.damage
    got = list(bag.messages(topics=["/scan"]))
    assert 100 < len(got) < 400
    values = [float(m.ranges[0]) for _, _, m in got]
    assert values == list(range(len(values)))  # a prefix, in order, nothing invented


def test_recover_writes_a_complete_bag(tmp_path):
    _write(tmp_path / "b", 400)
    (tmp_path / "b" / "metadata.yaml").unlink()
    mcap = next((tmp_path / "b").glob("*.mcap"))
    mcap.write_bytes(mcap.read_bytes()[:-5000])
    n, damage = bags.recover(tmp_path / "b", tmp_path / "fixed")
    assert damage and n > 0
    with bags.open_bag(tmp_path / "fixed") as fixed:
        assert fixed.damage is None and fixed.message_count == n


def test_missing_and_non_bags_are_named_errors(tmp_path):
    with pytest.raises(bags.BagError, match="no such bag"):
        bags.open_bag(tmp_path / "nope")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x.mcap").write_bytes(b"not an mcap at all")
    with pytest.raises(bags.BagError, match="junk"):
        bags.open_bag(tmp_path / "junk")
    _write(tmp_path / "b", 3)
    with pytest.raises(bags.BagError, match="already exists"):
        bags.BagWriter(tmp_path / "b")
