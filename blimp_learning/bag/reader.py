"""Open, validate and decode recorded runs (rosbag2 MCAP directories or bare .mcap files).

No rclpy. Two levels:

* ``open_bag(path) -> Bag``: validates the path and scans the MCAP file(s) once, keeping the
  serialized messages in the order they were recorded. A file cut short (recorder killed, disk
  full) is read up to its last complete record, and ``Bag.recovery`` says what was recovered.
* ``read_run(path_or_bag) -> Run``: the contract topics (DESIGN.md section 3) decoded into
  numpy arrays, for offline evaluation (transitions, learning curves) without a ROS graph.

Every problem with the input is a ``BagError`` whose message is one line naming the path.
"""
import logging
import struct
from collections import defaultdict
from dataclasses import dataclass, field
from io import BufferedReader
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np
import yaml
from mcap.records import Channel, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import parse_qos

from blimp_learning import msgs
from blimp_learning.bag.contract import CLOCK, COMMAND, CONTRACT, DIAGNOSTICS, JACOBIANS, STATE, TARGET
from blimp_learning.bag.writer import TYPESTORE

LOG = logging.getLogger(__name__)
MCAP_MAGIC = b'\x89MCAP0\r\n'


class BagError(Exception):
    """A bag that cannot be used; the message is one line naming the bag and the reason."""


@dataclass
class Topic:
    """A recorded topic: type, number of messages read, and the QoS its publishers offered."""

    name: str
    msgtype: str
    count: int
    qos: List[Qos]
    encoding: str = 'cdr'


@dataclass
class BagMessage:
    """One serialized message: topic, type, bag timestamp [ns] and CDR bytes."""

    topic: str
    msgtype: str
    timestamp: int
    data: bytes


class _Truncated(Exception):
    pass


class _StrictFile:
    """Read-only file wrapper that raises ``_Truncated`` on a short read and counts bytes."""

    def __init__(self, raw: BufferedReader):
        self.raw, self.pos = raw, 0

    def read(self, n: int = -1) -> bytes:
        data = self.raw.read(n)
        if n is not None and 0 <= n != len(data):
            raise _Truncated()
        self.pos += len(data)
        return data


class Bag:
    """A scanned bag: ``topics``, ``messages()``, ``recovery`` (None if the bag was closed).

    Messages are kept in recording order (the order the recorder received them), which is the
    order a replay must reproduce; timestamps are the recorder's clock (sim time in sim runs).
    """

    def __init__(self, path: Path, files: List[Path], metadata: Optional[dict]):
        self.path, self.files, self.metadata = path, files, metadata
        self.topics: Dict[str, Topic] = {}
        self.recovery: Optional[str] = None
        self._names: List[str] = []          # connection index -> topic
        self._index = np.zeros(0, np.int32)  # per message: connection index
        self.timestamps = np.zeros(0, np.int64)
        self._data: List[bytes] = []

    def __len__(self) -> int:
        return len(self._data)

    @property
    def start_ns(self) -> int:
        """Earliest bag timestamp [ns] (0 for an empty bag)."""
        return int(self.timestamps.min()) if len(self) else 0

    def messages(self, topics: Optional[Sequence[str]] = None) -> Iterator[BagMessage]:
        """Serialized messages in recording order, optionally only of ``topics``."""
        wanted = None if topics is None else set(topics)
        for k, data in enumerate(self._data):
            name = self._names[self._index[k]]
            if wanted is None or name in wanted:
                yield BagMessage(name, self.topics[name].msgtype, int(self.timestamps[k]), data)

    def raw(self, topic: str) -> Tuple[np.ndarray, List[bytes]]:
        """(timestamps [ns] (N,), CDR bytes list) of one topic, in recording order."""
        if topic not in self.topics:
            return np.zeros(0, np.int64), []
        ci = self._names.index(topic)
        sel = np.flatnonzero(self._index == ci)
        return self.timestamps[sel], [self._data[k] for k in sel]

    def decode(self, msg: BagMessage):
        """The message as a rosbags dataclass (fields named as in the .msg)."""
        return TYPESTORE.deserialize_cdr(msg.data, msg.msgtype)


