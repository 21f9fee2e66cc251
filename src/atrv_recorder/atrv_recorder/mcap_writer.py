"""MCAP trial files in the ros2 profile, as `ros2 bag`, Foxglove, rosbags and mcap-ros2-support
read them. ROS-free: the recorder node hands in raw CDR bytes and plain QoS descriptions.

- Schemas are `ros2msg` text built from the installed `.msg` files (found through
  AMENT_PREFIX_PATH, like rosbag2's local definition source): the type's own definition, then
  one `====...\\nMSG: pkg/Name` block per nested dependency, so a reader needs none of our
  packages installed.
- Channels carry `offered_qos_profiles` as the YAML rosbag2 (Jazzy) writes, so a replay can
  offer the same QoS (transient local stays latched).
- Crash safety: messages are grouped in modest compressed chunks; at least every
  `flush_interval_s` the open chunk is closed and written with a new summary and footer over
  the previous ones, so the file is a complete MCAP after every such commit and a SIGKILL
  loses only what came after the last one. Only a kill inside that one write call (well
  under a millisecond a second) can leave a footer-less file; `recover()` rewrites such a file (or
  one from another writer) into a complete one.
"""

from __future__ import annotations

import os
import re
import struct
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml
from mcap.data_stream import RecordBuilder
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

PROFILE = 'ros2'
SCHEMA_ENCODING = 'ros2msg'
MESSAGE_ENCODING = 'cdr'
SEPARATOR = '=' * 80
LIBRARY = 'atrv_recorder.trial_recorder'
COMPRESSIONS = {'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4,
                'none': CompressionType.NONE}
# The Metadata record close() writes: present only when the recording ended cleanly.
CLOSED_METADATA = 'recording_closed'
# The first seven bytes of a Chunk record hold its length; a chunk this large is no chunk of ours.
_RECORD_SIZE_LIMIT = 1 << 30

PRIMITIVE_TYPES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16', 'int32',
    'uint32', 'int64', 'uint64', 'string', 'wstring',
})
# rmw's "infinite" duration as rosbag2 writes it (sec, nsec).
INFINITE_NS = 0x7FFFFFFFFFFFFFFF


class MessageDefinitionError(LookupError):
    """A message type's .msg definition (or one of its dependencies) cannot be found or parsed."""


class McapTrialError(RuntimeError):
    """Writing or recovering a trial file failed."""


# ---- message definitions ---------------------------------------------------------------------
def split_type(msg_type: str) -> tuple[str, str]:
    """'sensor_msgs/msg/JointState' or 'sensor_msgs/JointState' -> ('sensor_msgs', 'JointState')."""
    parts = msg_type.strip().split('/')
    if len(parts) == 3 and parts[1] == 'msg' and all(parts):
        return parts[0], parts[2]
    if len(parts) == 2 and all(parts):
        return parts[0], parts[1]
    raise MessageDefinitionError(f'{msg_type!r} is not a message type name (pkg/msg/Name)')


def ament_prefixes() -> list[Path]:
    """The install prefixes ament_index searches, in order (AMENT_PREFIX_PATH)."""
    return [Path(p) for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]


def find_definition(package: str, name: str, prefixes: Sequence[Path] | None = None) -> str:
    """The text of `<prefix>/share/<package>/msg/<name>.msg` from the first prefix holding it."""
    search = list(prefixes) if prefixes is not None else ament_prefixes()
    for prefix in search:
        path = Path(prefix) / 'share' / package / 'msg' / f'{name}.msg'
        if path.is_file():
            return path.read_text()
    where = ', '.join(str(p) for p in search) or '(AMENT_PREFIX_PATH is empty)'
    raise MessageDefinitionError(
        f'no definition of {package}/msg/{name} under {where}: is the package installed and its '
        'prefix on AMENT_PREFIX_PATH?')


_FIELD = re.compile(r'^\s*([A-Za-z][\w/]*)(?:<=\d+)?(\[[^\]]*\])?\s+([A-Za-z]\w*)\s*(=)?')


def field_types(text: str, package: str) -> list[tuple[str, str]]:
    """The complex field types a definition refers to, in order, as (package, Name)."""
    out: list[tuple[str, str]] = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        match = _FIELD.match(line)
        if match is None:
            raise MessageDefinitionError(f'cannot parse field line {line!r} of {package}')
        base, _array, _name, is_constant = match.groups()
        if is_constant or base in PRIMITIVE_TYPES:
            continue
        if '/' in base:
            dep = split_type(base)
        elif base == 'Header':  # the one implicit package name the .msg format allows
            dep = ('std_msgs', 'Header')
        else:
            dep = (package, base)
        if dep not in out:
            out.append(dep)
    return out


