"""The live node's input batching (mls_fusion.live): holding raw messages until an output falls due
changes neither the outputs nor the message after which each one is published."""
import numpy as np
import pytest

sim = pytest.importorskip("mls_sim.simulate")

from mls import contract  # noqa: E402
from mls.bags import open_bag  # noqa: E402
from mls_fusion.filter import FusionFilter  # noqa: E402
from mls_fusion.live import InputBatcher  # noqa: E402
from mls_fusion.offline import event_from_cdr, feed_event  # noqa: E402
from mls_fusion.params import params_from_system  # noqa: E402

TOPICS = [contract.IMU_RAW.name, contract.IMU_MAG.name, contract.GNSS_FIX.name, contract.GNSS_BASELINE.name]


@pytest.fixture(scope="module")
def walk_messages(tmp_path_factory):
    bag = tmp_path_factory.mktemp("batch") / "walk"
    sim.simulate(None, bag, duration_s=23.0, progress=False, truth_points=False)
    from mls.config import parse_system

    with open_bag(bag) as b:
        system = parse_system(b.custom_data[contract.META_SYSTEM])
        msgs = [(t, bytes(m)) for t, _r, m in b.messages(topics=TOPICS, raw=True)]
    return system, msgs


def _run(system, msgs, batched: bool):
    f = FusionFilter(params_from_system(system), system.map_origin)
    batcher = InputBatcher(f, contract.IMU_RAW.name)
    published, bursts = [], 0
    for i, (topic, raw) in enumerate(msgs):
        todo = [(topic, raw)]
        if batched:
            if not batcher.put(topic, raw):
                continue
            todo = batcher.take()
            bursts += 1
        for tp, r in todo:
            ev = event_from_cdr(tp, r, {})
            if ev is not None:
                feed_event(f, ev)
        if topic == contract.IMU_RAW.name:     # the node publishes after IMU messages
            published += [(i, o.t_ns, o.row.tobytes()) for o in f.poll_outputs()]
    for tp, r in batcher.take():                # what is still held at the end
        feed_event(f, event_from_cdr(tp, r, {}))
    return published, bursts, f.statistics()


def test_batched_inputs_give_the_same_outputs_after_the_same_message(walk_messages):
    system, msgs = walk_messages
    direct, _, st_direct = _run(system, msgs, batched=False)
    held, bursts, st_held = _run(system, msgs, batched=True)
    assert len(direct) > 200                 # the filter started and published
    assert held == direct                    # same values, same grid times, after the same message
    assert st_held == st_direct              # and the same counters (gating, late fixes, ZUPTs)
    # one burst per output once running, instead of one per message
    assert bursts < 0.6 * len(msgs), (bursts, len(msgs))


def test_a_stream_without_imu_is_not_held_forever(walk_messages):
    system, _ = walk_messages
    f = FusionFilter(params_from_system(system), system.map_origin)
    b = InputBatcher(f, contract.IMU_RAW.name, max_held=8)
    flushes = [b.put(contract.GNSS_FIX.name, b"\x00\x01\x00\x00") for _ in range(8)]
    assert flushes == [False] * 7 + [True]
    assert len(b.take()) == 8 and len(b) == 0


def test_a_malformed_imu_message_is_handed_over_at_once(walk_messages):
    system, _ = walk_messages
    f = FusionFilter(params_from_system(system), system.map_origin)
    f.initialized = True   # only the malformed bytes may trigger the burst
    b = InputBatcher(f, contract.IMU_RAW.name)
    assert b.put(contract.IMU_RAW.name, b"\x00\x00\x00\x00" + bytes(40))