def open_bag(path: Union[str, Path]) -> Bag:
    """Validate ``path`` (bag directory, its metadata.yaml, or a bare .mcap) and scan it.

    Raises BagError for: a missing path; a folder with neither metadata.yaml nor .mcap;
    broken metadata.yaml; non-MCAP storage; a file that is not MCAP or not the ros2 profile;
    a file with no complete record. A truncated file is not an error: the readable prefix is
    kept and ``Bag.recovery`` (also logged as a warning) says how much.
    """
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: no such bag (file or directory not found)')
    if path.is_file() and path.name == 'metadata.yaml':
        path = path.parent
    notes = []
    metadata = None
    if path.is_dir():
        meta_path = path / 'metadata.yaml'
        if meta_path.is_file():
            metadata = _read_metadata(meta_path)
            files = [path / name for name in metadata.get('relative_file_paths') or []]
            missing = [f.name for f in files if not f.is_file()]
            if not files or missing:
                raise BagError(f'{path}: metadata.yaml lists missing storage file(s) '
                               f'{", ".join(missing) or "(none listed)"}')
        else:
            files = sorted(path.glob('*.mcap'))
            if not files:
                raise BagError(f'{path} is not a bag: no metadata.yaml and no .mcap file in it')
            notes.append('no metadata.yaml (the recorder did not close the bag)')
    else:
        files = [path]
    bag = Bag(path, files, metadata)
    _scan(bag, notes)
    if notes:
        last = bag.timestamps.max() if len(bag) else None
        span = (f' up to t={last * 1e-9:.3f} s' if last is not None else '')
        bag.recovery = (f'{path}: recovered {len(bag)} messages{span}; ' + '; '.join(notes))
        LOG.warning(bag.recovery)
    return bag


def _read_metadata(meta_path: Path) -> dict:
    try:
        doc = yaml.safe_load(meta_path.read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BagError(f'{meta_path}: unreadable metadata.yaml ({type(exc).__name__})') from None
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f'{meta_path}: not rosbag2 metadata (no rosbag2_bagfile_information)')
    storage = info.get('storage_identifier')
    if storage != 'mcap':
        raise BagError(f'{meta_path.parent}: storage {storage!r} is not supported, only mcap')
    return info


def _scan(bag: Bag, notes: List[str]) -> None:
    """Read every record of the bag's files; stop a file at its first incomplete record."""
    times: List[int] = []
    index: List[int] = []
    for file in bag.files:
        schemas: Dict[int, str] = {}
        channels: Dict[int, int] = {}   # channel id -> connection index
        try:
            raw = file.open('rb')
        except OSError as exc:
            raise BagError(f'{file}: cannot open ({exc.strerror})') from None
        with raw:
            head = raw.read(len(MCAP_MAGIC))
            if not head:
                raise BagError(f'{file} is empty: the recorder stopped before writing any data')
            if head != MCAP_MAGIC:
                raise BagError(f'{file} is not an MCAP file (bad magic bytes)')
            raw.seek(0)
            strict = _StrictFile(raw)
            good, complete = 0, False
            try:
                for record in StreamReader(strict, record_size_limit=2**31).records:
                    if isinstance(record, Message):
                        ci = channels.get(record.channel_id)
                        if ci is None:
                            raise BagError(f'{file}: message on unknown channel {record.channel_id}')
                        times.append(record.log_time)
                        index.append(ci)
                        bag._data.append(record.data)
                    elif isinstance(record, Channel):
                        channels[record.id] = _add_channel(bag, file, record, schemas)
                    elif isinstance(record, Schema):
                        schemas[record.id] = record.name
                    elif isinstance(record, Header) and record.profile != 'ros2':
                        raise BagError(f'{file}: MCAP profile {record.profile!r}, expected ros2')
                    elif isinstance(record, Footer):
                        complete = True
                    good = strict.pos
            except BagError:
                raise
            except _Truncated:
                pass
            except Exception as exc:  # noqa: BLE001 -- any undecodable record ends the readable part
                notes.append(f'{file.name}: unreadable record after byte {good} ({type(exc).__name__})')
            if not complete:
                size = file.stat().st_size
                if good == 0:
                    raise BagError(f'{file}: no complete MCAP record (file cut after {size} bytes)')
                notes.append(f'{file.name} was not closed: kept the first {good} of {size} bytes '
                             f'(up to the last complete chunk)')
    bag.timestamps = np.asarray(times, dtype=np.int64)
    bag._index = np.asarray(index, dtype=np.int32)
    counts = np.bincount(bag._index, minlength=len(bag._names))
    for ci, name in enumerate(bag._names):
        bag.topics[name].count = int(counts[ci])