def ros2msg_schema(msg_type: str, prefixes: Sequence[Path] | None = None) -> str:
    """The concatenated ros2msg definition of `msg_type` with all nested dependencies."""
    package, name = split_type(msg_type)
    root = find_definition(package, name, prefixes)
    parts = [root if root.endswith('\n') else root + '\n']
    seen = {(package, name)}
    todo = list(field_types(root, package))
    # depth-first, in order of first use, like rosbag2's local message definition source
    while todo:
        dep = todo.pop(0)
        if dep in seen:
            continue
        seen.add(dep)
        text = find_definition(*dep, prefixes=prefixes)
        parts.append(f'{SEPARATOR}\nMSG: {dep[0]}/{dep[1]}\n{text}')
        if not text.endswith('\n'):
            parts.append('\n')
        todo[:0] = [d for d in field_types(text, dep[0]) if d not in seen]
    return ''.join(parts)


def canonical_type(msg_type: str) -> str:
    package, name = split_type(msg_type)
    return f'{package}/msg/{name}'


# ---- QoS -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class QosProfile:
    """One offered QoS profile, in the policy words rosbag2 writes (rmw's *_to_str names)."""

    history: str = 'keep_last'          # keep_last, keep_all, system_default, unknown
    depth: int = 10
    reliability: str = 'reliable'       # reliable, best_effort, system_default, unknown
    durability: str = 'volatile'        # volatile, transient_local, system_default, unknown
    deadline_ns: int = INFINITE_NS
    lifespan_ns: int = INFINITE_NS
    liveliness: str = 'automatic'       # automatic, manual_by_topic, system_default, unknown
    liveliness_lease_duration_ns: int = INFINITE_NS
    avoid_ros_namespace_conventions: bool = False


def _duration(ns: int) -> dict[str, int]:
    ns = max(0, min(int(ns), INFINITE_NS))
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def offered_qos_yaml(profiles: Iterable[QosProfile]) -> str:
    """The `offered_qos_profiles` channel metadata value (rosbag2 metadata version 9 form)."""
    items = [{
        'history': p.history,
        'depth': int(p.depth),
        'reliability': p.reliability,
        'durability': p.durability,
        'deadline': _duration(p.deadline_ns),
        'lifespan': _duration(p.lifespan_ns),
        'liveliness': p.liveliness,
        'liveliness_lease_duration': _duration(p.liveliness_lease_duration_ns),
        'avoid_ros_namespace_conventions': bool(p.avoid_ros_namespace_conventions),
    } for p in profiles]
    if not items:
        return ''
    return yaml.safe_dump(items, sort_keys=False, default_flow_style=False)


# ---- writer ----------------------------------------------------------------------------------
class _CommitStream:
    """The stream mcap's Writer writes into: records wait in memory and reach the file only
    through `TrialWriter._commit`, each time followed by a fresh summary and footer."""

    def __init__(self) -> None:
        self.committed = 0          # file bytes that are data records, final
        self.pending = bytearray()  # records written since, and at a commit the new tail

    def write(self, data: bytes) -> int:
        self.pending += data
        return len(data)

    def tell(self) -> int:
        return self.committed + len(self.pending)

    def flush(self) -> None:
        pass


class _SerializedOnce:
    """A summary record serialized the first time it is written: every commit rewrites the
    summary, and serializing every chunk index again each time would make a commit's cost grow
    with the file."""

    def __init__(self, record) -> None:
        self.record = record
        self._data: bytes | None = None

    def write(self, builder: RecordBuilder) -> None:
        if self._data is None:
            own = RecordBuilder()
            self.record.write(own)
            self._data = own.end()
        builder.write(self._data)


class _SerializedOnceList(list):
    def append(self, record) -> None:
        super().append(_SerializedOnce(record))


