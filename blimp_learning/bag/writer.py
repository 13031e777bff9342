"""Write a rosbag2 directory (MCAP storage, metadata.yaml version 9) from serialized messages.

No rclpy: the recorder node hands over CDR bytes and a timestamp, this module does the rest
with rosbags' ``Writer`` (docs/architecture.md §8). Two additions make a bag survive a crash:

* chunks are committed to disk when they reach ``chunk_size`` bytes or when ``flush()`` is
  called (the node calls it periodically), instead of rosbags' 1 MiB in memory; after a
  ``kill -9`` everything up to the last committed chunk is readable (see ``reader``);
* every commit is one checked write of whole records: a failed write (disk full, I/O error)
  truncates the file back to the last good chunk, so ``close()`` still writes a valid summary
  and metadata.yaml holding exactly the messages that reached the disk.
"""
import os
from pathlib import Path
from typing import Dict, Iterable, Optional

from rosbags.rosbag2 import StoragePlugin, Writer, WriterError
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.typesys import Stores, get_typestore

from blimp_learning.contract import TopicSpec

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
DEFAULT_CHUNK_SIZE = 256 * 1024


class BagWriteError(Exception):
    """The bag cannot be created or written; the message is one line for the user."""


class _StagedFile:
    """File stand-in for rosbags' MCAP writer: bytes collect in memory until ``commit()``.

    ``tell()`` reports the absolute file offset, so the chunk and summary indexes that
    rosbags computes from it stay correct.
    """

    def __init__(self, fd: int, offset: int, fsync: bool):
        self.fd, self.base, self.fsync = fd, offset, fsync
        self.buf = bytearray()

    def write(self, data) -> int:
        self.buf += data
        return len(data)

    def tell(self) -> int:
        return self.base + len(self.buf)

    def commit(self) -> None:
        """Write the staged bytes; on failure cut the file back to the last commit and raise."""
        data = bytes(self.buf)
        self.buf.clear()
        done = 0
        try:
            while done < len(data):
                done += os.write(self.fd, data[done:])
            if self.fsync:
                os.fsync(self.fd)
        except OSError:
            try:
                os.ftruncate(self.fd, self.base)
                os.lseek(self.fd, self.base, os.SEEK_SET)
            except OSError:
                pass  # the reader still recovers up to the last complete chunk
            raise
        self.base += len(data)

    def close(self) -> None:
        if self.fd < 0:
            return
        try:
            self.commit()
        finally:
            os.close(self.fd)
            self.fd = -1


class _CommittingMcapStorage(McapWriter):
    """rosbags' MCAP storage with a configurable chunk size and checked commits."""

    chunk_size = DEFAULT_CHUNK_SIZE
    fsync = False

    def __init__(self, path: Path, compression) -> None:
        super().__init__(path, compression)
        # rosbags wrote the magic and header through a buffered file; take over its descriptor.
        self.bio.flush()
        offset = self.bio.tell()
        fd = os.dup(self.bio.fileno())
        self.bio.close()
        self.bio = _StagedFile(fd, offset, self.fsync)
        self._snapshot()

    def _snapshot(self) -> None:
        self._committed = (dict(self.channel_stats), self.message_start_time,
                           self.message_end_time, len(self.chunks))

    def _rollback(self) -> None:
        stats, start, end, nchunks = self._committed
        self.channel_stats.update(stats)
        self.message_start_time, self.message_end_time = start, end
        del self.chunks[nchunks:]
        self.chunk.bio.seek(0)
        self.chunk.bio.truncate()
        self.chunk.msgs.clear()
        self.chunk.message_start_time, self.chunk.message_end_time = 2**63 - 1, 0

    def write(self, connection, timestamp: int, data) -> None:
        super().write(connection, timestamp, data)
        # rosbags may have closed a chunk itself (at 1 MiB): commit that too.
        if self.chunk.bio.tell() >= self.chunk_size or self.bio.buf:
            self.commit()

    def commit(self) -> None:
        """Close the pending chunk if it holds messages and write it to disk."""
        if self.chunk.msgs:
            self.close_chunk()
        if not self.bio.buf:
            return
        try:
            self.bio.commit()
        except OSError:
            self._rollback()
            raise
        self._snapshot()

    def close(self, version: int, metadata: str) -> None:
        if not self.chunk.msgs and self.chunk.bio.tell():
            # Only schema and channel records are pending (an empty bag): keep them out of a
            # chunk, since a chunk without messages has no valid time range.
            self.bio.write(self.chunk.bio.getvalue())
            self.chunk.bio.seek(0)
            self.chunk.bio.truncate()
        super().close(version, metadata)

    def abort(self) -> None:
        self.bio.buf.clear()
        self.bio.close()


class _Rosbag2Writer(Writer):
    STORAGE_PLUGINS = {StoragePlugin.MCAP: _CommittingMcapStorage}