def _add_channel(bag: Bag, file: Path, channel: Channel, schemas: Dict[int, str]) -> int:
    msgtype = schemas.get(channel.schema_id)
    if msgtype is None:
        raise BagError(f'{file}: channel {channel.topic} has no schema')
    if channel.message_encoding != 'cdr':
        raise BagError(f'{file}: topic {channel.topic} is encoded {channel.message_encoding!r}, '
                       f'expected cdr')
    if channel.topic in bag.topics:
        if bag.topics[channel.topic].msgtype != msgtype:
            raise BagError(f'{file}: topic {channel.topic} recorded with two types')
        return bag._names.index(channel.topic)
    try:
        qos = parse_qos(channel.metadata.get('offered_qos_profiles', ''))
    except Exception:  # noqa: BLE001 -- unparsable QoS falls back to defaults, as rosbag2 does
        qos = []
    bag.topics[channel.topic] = Topic(channel.topic, msgtype, 0, qos, channel.message_encoding)
    bag._names.append(channel.topic)
    return len(bag._names) - 1


# --- decoded run ---------------------------------------------------------------------------

@dataclass
class States:
    """/blimp/state: ``t`` bag time [s] (N,), ``stamp`` header stamp [s] (N,), ``h`` [m], ``hdot`` [m/s]."""

    t: np.ndarray
    stamp: np.ndarray
    h: np.ndarray
    hdot: np.ndarray

    @property
    def s(self) -> np.ndarray:
        """States stacked as (N, 2) rows [h, ḣ]."""
        return np.column_stack([self.h, self.hdot])


@dataclass
class Commands:
    """/blimp/motor_cmd: ``t`` bag time [s] (N,), ``a`` (N, m)."""

    t: np.ndarray
    a: np.ndarray


@dataclass
class Targets:
    """/blimp/learner/target: ``t``, ``stamp``, ``model_seq`` (N,); ``s_star`` (N, n), ``a_star`` (N, m)."""

    t: np.ndarray
    stamp: np.ndarray
    model_seq: np.ndarray
    s_star: np.ndarray
    a_star: np.ndarray


@dataclass
class Jacobians:
    """/blimp/learner/jacobians: ``t``, ``stamp``, ``model_seq``, ``dt`` (N,); ``A``, ``B``, ``f``.

    ``A`` (N, n, n), ``B`` (N, n, m), ``f`` (N, n): s' ≈ f + A(s − s*) + B(a − a*).
    """

    t: np.ndarray
    stamp: np.ndarray
    model_seq: np.ndarray
    dt: np.ndarray
    A: np.ndarray
    B: np.ndarray
    f: np.ndarray


@dataclass
class Diagnostics:
    """/diagnostics, one row per DiagnosticStatus: ``t``, ``level`` (N,); ``name``, ``values`` lists."""

    t: np.ndarray
    name: List[str]
    level: np.ndarray
    values: List[Dict[str, str]]

    def series(self, key: str, name: Optional[str] = None) -> Tuple[np.ndarray, np.ndarray]:
        """(t, value) of one key as floats, rows without a numeric value dropped."""
        t, v = [], []
        for ti, n, vals in zip(self.t, self.name, self.values, strict=True):
            if key in vals and (name is None or n == name):
                try:
                    v.append(float(vals[key]))
                    t.append(ti)
                except ValueError:
                    pass
        return np.asarray(t, float), np.asarray(v, float)


@dataclass
class Run:
    """A recorded run as arrays.

    Times ``t`` are bag timestamps in seconds (the recorder's clock, sim time in sim runs);
    ``stamp`` is the time the publisher put in the message.

    ``rejected`` counts messages per topic that broke the contract and were left out;
    ``recovery`` is the reader's note for a bag that was not closed (else None).
    """

    path: Path
    states: States
    commands: Commands
    targets: Targets
    jacobians: Jacobians
    diagnostics: Diagnostics
    clock: np.ndarray                  # (N, 2): bag time [s], clock value [s]
    counts: Dict[str, int]
    rejected: Dict[str, int] = field(default_factory=dict)
    recovery: Optional[str] = None


