"""rosbag2 bags (a directory with metadata.yaml + one MCAP file) written and read with rosbags.

- :class:`BagWriter` writes rosbag2 v9 MCAP bags with the contract's QoS offers and the
  ``custom_data`` entries where tools find the system YAML, calibration and map origin.
- :func:`open_bag` reads a bag directory or a bare ``.mcap``. A bag that a killed writer left
  behind (no metadata.yaml, no MCAP summary, a torn last chunk) is read through mcap's stream
  reader up to the damage; :attr:`Bag.damage` then says what was lost, and nothing raises.
- :func:`recover` rewrites such a bag into a complete one.

Messages are rosbags objects of the ROS 2 Jazzy typestore (``TYPESTORE``); CDR bytes pass
unchanged between these bags and rclpy.
"""
from __future__ import annotations

import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator

from rosbags.interfaces import Qos as RbQos
from rosbags.interfaces import QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from mls import contract
from mls.contract import Durability, Qos, Reliability
from mls.errors import MlsError

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


class BagError(MlsError):
    """A bag cannot be opened, read or written; the message names the bag (and topic)."""


def serialize(msg: Any, msgtype: str) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(msg, msgtype))


def deserialize(raw: bytes | memoryview, msgtype: str) -> Any:
    return TYPESTORE.deserialize_cdr(raw, msgtype)


def rosbags_qos(q: Qos) -> RbQos:
    return RbQos(
        QosHistory.KEEP_LAST, q.depth,
        QosReliability.RELIABLE if q.reliability is Reliability.RELIABLE else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if q.durability is Durability.TRANSIENT_LOCAL else QosDurability.VOLATILE,
        QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False,
    )


class BagWriter:
    """Write a rosbag2 bag directory. Use as a context manager; closing writes metadata.yaml.

    ``custom_data`` values must be text (YAML documents for the mls.* keys).
    """

    def __init__(self, path: str | Path, custom_data: dict[str, str] | None = None,
                 compress: bool = False, overwrite: bool = False) -> None:
        self.path = Path(path)
        if self.path.exists():
            if not overwrite:
                raise BagError(f"{self.path}: already exists (choose another output or remove it)")
            shutil.rmtree(self.path) if self.path.is_dir() else self.path.unlink()
        self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
        if compress:
            from rosbags.rosbag2.enums import CompressionFormat, CompressionMode

            self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._custom = dict(custom_data or {})
        self._conns: dict[str, Any] = {}
        self._open = False
        self.count = 0

    def __enter__(self) -> "BagWriter":
        self.open()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def open(self) -> None:
        try:
            self._writer.open()
        except Exception as exc:  # rosbags raises WriterError / OSError
            raise BagError(f"{self.path}: cannot create bag ({exc})") from None
        for k, v in self._custom.items():
            self._writer.set_custom_data(k, str(v))
        self._open = True

    def set_custom_data(self, key: str, value: str) -> None:
        self._custom[key] = value
        if self._open:
            self._writer.set_custom_data(key, str(value))

    def add_topic(self, topic: str | contract.Topic, msgtype: str | None = None, qos: Qos | None = None) -> None:
        """Register a topic; contract topics bring their own type and QoS."""
        if isinstance(topic, contract.Topic):
            name, msgtype, qos = topic.name, msgtype or topic.msgtype, qos or topic.qos
        else:
            name = topic
            spec = contract.BY_NAME.get(name)
            msgtype = msgtype or (spec.msgtype if spec else None)
            qos = qos or (spec.qos if spec else contract.QOS_DEFAULT)
        if msgtype is None:
            raise BagError(f"{self.path}: topic {name}: no message type given")
        if name in self._conns:
            return
        self._conns[name] = self._writer.add_connection(
            name, msgtype, typestore=TYPESTORE, offered_qos_profiles=[rosbags_qos(qos)])

    def write(self, topic: str, t_ns: int, msg: Any) -> None:
        """Write one message (a rosbags object or CDR bytes) with receive time t_ns."""
        conn = self._conns.get(topic)
        if conn is None:
            self.add_topic(topic)
            conn = self._conns[topic]
        raw = msg if isinstance(msg, (bytes, bytearray, memoryview)) else TYPESTORE.serialize_cdr(msg, conn.msgtype)
        self._writer.write(conn, int(t_ns), raw)
        self.count += 1

    def close(self) -> None:
        if self._open:
            self._open = False
            self._writer.close()


@dataclass
class TopicInfo:
    name: str
    msgtype: str
    count: int
    qos: list = field(default_factory=list)