class TrialWriter:
    """One MCAP file: topics registered on the fly, raw CDR messages, metadata records.

    Thread-safe. The file on disk is a complete MCAP (summary and footer) after every commit:
    at open, on every metadata record, at least every `flush_interval_s` while messages arrive
    (`write`, `flush_if_due`), on `flush()` and at `close()`. A commit writes the open chunk and
    a new summary and footer in one write over the previous summary, so a SIGKILL leaves a
    file every MCAP reader opens, missing only what came after the last commit. `close()` adds
    the `CLOSED_METADATA` record, which tells a clean stop from a cut-short one.
    """

    def __init__(self, path: Path | str, *, chunk_size_bytes: int = 256 * 1024,
                 compression: str = 'zstd', flush_interval_s: float = 1.0,
                 prefixes: Sequence[Path] | None = None, clock=time.monotonic) -> None:
        if compression not in COMPRESSIONS:
            raise McapTrialError(f'compression {compression!r} is not one of '
                                 f'{", ".join(COMPRESSIONS)}')
        if chunk_size_bytes < 1024:
            raise McapTrialError(f'chunk_size_bytes {chunk_size_bytes} is below 1024')
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._file_size = 0
        self._stream = _CommitStream()
        self._writer = Writer(self._stream, chunk_size=chunk_size_bytes,
                              compression=COMPRESSIONS[compression])
        # The private parts of mcap 1.6's Writer (it has no public way to do these): closing the
        # open chunk on a timer bounds the loss when topics are slow; finish() appends to its
        # summary offsets; its chunk indexes are serialized once, not at every commit.
        self._finalize_chunk = self._writer._Writer__finalize_chunk
        self._summary_offsets = self._writer._Writer__summary_offsets
        self._writer._Writer__chunk_indices = _SerializedOnceList()
        self._prefixes = prefixes
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.message_counts: dict[str, int] = {}
        self._flush_interval_s = flush_interval_s
        self._clock = clock
        self._pending = 0
        self._lock = threading.Lock()
        self.closed = False
        self.commits = 0
        self._writer.start(profile=PROFILE, library=LIBRARY)
        self._commit()

    def add_topic(self, topic: str, msg_type: str,
                  offered_qos: Iterable[QosProfile] = ()) -> int:
        """Register `topic` (once) with its schema; returns the channel id."""
        with self._lock:
            if topic in self.channels:
                return self.channels[topic]
            type_name = canonical_type(msg_type)
            schema_id = self._schemas.get(type_name)
            if schema_id is None:
                text = ros2msg_schema(type_name, self._prefixes)
                schema_id = self._writer.register_schema(type_name, SCHEMA_ENCODING,
                                                         text.encode())
                self._schemas[type_name] = schema_id
            metadata = {'offered_qos_profiles': offered_qos_yaml(offered_qos)}
            channel_id = self._writer.register_channel(topic, MESSAGE_ENCODING, schema_id,
                                                       metadata)
            self.channels[topic] = channel_id
            self.message_counts[topic] = 0
            return channel_id

    def write(self, topic: str, data: bytes, log_time_ns: int,
              publish_time_ns: int | None = None) -> None:
        with self._lock:
            if self.closed:
                raise McapTrialError(f'{self.path} is closed')
            channel_id = self.channels[topic]
            self._writer.add_message(channel_id, int(log_time_ns), bytes(data),
                                     int(publish_time_ns if publish_time_ns is not None
                                         else log_time_ns),
                                     sequence=self.message_counts[topic])
            self.message_counts[topic] += 1
            self._pending += 1
            if self._clock() - self._last_commit >= self._flush_interval_s:
                self._commit()

    def add_metadata(self, name: str, data: Mapping[str, object]) -> None:
        """A Metadata record (string values only, so anything else is str()-ed), committed."""
        with self._lock:
            if self.closed:
                raise McapTrialError(f'{self.path} is closed')
            self._writer.add_metadata(name, {str(k): str(v) for k, v in data.items()})
            self._commit()

    def flush_if_due(self) -> bool:
        """Commit if messages are pending for flush_interval_s; True if it committed."""
        with self._lock:
            if self.closed or not self._pending:
                return False
            if self._clock() - self._last_commit < self._flush_interval_s:
                return False
            self._commit()
            return True

    def flush(self) -> None:
        """Commit now: everything written so far is in the complete file on disk."""
        with self._lock:
            if not self.closed and self._pending:
                self._commit()

    def close(self) -> None:
        with self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._writer.add_metadata(CLOSED_METADATA, {
                    'messages': str(sum(self.message_counts.values()))})
                self._commit()
                os.fsync(self._fd)
            finally:
                os.close(self._fd)

    def __enter__(self) -> TrialWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _commit(self) -> None:
        """Write the records since the last commit, then DataEnd, summary and footer over the
        previous ones, in one pwrite; the next records go where this DataEnd starts. A failed
        write keeps the records for the next commit."""
        self._finalize_chunk()
        stream = self._stream
        data_length = len(stream.pending)
        try:
            self._writer.finish()
            buffer = memoryview(bytes(stream.pending))
        finally:
            self._summary_offsets.clear()
            del stream.pending[data_length:]
        offset = stream.committed
        while buffer:
            written = os.pwrite(self._fd, buffer, offset)
            buffer, offset = buffer[written:], offset + written
        if offset < self._file_size:  # never in practice: the summary only grows
            os.ftruncate(self._fd, offset)
        self._file_size = offset
        stream.committed += data_length
        del stream.pending[:]
        self._pending = 0
        self._last_commit = self._clock()
        self.commits += 1