def check_types(bag: Bag, require: Sequence[str] = ()) -> None:
    """BagError if a contract topic has another type, or a ``require``d one is absent or empty."""
    for name, topic in bag.topics.items():
        spec = CONTRACT.get(name)
        if spec is not None and topic.msgtype != spec.msgtype:
            raise BagError(f'{bag.path}: topic {name} has type {topic.msgtype}, expected {spec.msgtype}')
    missing = [name for name in require if name not in bag.topics]
    if missing:
        have = ', '.join(sorted(bag.topics)) or 'none'
        raise BagError(f'{bag.path}: missing topic(s) {", ".join(missing)} (bag has: {have})')
    empty = [name for name in require if bag.topics[name].count == 0]
    if empty:
        raise BagError(f'{bag.path}: no messages on {", ".join(empty)}')


def read_run(bag: Union[str, Path, Bag], require: Sequence[str] = (STATE, COMMAND)) -> Run:
    """Decode the contract topics of a bag into arrays (see ``Run``); BagError on bad input.

    ``require``: topics that must be present with at least one message.
    """
    if not isinstance(bag, Bag):
        bag = open_bag(bag)
    check_types(bag, require)
    rejected: Dict[str, int] = {}
    t, raw = bag.raw(STATE)
    states = _decode_states(t, raw, rejected)
    commands = _decode_commands(*bag.raw(COMMAND), rejected)
    targets = _decode_targets(*bag.raw(TARGET), rejected)
    jacobians = _decode_jacobians(*bag.raw(JACOBIANS), rejected)
    diagnostics = _decode_diagnostics(*bag.raw(DIAGNOSTICS))
    ct, craw = bag.raw(CLOCK)
    clock = []
    for k, data in enumerate(craw):
        m = _deserialize(data, CONTRACT[CLOCK].msgtype)
        if m is not None:
            clock.append((ct[k] * 1e-9, m.clock.sec + m.clock.nanosec * 1e-9))
    rejected[CLOCK] = len(craw) - len(clock)
    clock = np.asarray(clock, float).reshape(-1, 2)
    return Run(bag.path, states, commands, targets, jacobians, diagnostics, clock,
               {name: topic.count for name, topic in bag.topics.items()},
               {k: v for k, v in rejected.items() if v}, bag.recovery)


# --- vectorised CDR decoding ----------------------------------------------------------------
# Messages of one topic almost always share their byte layout (same frame ids, same
# MultiArray layout), so they are decoded as one 2-D byte block with fixed field offsets.
# The layout is computed from the CDR rules for the first message of each group and checked
# for every row; anything irregular goes through rosbags' deserializer instead.

_CDR_LE = b'\x00\x01'


def _deserialize(data: bytes, msgtype: str):
    """The rosbags message, or None if the bytes are not a valid CDR ``msgtype``."""
    try:
        return TYPESTORE.deserialize_cdr(data, msgtype)
    except Exception:  # noqa: BLE001 -- rosbags raises SerdeError, struct.error, IndexError...
        return None


def _align(offset: int, n: int) -> int:
    return (offset + n - 1) // n * n


def _groups(raw: List[bytes]) -> Dict[int, List[int]]:
    """Indices of messages grouped by byte length (equal layouts have equal lengths)."""
    groups: Dict[int, List[int]] = defaultdict(list)
    for k, data in enumerate(raw):
        groups[len(data)].append(k)
    return groups


def _block(raw: List[bytes], idx: np.ndarray, length: int) -> np.ndarray:
    return np.frombuffer(b''.join(raw[k] for k in idx), dtype=np.uint8).reshape(len(idx), length)


def _f64(block: np.ndarray, offset: int, count: int = 1) -> np.ndarray:
    return np.ascontiguousarray(block[:, offset:offset + 8 * count]).view('<f8')


def _u32(block: np.ndarray, offset: int, dtype: str = '<u4') -> np.ndarray:
    return np.ascontiguousarray(block[:, offset:offset + 4]).view(dtype)[:, 0]


