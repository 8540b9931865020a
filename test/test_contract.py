"""docs/interfaces.md and mls/contract.py state the same topics, types, frames and layout."""
import re
from pathlib import Path

import numpy as np

from mls import contract

DOC = (Path(__file__).resolve().parent.parent / "docs" / "interfaces.md").read_text()


def _doc_topics() -> dict[str, tuple[str, str]]:
    rows = {}
    for line in DOC.splitlines():
        m = re.match(r"\|\s*`(/[^`]+)`\s*\|\s*([\w/]+)\s*\|\s*([\w\-]+)\s*\|", line)
        if m:
            rows[m.group(1)] = (m.group(2), m.group(3))
    return rows


def test_every_contract_topic_is_documented_with_its_type_and_frame():
    doc = _doc_topics()
    for topic in contract.ALL_TOPICS:
        assert topic.name in doc, f"{topic.name} missing from docs/interfaces.md"
        msgtype, frame = doc[topic.name]
        assert msgtype == topic.msgtype, topic.name
        expected_frame = topic.frame if topic.frame else "-"
        assert frame == expected_frame, f"{topic.name}: doc says {frame}, contract {expected_frame}"


def test_every_documented_topic_is_in_the_contract():
    assert set(_doc_topics()) == set(contract.BY_NAME)


def test_point_layout_matches_the_documented_offsets():
    for name, offset, kind in contract.POINT_FIELDS:
        assert f"`{name}` {kind.replace('f4', 'f32').replace('u2', 'u16')} @{offset}" in DOC
        assert contract.POINT_DTYPE.fields[name][1] == offset
    assert f"point_step {contract.POINT_DTYPE.itemsize}" in DOC


def test_qos_defaults_are_the_documented_ones():
    assert contract.QOS_DEFAULT.depth == 10 and contract.QOS_SENSOR.depth == 50
    assert contract.TF_STATIC.qos.durability is contract.Durability.TRANSIENT_LOCAL
    for t in contract.RAW_TOPICS:
        assert t.qos.reliability is contract.Reliability.RELIABLE
    assert contract.QOS_SENSOR_SUB.reliability is contract.Reliability.BEST_EFFORT


def test_documented_boresight_check_values():
    from mls.frames import boresight_matrix

    r = boresight_matrix(89.53, -0.63, 119.49)
    np.testing.assert_allclose(r @ [1, 0, 0], [-0.4922, 0.8704, 0.0110], atol=1e-4)
    np.testing.assert_allclose(r @ [0, 0, 1], [0.8705, 0.4922, 0.0082], atol=1e-4)