# ---- reading back ----------------------------------------------------------------------------
@dataclass(frozen=True)
class RecoveryReport:
    messages: int
    channels: int
    metadata: int
    complete: bool      # the source had its footer: nothing was lost
    error: str          # why reading stopped early ('' when complete)


def _records(path: Path):
    """Yield the records of an MCAP file in file order, chunks opened; stop cleanly at damage.

    Returns (via StopIteration value) the error text, '' when the file ended with its footer.
    """
    with open(path, 'rb') as f:
        reader = StreamReader(f, record_size_limit=_RECORD_SIZE_LIMIT)
        try:
            yield from reader.records
        except (McapError, struct.error, ValueError, EOFError) as exc:
            return f'{type(exc).__name__}: {exc}' if str(exc) else type(exc).__name__
    return ''


def recover(src: Path | str, dst: Path | str, *, compression: str = 'zstd') -> RecoveryReport:
    """Copy every complete record of `src` (e.g. a recorder killed mid-trial) into a complete
    MCAP file `dst`; a truncated final chunk is dropped."""
    src, dst = Path(src), Path(dst)
    counts = {'messages': 0, 'metadata': 0}
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    with open(dst, 'wb') as out:
        writer = Writer(out, compression=COMPRESSIONS[compression])
        writer.start(profile=PROFILE, library=LIBRARY + ' (recovered)')
        gen = _records(src)
        error = ''
        while True:
            try:
                record = next(gen)
            except StopIteration as stop:
                error = stop.value or ''
                break
            if isinstance(record, Schema) and record.id not in schema_ids:
                schema_ids[record.id] = writer.register_schema(record.name, record.encoding,
                                                               record.data)
            elif isinstance(record, Channel) and record.id not in channel_ids:
                channel_ids[record.id] = writer.register_channel(
                    record.topic, record.message_encoding,
                    schema_ids.get(record.schema_id, 0), dict(record.metadata))
            elif isinstance(record, Message) and record.channel_id in channel_ids:
                writer.add_message(channel_ids[record.channel_id], record.log_time, record.data,
                                   record.publish_time, record.sequence)
                counts['messages'] += 1
            elif isinstance(record, Metadata):
                writer.add_metadata(record.name, dict(record.metadata))
                counts['metadata'] += 1
        writer.finish()
    return RecoveryReport(counts['messages'], len(channel_ids), counts['metadata'],
                          complete=not error, error=error)


def is_complete(path: Path | str) -> bool:
    """True if the file ends with an MCAP footer and magic: every reader opens it as it lies
    (closed, or cut short after a commit)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, 'rb') as f:
            if size < 8 + 37:
                return False
            f.seek(-37, os.SEEK_END)
            tail = f.read(37)
    except OSError:
        return False
    return tail[0] == 0x02 and tail[-8:] == b'\x89MCAP0\r\n'


def closed_cleanly(path: Path | str) -> bool:
    """True if the recording was closed, not cut short (it holds the CLOSED_METADATA record)."""
    return CLOSED_METADATA in read_metadata(path)


def read_metadata(path: Path | str) -> dict[str, dict[str, str]]:
    """All Metadata records of a (possibly truncated) file by name; a later record wins."""
    out: dict[str, dict[str, str]] = {}
    gen = _records(Path(path))
    for record in gen:
        if isinstance(record, Metadata):
            out.setdefault(record.name, {}).update(record.metadata)
    return out