class BagWriter:
    """A rosbag2 MCAP bag being recorded: ``open()``, ``write()``, ``flush()``, ``close()``.

    ``topics``: the TopicSpecs to record (type and offered QoS go into metadata.yaml and the
    MCAP channels). ``chunk_size``: bytes after which a chunk is committed. ``fsync``: also
    fsync each commit (only power loss needs it; a killed process loses nothing committed).
    ``message_count`` and ``counts`` hold what is safely on disk.
    """

    def __init__(self, path, topics: Iterable[TopicSpec], chunk_size: int = DEFAULT_CHUNK_SIZE,
                 fsync: bool = False):
        self.path = Path(path)
        self.topics: Dict[str, TopicSpec] = {t.name: t for t in topics}
        if chunk_size <= 0:
            raise BagWriteError(f'chunk_size must be positive, got {chunk_size}')
        self.chunk_size, self.fsync = int(chunk_size), bool(fsync)
        self._writer: Optional[_Rosbag2Writer] = None
        self._connections = {}
        self._pending: Dict[str, int] = {}
        self.counts: Dict[str, int] = {name: 0 for name in self.topics}
        self.error: Optional[str] = None
        self.custom_data: Dict[str, str] = {}   # written to metadata.yaml's custom_data at close

    @property
    def is_open(self) -> bool:
        """True between ``open()`` and ``close()``."""
        return self._writer is not None

    @property
    def message_count(self) -> int:
        """Messages committed to disk so far."""
        return sum(self.counts.values())

    def open(self) -> 'BagWriter':
        """Create the bag directory and its connections; BagWriteError if that is impossible."""
        path = self.path
        if path.exists():
            if not path.is_dir():
                raise BagWriteError(f'output {path} exists and is not a directory')
            if any(path.iterdir()):
                raise BagWriteError(f'output {path} exists and is not empty; choose a new output_dir')
            path.rmdir()  # rosbags creates the directory itself
        parent = path.parent if str(path.parent) else Path('.')
        try:
            parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise BagWriteError(f'cannot create {parent}: {exc.strerror}') from None
        if not os.access(parent, os.W_OK | os.X_OK):
            raise BagWriteError(f'cannot write to {parent}: permission denied')
        writer = _Rosbag2Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
        try:
            writer.open()
            writer.storage.chunk_size = self.chunk_size
            writer.storage.bio.fsync = self.fsync
            for spec in self.topics.values():
                self._connections[spec.name] = writer.add_connection(
                    spec.name, spec.msgtype, typestore=TYPESTORE, offered_qos_profiles=[spec.qos])
        except (OSError, WriterError) as exc:
            writer.abort()
            raise BagWriteError(f'cannot create bag {path}: {getattr(exc, "strerror", None) or exc}') \
                from None
        self._writer = writer
        self._snapshot_counts()
        return self

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        """Append one serialized (CDR) message; BagWriteError if the disk write fails.

        After a failure the bag is already closed with what reached the disk.
        """
        if self._writer is None:
            raise BagWriteError(f'bag {self.path} is not open')
        conn = self._connections.get(topic)
        if conn is None:
            raise BagWriteError(f'topic {topic} is not recorded in {self.path}')
        self._pending[topic] = self._pending.get(topic, 0) + 1
        self._guard(lambda: self._writer.write(conn, int(timestamp_ns), data))

    def flush(self) -> None:
        """Commit the pending chunk to disk (the crash-safety point)."""
        if self._writer is not None:
            self._guard(self._writer.storage.commit)

    def close(self) -> None:
        """Commit, write the MCAP summary and metadata.yaml. Safe to call twice."""
        writer, self._writer = self._writer, None
        if writer is None:
            return
        try:
            writer.storage.commit()
            self._commit_counts()
        except OSError as exc:
            self._record_failure(writer, exc)
        for key, value in self.custom_data.items():
            writer.set_custom_data(key, value)
        try:
            writer.close()
        except OSError as exc:
            writer.abort()
            raise BagWriteError(f'could not finish {self.path} ({exc.strerror}); its MCAP file is '
                                f'readable up to the last complete chunk') from None

    def _guard(self, action) -> None:
        storage = self._writer.storage
        nchunks = len(storage.chunks)
        try:
            action()
        except OSError as exc:
            writer, self._writer = self._writer, None
            self._record_failure(writer, exc)
            try:
                writer.close()
            except OSError:
                writer.abort()
                self.error = (f'write to {self.path} failed ({exc.strerror or exc}) and the bag '
                              f'could not be finished; its MCAP file is readable up to the last '
                              f'complete chunk ({self.message_count} messages)')
            raise BagWriteError(self.error) from None
        if len(storage.chunks) != nchunks:
            self._commit_counts()

    def _record_failure(self, writer, exc: OSError) -> None:
        # rosbags' own counters feed metadata.yaml: bring them back to what is on disk.
        writer.counts.update(self._committed_writer_counts)
        writer.min_timestamp, writer.max_timestamp = self._committed_times
        self._pending.clear()
        self.error = (f'write to {self.path} failed ({exc.strerror or exc}); bag closed with the '
                      f'{self.message_count} messages already on disk')

    def _snapshot_counts(self) -> None:
        self._committed_writer_counts = dict(self._writer.counts)
        self._committed_times = (self._writer.min_timestamp, self._writer.max_timestamp)

    def _commit_counts(self) -> None:
        for topic, n in self._pending.items():
            self.counts[topic] += n
        self._pending.clear()
        if self._writer is not None:
            self._snapshot_counts()

    def __enter__(self) -> 'BagWriter':
        return self.open()

    def __exit__(self, *exc) -> None:
        self.close()