@dataclass
class Bag:
    """A readable bag: topics, custom_data, and a message iterator that stops at damage."""

    path: Path
    topics: dict[str, TopicInfo]
    custom_data: dict[str, str]
    start_ns: int
    end_ns: int
    damage: str | None = None          # what could not be read, for the user
    _mcap: Path | None = None
    _reader: Any = None

    @property
    def message_count(self) -> int:
        return sum(t.count for t in self.topics.values())

    def messages(self, topics: Iterable[str] | None = None, raw: bool = False,
                 start_ns: int | None = None, stop_ns: int | None = None) -> Iterator[tuple[str, int, Any]]:
        """Yield (topic, receive time ns, message) in receive-time order (storage order when
        salvaged). ``raw`` yields CDR bytes instead of decoded messages."""
        wanted = set(topics) if topics is not None else None
        if self._reader is not None:
            conns = [c for c in self._reader.connections if wanted is None or c.topic in wanted]
            if not conns:
                return
            try:
                for conn, t, data in self._reader.messages(connections=conns, start=start_ns, stop=stop_ns):
                    yield conn.topic, t, (bytes(data) if raw else _decode(data, conn.msgtype, self.path, conn.topic))
            except BagError:
                raise
            except Exception as exc:
                self.damage = f"read stopped early: {exc}"
            return
        for topic, msgtype, t, data in _salvage_stream(self._mcap):
            if wanted is not None and topic not in wanted:
                continue
            if (start_ns is not None and t < start_ns) or (stop_ns is not None and t >= stop_ns):
                continue
            yield topic, t, (bytes(data) if raw else _decode(data, msgtype, self.path, topic))

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def __enter__(self) -> "Bag":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _decode(data: bytes, msgtype: str, path: Path, topic: str) -> Any:
    try:
        return TYPESTORE.deserialize_cdr(data, msgtype)
    except Exception as exc:
        raise BagError(f"{path}: topic {topic}: a message does not decode as {msgtype} ({exc})") from None


def _mcap_file(path: Path) -> Path | None:
    if path.is_file():
        return path
    files = sorted(path.glob("*.mcap"))
    return files[0] if files else None


def open_bag(path: str | Path) -> Bag:
    """Open a rosbag2 directory or a bare .mcap; salvage what a torn bag holds."""
    p = Path(path)
    if not p.exists():
        raise BagError(f"{p}: no such bag")
    try:
        reader = Reader(p)
        reader.open()
        topics = {
            c.topic: TopicInfo(c.topic, c.msgtype, c.msgcount, list(getattr(c.ext, "offered_qos_profiles", []) or []))
            for c in reader.connections
        }
        custom = _custom_data(reader, p)
        return Bag(p, topics, custom, reader.start_time, reader.end_time, None, _mcap_file(p), reader)
    except Exception as exc:
        first_error = str(exc) or type(exc).__name__
    mcap = _mcap_file(p)
    if mcap is None:
        raise BagError(f"{p}: not a bag ({first_error})")
    return _salvaged(p, mcap, first_error)


def _custom_data(reader: Reader, path: Path) -> dict[str, str]:
    meta = getattr(reader.storage, "metadata", None)
    custom = getattr(meta, "custom", None)
    if custom:
        return dict(custom)
    mcap = _mcap_file(path)
    return _mcap_custom_data(mcap) if mcap is not None else {}


def _mcap_custom_data(mcap: Path) -> dict[str, str]:
    """custom_data from the 'rosbag2' metadata record inside an MCAP file (bare .mcap input)."""
    import yaml
    from mcap.reader import make_reader

    try:
        with open(mcap, "rb") as f:
            for rec in make_reader(f).iter_metadata():
                if rec.name == "rosbag2" and "serialized_metadata" in rec.metadata:
                    doc = yaml.safe_load(rec.metadata["serialized_metadata"]) or {}
                    info = doc.get("rosbag2_bagfile_information", doc)
                    return dict(info.get("custom_data") or {})
    except Exception:
        return {}
    return {}


def _salvage_stream(mcap: Path) -> Iterator[tuple[str, str, int, bytes]]:
    """(topic, msgtype, log_time, data) of every complete record, stopping at the first damage."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    with open(mcap, "rb") as f:
        reader = StreamReader(f, record_size_limit=256 * 2**20)
        try:
            for rec in reader.records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec.name
                elif isinstance(rec, Channel):
                    channels[rec.id] = (rec.topic, schemas.get(rec.schema_id, ""))
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    topic, msgtype = channels[rec.channel_id]
                    yield topic, msgtype, rec.log_time, rec.data
        except Exception:
            return


def _salvaged(path: Path, mcap: Path, why: str) -> Bag:
    counts: dict[str, TopicInfo] = {}
    start, end, n = 2**63 - 1, 0, 0
    for topic, msgtype, t, _ in _salvage_stream(mcap):
        info = counts.setdefault(topic, TopicInfo(topic, msgtype, 0))
        info.count += 1
        start, end, n = min(start, t), max(end, t), n + 1
    if n == 0:
        raise BagError(f"{path}: no complete message could be read ({why})")
    custom = _sidecar_custom_data(path)
    damage = f"bag is incomplete ({why}); {n} complete messages were recovered"
    return Bag(path, counts, custom, start, end, damage, mcap, None)


def _sidecar_custom_data(path: Path) -> dict[str, str]:
    """custom_data a recorder wrote beside the MCAP before it could finish (mls_custom_data.yaml)."""
    import yaml

    side = (path if path.is_dir() else path.parent) / "mls_custom_data.yaml"
    if side.is_file():
        try:
            return {str(k): str(v) for k, v in (yaml.safe_load(side.read_text()) or {}).items()}
        except Exception:
            return {}
    return {}


def recover(src: str | Path, dst: str | Path) -> tuple[int, str | None]:
    """Rewrite every complete message of bag ``src`` into a new, complete bag ``dst``.

    Returns (messages written, damage note of the source or None)."""
    bag = open_bag(src)
    with bag, BagWriter(dst, custom_data=bag.custom_data) as out:
        for name, info in bag.topics.items():
            qos = contract.BY_NAME[name].qos if name in contract.BY_NAME else contract.QOS_DEFAULT
            out.add_topic(name, info.msgtype, qos)
        n = 0
        for topic, t, raw in bag.messages(raw=True):
            out.write(topic, t, raw)
            n += 1
    return n, bag.damage
