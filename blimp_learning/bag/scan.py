"""Open and scan a recorded run (rosbag2 MCAP directory or bare .mcap), recovering a cut file.

No rclpy. ``open_bag(path) -> Bag`` validates the path and scans the MCAP file(s) once, keeping
the serialized messages in the order they were recorded. A file cut short (recorder killed,
disk full) is read up to its last complete record, and ``Bag.recovery`` says what was
recovered. Every problem with the input is a ``BagError`` whose message is one line naming the
path.
"""
import copy
import logging
from dataclasses import dataclass, replace
from io import BufferedReader
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np
import yaml
from mcap.records import Channel, Footer, Header, Message, Schema
from mcap.stream_reader import StreamReader
from rosbags.interfaces import Qos
from rosbags.rosbag2.metadata import parse_qos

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
    ``namespace``: the one a view of the bag (``renamed``) moved to the root ('' for none).
    """

    def __init__(self, path: Path, files: List[Path], metadata: Optional[dict]):
        self.path, self.files, self.metadata = path, files, metadata
        self.topics: Dict[str, Topic] = {}
        self.recovery: Optional[str] = None
        self.namespace = ''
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

    def renamed(self, names: Dict[str, str], namespace: str = '') -> 'Bag':
        """A view of the same messages with topics renamed (``names``: recorded name -> new name).

        BagError if two topics would get one name.
        """
        new = [names.get(n, n) for n in self._names]
        if len(set(new)) < len(new):
            raise BagError(f'{self.path}: renaming {names} would merge two topics')
        view = copy.copy(self)
        view._names, view.namespace = new, namespace
        view.topics = {names.get(n, n): replace(t, name=names.get(n, n)) for n, t in self.topics.items()}
        return view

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