def _same_prefix(block: np.ndarray, end: int) -> np.ndarray:
    """Rows whose first ``end`` bytes (past the stamp) equal the first row's: same layout."""
    return np.all(block[:, 12:end] == block[0, 12:end], axis=1)


def _odometry_offsets(data: bytes) -> Tuple[int, int, int]:
    """(end of the strings, offset of position.z, offset of twist.linear.z) in a CDR Odometry."""
    # CDR aligns relative to the end of the 4-byte encapsulation header.
    p = 8                                            # header.stamp
    (n,) = struct.unpack_from('<I', data, 4 + p)     # header.frame_id
    p = _align(p + 4 + n, 4)
    (n,) = struct.unpack_from('<I', data, 4 + p)     # child_frame_id
    p = _align(p + 4 + n, 8)                         # pose.pose.position.x
    # position (3), orientation (4), pose covariance (36) doubles, then twist.linear.
    return 4 + p, 4 + p + 16, 4 + p + 8 * (3 + 4 + 36) + 16


def _decode_states(t_ns: np.ndarray, raw: List[bytes], rejected: Dict[str, int]) -> States:
    n = len(raw)
    stamp, h, hdot = np.full(n, np.nan), np.full(n, np.nan), np.full(n, np.nan)
    for length, idx in _groups(raw).items():
        idx = np.asarray(idx)
        first = raw[idx[0]]
        offsets = None
        if first[:2] == _CDR_LE and length >= 24 and _deserialize(first, CONTRACT[STATE].msgtype) is not None:
            offsets = _odometry_offsets(first)
        if offsets is not None:
            strings_end, z_off, w_off = offsets
            if w_off + 8 <= length:
                block = _block(raw, idx, length)
                same = _same_prefix(block, strings_end)
                sub, rows = block[same], idx[same]
                stamp[rows] = _u32(sub, 4, '<i4') + _u32(sub, 8) * 1e-9
                h[rows] = _f64(sub, z_off)[:, 0]
                hdot[rows] = _f64(sub, w_off)[:, 0]
                idx = idx[~same]
        for k in idx:  # irregular layouts: the general deserializer
            msg = _deserialize(raw[k], CONTRACT[STATE].msgtype)
            if msg is None:
                continue   # left NaN: rejected
            stamp[k] = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
            h[k], hdot[k] = msg.pose.pose.position.z, msg.twist.twist.linear.z
    ok = np.isfinite(h) & np.isfinite(hdot)
    rejected[STATE] = int(n - ok.sum())
    return States(t_ns[ok] * 1e-9, stamp[ok], h[ok], hdot[ok])


def _data_offset(data: bytes) -> int:
    """Absolute offset of the first element of ``data`` in a CDR Float64MultiArray."""
    (ndim,) = struct.unpack_from('<I', data, 4)
    p = 4
    for _ in range(ndim):
        (n,) = struct.unpack_from('<I', data, 4 + p)      # label
        p = _align(p + 4 + n, 4) + 8                      # size, stride
    p += 4                                                # layout.data_offset
    return 4 + _align(p + 4, 8)                           # sequence length, then 8-aligned doubles


def _layout_ok(check, msg) -> bool:
    """True if ``check`` (a msgs.*_from_msg) accepts the layout and size, values aside."""
    probe = type('Probe', (), {})()
    probe.layout = msg.layout
    probe.data = np.ones(len(msg.data))  # finite, and dt = 1 > 0 for Jacobians
    try:
        check(probe)
    except (ValueError, IndexError):
        return False
    return True


def _multiarrays(raw: List[bytes], msgtype: str, check) -> Tuple[np.ndarray, np.ndarray, int]:
    """(rows kept (K,), data (K, L), rejected) of Float64MultiArray messages.

    A message is kept if ``check`` accepts its layout and its length equals the first kept
    one's; the values are read as one block per group of identical layouts.
    """
    kept: List[np.ndarray] = []
    values: List[np.ndarray] = []
    width = None
    bad = 0
    for length, idx in _groups(raw).items():
        idx = np.asarray(idx)
        first = raw[idx[0]]
        msg = _deserialize(first, msgtype)
        size = len(msg.data) if msg is not None else -1
        if msg is not None and first[:2] == _CDR_LE and (width is None or size == width) \
                and _layout_ok(check, msg):
            offset = _data_offset(first)
            if offset + 8 * size <= length:
                block = _block(raw, idx, length)
                same = _same_prefix(block, offset)
                kept.append(idx[same])
                values.append(_f64(block[same], offset, size))
                width = size
                idx = idx[~same]
        for k in idx:
            m = _deserialize(raw[k], msgtype)
            if m is not None and (width is None or len(m.data) == width) and _layout_ok(check, m):
                width = len(m.data)
                kept.append(np.array([k]))
                values.append(np.asarray(m.data, float).reshape(1, -1))
            else:
                bad += 1
    if not kept:
        return np.zeros(0, int), np.zeros((0, width or 0)), bad
    rows = np.concatenate(kept)
    order = np.argsort(rows, kind='stable')
    return rows[order], np.concatenate(values)[order], bad


def _check_command(msg) -> None:
    if msg.layout.data_offset != 0 or len(msg.data) < 1:
        raise ValueError('motor command: data_offset must be 0 and data non-empty')


def _check_target(msg) -> None:
    m = len(msg.data) - msgs.TARGET_OFFSET - 2
    if m < 1:
        raise ValueError('target: too short')
    msgs.target_from_msg(msg, 2, m)


def _check_jacobians(msg) -> None:
    dims = msg.layout.dim
    n, m = dims[0].size, dims[1].size - dims[0].size - 1
    if m < 1:
        raise ValueError('jacobians: too few columns')
    msgs.jacobians_from_msg(msg, n, m)


def _decode_commands(t_ns, raw, rejected) -> Commands:
    rows, data, bad = _multiarrays(raw, CONTRACT[COMMAND].msgtype, _check_command)
    ok = np.all(np.isfinite(data), axis=1)
    rejected[COMMAND] = bad + int((~ok).sum())
    return Commands(t_ns[rows[ok]] * 1e-9, data[ok])


def _decode_targets(t_ns, raw, rejected) -> Targets:
    rows, data, bad = _multiarrays(raw, CONTRACT[TARGET].msgtype, _check_target)
    if data.shape[1] == 0:
        data = np.zeros((0, msgs.TARGET_OFFSET + 3))
    ok = np.all(np.isfinite(data), axis=1)
    data, rows = data[ok], rows[ok]
    rejected[TARGET] = bad + int((~ok).sum())
    x = data[:, msgs.TARGET_OFFSET:]
    return Targets(t_ns[rows] * 1e-9, data[:, 0] + data[:, 1] * 1e-9, data[:, 2].astype(np.int64),
                   x[:, :2], x[:, 2:])


def _decode_jacobians(t_ns, raw, rejected) -> Jacobians:
    rows, data, bad = _multiarrays(raw, CONTRACT[JACOBIANS].msgtype, _check_jacobians)
    n = 2
    if len(rows):
        dims = TYPESTORE.deserialize_cdr(raw[rows[0]], CONTRACT[JACOBIANS].msgtype).layout.dim
        n = dims[0].size
    else:
        data = np.zeros((0, msgs.JACOBIAN_OFFSET + n * (n + 2)))
    cols = (data.shape[1] - msgs.JACOBIAN_OFFSET) // n
    ok = np.all(np.isfinite(data), axis=1) & (data[:, 3] > 0)
    data, rows = data[ok], rows[ok]
    rejected[JACOBIANS] = bad + int((~ok).sum())
    M = data[:, msgs.JACOBIAN_OFFSET:].reshape(-1, n, cols)
    return Jacobians(t_ns[rows] * 1e-9, data[:, 0] + data[:, 1] * 1e-9, data[:, 2].astype(np.int64),
                     data[:, 3], M[:, :, :n], M[:, :, n:-1], M[:, :, -1])


def _decode_diagnostics(t_ns, raw) -> Diagnostics:
    t, names, levels, values = [], [], [], []
    for k, data in enumerate(raw):
        msg = _deserialize(data, CONTRACT[DIAGNOSTICS].msgtype)
        for status in (msg.status if msg is not None else []):
            t.append(t_ns[k] * 1e-9)
            names.append(status.name)
            levels.append(int(status.level))
            values.append({kv.key: kv.value for kv in status.values})
    return Diagnostics(np.asarray(t, float), names, np.asarray(levels, np.int8), values)
