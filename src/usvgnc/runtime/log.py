"""MCAP logs of runs: write them crash-safe, read them back, even cut short.

A log is an MCAP file with one channel per topic of :mod:`usvgnc.runtime.topics`: schema
encoding ``jsonschema`` (the topic's :func:`~usvgnc.runtime.topics.json_schema`), message
encoding ``json``, so that Foxglove opens it and shows every field. Log times are
nanoseconds since the Unix epoch; each message also carries ``t``, seconds on the run's
own clock.

Crash safety. Messages collect in an MCAP chunk (zstd-compressed, with a CRC of its
content). No message waits more than ``flush_s`` in the process: a background thread ends
the chunk in progress ``flush_s`` after the first message put into it, writes it to the
file and ``fsync`` s it. A process killed (``kill -9``) therefore loses the messages of
less than the last ``flush_s`` seconds (the operating system keeps what was written); a
power cut also loses what had not reached the disk, at most the time of one ``fsync``
more. Such a file has no summary or footer: :func:`read_log` reads it record by record
and stops at the incomplete record at its end. The channels also go into a metadata
record at the start of the file (``usvgnc.channels``), outside any chunk, so that the
messages of a run stay readable when the chunk that defined the channels is damaged.

Reading. :func:`read_log` checks every chunk's CRC; a damaged record is skipped and
reported (:attr:`LogData.damaged`), the reader finds the next intact chunk and reads on.
Only the incomplete record at the very end of a file cut short is taken as truncation
(:attr:`LogData.truncated_bytes`), not as damage.

Simulated runs. :func:`simulation_messages` turns a simulated run (``usvgnc simulate``)
into the same topics at the guidance rate, :func:`write_simulation_log` writes them
(``simulate --mcap``).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import struct
import threading
import time
import tomllib
from collections import Counter
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from io import BytesIO
from numbers import Integral, Real
from pathlib import Path as FsPath
from typing import Any

import numpy as np
import pandas as pd
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import breakup_chunk
from mcap.records import Channel, Chunk, Message, Metadata, Schema, Statistics
from mcap.writer import CompressionType, Writer

import usvgnc
from usvgnc._toml import toml_document
from usvgnc.errors import ConfigError, OutputError
from usvgnc.geo.angles import wrap_angle
from usvgnc.geo.geodesy import ned_to_geodetic
from usvgnc.paths.core import Path
from usvgnc.runtime.topics import TOPICS, check_message, json_schema
from usvgnc.sim.scenario import Scenario, parse_scenario, read_toml

__all__ = [
    "CHANNELS_METADATA",
    "MAX_PATH_SAMPLES",
    "LogData",
    "LogWriter",
    "check_log_file",
    "config_value",
    "encode_message",
    "path_message",
    "path_of_message",
    "read_log",
    "scenario_toml",
    "simulation_messages",
    "staged_simulation_log",
    "write_simulation_log",
]

SCHEMA_ENCODING = "jsonschema"
MESSAGE_ENCODING = "json"
CHANNELS_METADATA = "usvgnc.channels"
"""Name of the metadata record that maps each topic to its channel id."""
MAX_PATH_SAMPLES = 10_000
"""Most samples in a ``/path`` message (longer paths are downsampled, endpoints kept)."""
_CHUNK_SIZE = 4 * 1024 * 1024
"""Largest chunk (bytes, uncompressed) before it is written whatever the flush period."""
_MAX_REPORTED = 50
"""Most damage lines kept in :class:`LogData` (the counts are always complete)."""


# ------------------------------------------------------------------ message checks
def _field_kinds(topic: str) -> tuple[tuple[str, str, bool], ...]:
    """``(name, kind, nullable)`` of each field: kind number, integer, string, boolean or
    number-array, read from the topic's JSON schema (the one definition)."""
    out = []
    for name, (schema, _meaning) in TOPICS[topic].items():
        types = schema["type"] if isinstance(schema["type"], list) else [schema["type"]]
        nullable = "null" in types
        kind = next(t for t in types if t != "null")
        if kind == "array":
            kind = "number-array"
        out.append((name, kind, nullable))
    return tuple(out)


_KINDS = {topic: _field_kinds(topic) for topic in TOPICS}


def _is_number(v) -> bool:
    if type(v) is float or type(v) is int:
        return math.isfinite(v)
    return isinstance(v, Real) and not isinstance(v, bool | np.bool_) and math.isfinite(v)


def _check_types(topic: str, data: Mapping[str, Any]) -> None:
    """Raise ``ValueError`` unless every value of ``data`` has its field's JSON type
    (numbers finite: JSON has no NaN)."""
    for name, kind, nullable in _KINDS[topic]:
        v = data[name]
        if v is None and nullable:
            continue
        if kind == "number":
            ok = _is_number(v)
        elif kind == "integer":
            ok = isinstance(v, Integral) and not isinstance(v, bool | np.bool_)
        elif kind == "string":
            ok = isinstance(v, str)
        elif kind == "boolean":
            ok = isinstance(v, bool | np.bool_)
        else:
            ok = isinstance(v, list | tuple | np.ndarray) and all(_is_number(x) for x in v)
        if not ok:
            raise ValueError(f"{topic}.{name}: expected a finite {kind}"
                             f"{' or null' if nullable else ''}, got {v!r:.60}")


def _json_default(v):
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"{type(v).__name__} is not JSON serialisable")


def encode_message(topic: str, data: Mapping[str, Any]) -> bytes:
    """The JSON bytes of a message of ``topic``; ``ValueError`` unless it has exactly the
    topic's fields with values of their types."""
    check_message(topic, data)
    _check_types(topic, data)
    return json.dumps(data, separators=(",", ":"), allow_nan=False,
                      default=_json_default).encode()


# ------------------------------------------------------------------ writer
class LogWriter:
    """Write the topics of :mod:`usvgnc.runtime.topics` to an MCAP file, crash-safe.

    Every topic's channel is registered when the file is created. :meth:`write` is
    thread-safe and cheap (the message is checked, encoded and put into the chunk in
    progress); a background thread writes the chunk and ``fsync`` s the file no later
    than ``flush_s`` after its first message, so that a crash loses less than the last
    ``flush_s`` seconds (module docstring). :meth:`close` writes the summary and footer.

    Parameters
    ----------
    path : str or os.PathLike
        The file (created, or replaced when ``overwrite``).
    flush_s : float or None
        Longest time (s) a message stays in the process before it is written and synced;
        None: no periodic flush (chunks of 4 MiB; for logs written in one go, e.g. from a
        simulated run).
    overwrite : bool
        Replace an existing file; False: refuse it (ConfigError).

    Raises
    ------
    ConfigError
        The file cannot be created (one line naming it).

    Examples
    --------
    >>> with LogWriter("run.mcap") as log:                               # doctest: +SKIP
    ...     log.write("/event", {"t": 0.0, "kind": "link", "detail": "heartbeat"})
    """

    def __init__(self, path: str | os.PathLike, *, flush_s: float | None = 1.0,
                 overwrite: bool = True) -> None:
        if flush_s is not None and not flush_s > 0.0:
            raise ValueError(f"LogWriter: flush_s must be > 0 or None, got {flush_s!r}")
        self.path = FsPath(path)
        self.flush_s = flush_s
        try:
            self._file = open(self.path, "wb" if overwrite else "xb")
        except OSError as exc:
            raise ConfigError(f"{self.path}: cannot create the MCAP log "
                              f"({exc.strerror or exc})") from None
        self._lock = threading.Condition(threading.Lock())
        self._channels: dict[str, int] = {}
        try:
            self._writer = self._start()
        except BaseException:
            self._file.close()
            raise
        self._sequence = dict.fromkeys(self._channels, 0)
        self._counts: Counter[str] = Counter()
        self._first_pending: float | None = None
        self._closed = False
        self._error: BaseException | None = None
        self._flusher = None
        if flush_s is not None:
            self._flusher = threading.Thread(target=self._flush_loop, daemon=True,
                                             name=f"usvgnc-log-{self.path.name}")
            self._flusher.start()

    def _start(self) -> Writer:
        """Start the file: header, a schema and a channel per topic, the channel map as
        metadata (outside any chunk), synced to disk."""
        writer = Writer(self._file, chunk_size=_CHUNK_SIZE, compression=CompressionType.ZSTD)
        writer.start(profile="", library=f"usvgnc {usvgnc.__version__}")
        for topic in TOPICS:
            schema = json_schema(topic)
            schema_id = writer.register_schema(name=schema["title"], encoding=SCHEMA_ENCODING,
                                               data=json.dumps(schema).encode())
            self._channels[topic] = writer.register_channel(
                topic=topic, message_encoding=MESSAGE_ENCODING, schema_id=schema_id)
        writer.add_metadata(CHANNELS_METADATA,
                            {topic: str(cid) for topic, cid in self._channels.items()})
        self._file.flush()
        os.fsync(self._file.fileno())
        return writer

    # -------------------------------------------------------------- writing
    def write(self, topic: str, data: Mapping[str, Any], log_time_ns: int | None = None
              ) -> None:
        """Log one message of ``topic``.

        Parameters
        ----------
        topic : str
            A topic of :data:`~usvgnc.runtime.topics.TOPICS` (``"/navigation"``, ...).
        data : mapping
            Exactly the topic's fields, each of its JSON type (numbers finite; numpy
            scalars and arrays are accepted).
        log_time_ns : int, optional
            Log time, ns since the Unix epoch (default: now, ``time.time_ns()``).

        Raises
        ------
        ValueError
            An unknown topic, missing or extra fields, a value of the wrong type, NaN, or
            a closed writer (programming errors: never swallowed).
        OSError
            Writing the file failed (also a failure of the background flush, raised here).
        """
        payload = encode_message(topic, data)
        stamp = time.time_ns() if log_time_ns is None else int(log_time_ns)
        with self._lock:
            self._raise_pending()
            if self._closed:
                raise ValueError(f"{self.path}: write to a closed LogWriter")
            seq = self._sequence[topic] = self._sequence[topic] + 1
            self._writer.add_message(channel_id=self._channels[topic], log_time=stamp,
                                     data=payload, publish_time=stamp, sequence=seq)
            self._counts[topic] += 1
            if self._first_pending is None:
                self._first_pending = time.monotonic()
                self._lock.notify()

    def flush(self) -> None:
        """Write the chunk in progress and ``fsync`` the file now."""
        with self._lock:
            self._raise_pending()
            if self._closed:
                return
            self._writer.flush()
            self._first_pending = None
            fd = self._file.fileno()
        os.fsync(fd)

    @property
    def counts(self) -> dict[str, int]:
        """Messages written so far, by topic."""
        with self._lock:
            return dict(self._counts)

    def close(self) -> None:
        """Write everything, the summary (schemas, channels, statistics, chunk index) and
        the footer, sync and close the file. Idempotent."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._lock.notify()
        if self._flusher is not None:
            self._flusher.join()
        try:
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        finally:
            self._file.close()
        self._raise_pending()

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -------------------------------------------------------------- background flush
    def _raise_pending(self) -> None:
        if self._error is not None:
            error, self._error = self._error, None
            raise error

    def _flush_loop(self) -> None:
        """Flush each chunk ``flush_s`` after its first message (the flusher thread)."""
        assert self.flush_s is not None
        while True:
            with self._lock:
                while not self._closed and self._first_pending is None:
                    self._lock.wait()
                if self._closed:
                    return
                wait_s = self._first_pending + self.flush_s - time.monotonic()
                if wait_s > 0.0:
                    self._lock.wait(wait_s)
                    continue
                try:
                    self._writer.flush()
                    fd = self._file.fileno()
                except BaseException as exc:  # kept and raised by the next write/close
                    self._error = exc
                    return
                finally:
                    self._first_pending = None
            try:
                os.fsync(fd)  # outside the lock: a slow disk never blocks write()
            except OSError as exc:
                with self._lock:
                    self._error = exc
                return


def check_log_file(file: str | os.PathLike) -> FsPath:
    """Refuse a log file name that cannot be written (a directory, or a folder in its
    path that is a file); return it as a path. Its folder is created when written."""
    out = FsPath(file)
    if out.is_dir():
        raise ConfigError(f"{out}: --mcap is a directory, not a file")
    for parent in out.parents:
        if parent.exists() and not parent.is_dir():
            raise ConfigError(f"{out}: --mcap: {parent} is a file, not a directory")
    return out


# ------------------------------------------------------------------ reader
@dataclass
class LogData:
    """What :func:`read_log` found in a log.

    ``data["/navigation"]`` (or ``data.messages[...]``) is the list of a topic's messages
    in the order they were written (every topic of the contract has a list, maybe empty);
    ``log_time_ns[topic]`` their log times. The other attributes say how complete the file
    was: ``complete`` (closed cleanly: it has its footer), ``truncated_bytes`` (length of
    the incomplete record at the end of a file cut short), ``damaged_records`` and
    ``damaged`` (records skipped as damaged: CRC or structure; one line each, the first
    50), ``invalid_messages`` and ``invalid`` (messages that are not valid JSON or do not
    match their topic's fields: skipped), ``other_topics`` (messages on topics that are
    not usvgnc's, ignored, by topic) and ``expected_messages`` (the message count of the
    file's statistics record, when it has one).
    """

    file: str
    messages: dict[str, list[dict]]
    log_time_ns: dict[str, list[int]]
    complete: bool = False
    truncated_bytes: int = 0
    damaged_records: int = 0
    damaged: list[str] = field(default_factory=list)
    invalid_messages: int = 0
    invalid: list[str] = field(default_factory=list)
    other_topics: dict[str, int] = field(default_factory=dict)
    expected_messages: int | None = None

    def __getitem__(self, topic: str) -> list[dict]:
        return self.messages[topic]

    @property
    def message_count(self) -> int:
        """Messages read (of the contract's topics)."""
        return sum(len(m) for m in self.messages.values())

    def frame(self, topic: str) -> pd.DataFrame:
        """The messages of ``topic`` as a DataFrame (one column per field, plus
        ``log_time_ns``), in file order."""
        frame = pd.DataFrame(self.messages[topic], columns=list(TOPICS[topic]))
        frame["log_time_ns"] = np.asarray(self.log_time_ns[topic], dtype=np.int64)
        return frame

    def problems(self) -> list[str]:
        """One line per problem found (empty for a complete, intact file)."""
        out = []
        if not self.complete:
            out.append(f"{self.file}: not closed (no footer): the run ended without closing "
                       f"its log; read up to the end"
                       + (f", last {self.truncated_bytes} bytes incomplete"
                          if self.truncated_bytes else ""))
        if self.damaged_records:
            out.append(f"{self.file}: {self.damaged_records} damaged record(s) skipped: "
                       + "; ".join(self.damaged[:3]))
        if self.invalid_messages:
            out.append(f"{self.file}: {self.invalid_messages} invalid message(s) skipped: "
                       + "; ".join(self.invalid[:3]))
        read = self.message_count + self.invalid_messages + sum(self.other_topics.values())
        if self.expected_messages is not None and read != self.expected_messages:
            out.append(f"{self.file}: its statistics count {self.expected_messages} "
                       f"messages, {read} were read")
        return out


_MAGIC = bytes((137, 77, 67, 65, 80, 48, 13, 10))
_KNOWN_OPCODES = {int(op) for op in Opcode}
_COMPRESSIONS = ("zstd", "lz4", "")


class _DamagedRecordError(Exception):
    """A record that cannot be read (structure, CRC or decompression)."""


def _parse_chunk(body: bytes) -> Chunk:
    """The chunk record of ``body`` (its content after opcode and length), structure
    checked; ``_DamagedRecordError`` if it does not hold together."""
    if len(body) < 40:
        raise _DamagedRecordError("chunk too short")
    start, end, size, crc, clen = struct.unpack_from("<QQQII", body, 0)
    if clen > 8 or 40 + clen > len(body):
        raise _DamagedRecordError("bad compression field")
    try:
        compression = body[32:32 + clen].decode()
    except UnicodeDecodeError:
        raise _DamagedRecordError("bad compression field") from None
    if compression not in _COMPRESSIONS:
        raise _DamagedRecordError(f"unknown compression {compression!r}")
    (dlen,) = struct.unpack_from("<Q", body, 32 + clen)
    if 40 + clen + dlen > len(body):
        raise _DamagedRecordError("chunk data longer than its record")
    return Chunk(compression=compression, data=body[40 + clen:40 + clen + dlen],
                 message_start_time=start, message_end_time=end, uncompressed_crc=crc,
                 uncompressed_size=size)


def _chunk_records(body: bytes) -> list:
    """The records inside a chunk, its CRC checked; ``_DamagedRecordError`` otherwise."""
    chunk = _parse_chunk(body)
    if chunk.uncompressed_crc == 0:
        raise _DamagedRecordError("chunk without CRC")
    try:
        return breakup_chunk(chunk, validate_crc=True)
    except Exception as exc:  # CRC, decompression or structure: reported as damage
        raise _DamagedRecordError(f"{type(exc).__name__}: {exc}") from None


def _find_chunk(data: bytes, start: int) -> int | None:
    """Offset of the next intact chunk record (CRC checked) at or after ``start``."""
    op = bytes((Opcode.CHUNK,))
    n = len(data)
    p = data.find(op, start)
    while p != -1:
        if p + 9 <= n:
            (length,) = struct.unpack_from("<Q", data, p + 1)
            if 40 <= length <= n - p - 9:
                try:
                    _chunk_records(data[p + 9:p + 9 + length])
                    return p
                except _DamagedRecordError:
                    pass  # not a chunk after all: keep scanning for the next one
        p = data.find(op, p + 1)
    return None


def _read_bytes(file: FsPath) -> bytes:
    if not file.exists():
        raise ConfigError(f"{file}: no such file")
    if file.is_dir():
        raise ConfigError(f"{file}: is a directory, not an MCAP log")
    try:
        data = file.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read the log ({exc.strerror or exc})") from None
    if data[:8] != _MAGIC:
        what = "empty" if not data else "it does not start with the MCAP magic bytes"
        raise ConfigError(f"{file}: not an MCAP file ({what})")
    return data


def read_log(file: str | os.PathLike) -> LogData:
    """Read every complete message of a usvgnc MCAP log, even one cut short.

    Records are read in file order; each chunk's CRC is checked. A record that is damaged
    is skipped and reported, and reading resumes at the next intact chunk; an incomplete
    record at the end (a run killed while writing) ends the reading and is reported as
    truncation. Messages are decoded from JSON and checked against their topic
    (:func:`~usvgnc.runtime.topics.check_message`); those that fail are skipped and
    reported. Nothing is dropped silently: see :meth:`LogData.problems`.

    Parameters
    ----------
    file : str or os.PathLike
        The ``.mcap`` file.

    Returns
    -------
    LogData

    Raises
    ------
    ConfigError
        No such file, unreadable, or not an MCAP file (one line naming it).
    """
    path = FsPath(file)
    data = _read_bytes(path)
    out = LogData(str(path), {t: [] for t in TOPICS}, {t: [] for t in TOPICS})
    channels: dict[int, Channel] = {}
    fallback: dict[int, str] = {}
    pending: list[Message] = []   # messages on channels not (yet) defined

    def damage(line: str) -> None:
        out.damaged_records += 1
        if len(out.damaged) < _MAX_REPORTED:
            out.damaged.append(line)

    def take(record) -> None:
        if isinstance(record, Channel):
            channels[record.id] = record
        elif isinstance(record, Message):
            if record.channel_id in channels:
                _take_message(out, channels[record.channel_id].topic,
                              channels[record.channel_id].message_encoding, record)
            else:
                pending.append(record)
        elif isinstance(record, Metadata) and record.name == CHANNELS_METADATA:
            for topic, cid in record.metadata.items():
                if cid.isdigit():
                    fallback[int(cid)] = topic
        elif isinstance(record, Statistics):
            out.expected_messages = record.message_count

    n = len(data)
    off = 8
    while off < n:
        if n - off < 9:
            out.truncated_bytes = n - off
            break
        opcode = data[off]
        (length,) = struct.unpack_from("<Q", data, off + 1)
        end = off + 9 + length
        problem = None
        if opcode not in _KNOWN_OPCODES:
            problem = f"unknown record type 0x{opcode:02x}"
        elif end > n:
            problem = "record longer than the rest of the file"
        else:
            body = data[off + 9:end]
            try:
                records = _top_records(opcode, body)
            except _DamagedRecordError as exc:
                problem = str(exc)
        if problem is None:
            for record in records:
                take(record)
            if opcode == Opcode.FOOTER:
                out.complete = True
                break
            off = end
            continue
        resume = _find_chunk(data, off + 1)
        if resume is None and end > n and opcode in _KNOWN_OPCODES:
            out.truncated_bytes = n - off   # the record being written when the run died
            break
        stop = n if resume is None else resume
        damage(f"{Opcode(opcode).name if opcode in _KNOWN_OPCODES else 'record'} at byte "
               f"{off}: {problem} (bytes {off}..{stop} skipped)")
        if resume is None:
            break
        off = resume
    for record in pending:
        if record.channel_id in channels:
            ch = channels[record.channel_id]
            _take_message(out, ch.topic, ch.message_encoding, record)
        elif record.channel_id in fallback:
            _take_message(out, fallback[record.channel_id], MESSAGE_ENCODING, record)
        else:
            _invalid(out, f"message on undefined channel {record.channel_id}")
    return out


def _top_records(opcode: int, body: bytes) -> list:
    """The records of one top-level record (those inside a chunk for a chunk)."""
    if opcode == Opcode.CHUNK:
        return _chunk_records(body)
    if opcode not in (Opcode.CHANNEL, Opcode.MESSAGE, Opcode.METADATA, Opcode.STATISTICS,
                      Opcode.SCHEMA):
        return []   # header, indexes, summary offsets, data end, footer: nothing to take
    stream = ReadDataStream(BytesIO(body))
    try:
        if opcode == Opcode.CHANNEL:
            record = Channel.read(stream)
        elif opcode == Opcode.MESSAGE:
            record = Message.read(stream, len(body))
        elif opcode == Opcode.METADATA:
            record = Metadata.read(stream)
        elif opcode == Opcode.SCHEMA:
            record = Schema.read(stream)
        else:
            record = Statistics.read(stream)
    except Exception as exc:  # structure: reported as damage
        raise _DamagedRecordError(f"{type(exc).__name__}: {exc}") from None
    if stream.count > len(body):
        raise _DamagedRecordError("fields longer than the record")
    return [record]


def _invalid(out: LogData, line: str) -> None:
    out.invalid_messages += 1
    if len(out.invalid) < _MAX_REPORTED:
        out.invalid.append(line)


def _take_message(out: LogData, topic: str, encoding: str, record: Message) -> None:
    if topic not in TOPICS:
        out.other_topics[topic] = out.other_topics.get(topic, 0) + 1
        return
    if encoding != MESSAGE_ENCODING:
        _invalid(out, f"{topic}: message encoding {encoding!r}, not json")
        return
    try:
        msg = json.loads(record.data)
        if not isinstance(msg, dict):
            raise ValueError("not a JSON object")
        check_message(topic, msg)
        _check_types(topic, msg)
    except ValueError as exc:
        _invalid(out, f"{topic} at log time {record.log_time} ns: {exc}")
        return
    out.messages[topic].append(msg)
    out.log_time_ns[topic].append(record.log_time)


# ------------------------------------------------------------------ messages of a run
def path_message(path: Path, t: float = 0.0, max_samples: int = MAX_PATH_SAMPLES) -> dict:
    """The ``/path`` message of ``path`` at run time ``t`` (s).

    At most ``max_samples`` samples, evenly spread over the path's samples with both
    endpoints kept; tangents wrapped to (-pi, pi].
    """
    a = path.arrays
    n = a.s.size
    idx = np.arange(n) if n <= max_samples else \
        np.unique(np.round(np.linspace(0, n - 1, max_samples)).astype(int))
    return {"t": float(t), "s": a.s[idx].tolist(), "x": a.x[idx].tolist(),
            "y": a.y[idx].tolist(),
            "psi_f": [wrap_angle(float(p)) for p in a.psi[idx]],
            "c_c": a.c[idx].tolist(), "closed": bool(path.closed),
            "length_m": float(path.length)}


def path_of_message(msg: Mapping[str, Any]) -> Path:
    """The :class:`~usvgnc.paths.Path` of a ``/path`` message (its samples, linearly
    interpolated)."""
    return Path(msg["s"], msg["x"], msg["y"], msg["psi_f"], msg["c_c"])


def scenario_toml(scenario: Scenario, source: str = "<scenario>") -> str:
    """The scenario of a run as TOML text.

    The scenario file itself when ``source`` is a file that still reads as ``scenario``;
    else every key of the validated scenario (defaults filled in; keys whose value is
    unset are left out, as TOML has no null). A path given as an object is described
    (``kind = "object"``), not written out: its samples are the log's ``/path``.
    """
    file = FsPath(source)
    if not source.startswith("<") and file.is_file():
        try:
            same = parse_scenario(read_toml(file), source) == scenario
        except ConfigError:
            same = False
        if same:
            return f"# scenario {source}\n" + file.read_text(encoding="utf-8")
    return toml_document(scenario.model_dump(), f"scenario {source}: every key, defaults "
                                                f"filled in (written by usvgnc "
                                                f"{usvgnc.__version__})")


def _events(t: np.ndarray, mode: np.ndarray, leg: np.ndarray, direction: np.ndarray,
            degraded: np.ndarray) -> Iterator[tuple[int, str, str]]:
    """``(row, kind, detail)`` of the mission and failsafe events of a simulated run."""
    modes = {0: "following the path", 1: "path end: circling", 2: "path end: stopped"}
    for k in range(1, t.size):
        if leg[k] != leg[k - 1]:
            yield k, "mission", (f"leg {int(leg[k])} started "
                                 f"({'forward' if direction[k] > 0 else 'backward'})")
        if mode[k] != mode[k - 1]:
            yield k, "mission", modes.get(int(mode[k]), f"guidance mode {int(mode[k])}")
        if degraded[k] != degraded[k - 1]:
            yield k, "failsafe", ("navigation degraded: no GPS fix for longer than "
                                  "navigation.gps_timeout_s" if degraded[k]
                                  else "navigation restored: GPS fixes again")


def simulation_messages(trajectory: pd.DataFrame, scenario: Scenario, path: Path, *,
                        source: str = "<scenario>",
                        origin: tuple[float, float] | None = None,
                        start_unix_s: float = 0.0) -> Iterator[tuple[str, dict, int]]:
    """The log of a simulated run: ``(topic, message, log_time_ns)`` in time order.

    ``/meta`` (source ``"simulate"``, the scenario as TOML: :func:`scenario_toml`) and
    ``/path`` at ``t = 0``; then at each guidance step (every ``guidance_every`` rows,
    ``1 / (guidance.rate_hz * simulation.dt)``): ``/navigation`` (the navigation solution
    guidance used: the ``*_hat`` columns; ground velocity from the true state with ideal
    navigation, ``u cos psi + c_n``, ``u sin psi + c_e`` of the estimate with the EKF, as
    the EKF gives it to guidance), ``/guidance`` (the errors guidance computed: ``s1_hat``,
    ``y1_hat``, ``beta`` of the navigation solution's course; the path point at ``s`` in
    the travel direction), ``/command`` (the references, sent), ``/vehicle`` (the true
    state) and ``/timing`` (latency 0, period of guidance); ``/event`` on leg, path-end
    and degraded-navigation changes and at the end. Log time: ``start_unix_s + t``.

    Parameters
    ----------
    trajectory : pandas.DataFrame
        The run's trajectory (columns of :data:`usvgnc.sim.kernel.COLUMNS`, every row).
    scenario : Scenario
        Its validated scenario.
    path : Path
        The path followed.
    source : str
        The scenario's name (a file: its text goes into ``/meta``).
    origin : (lat_deg, lon_deg), optional
        The geodetic origin of the local frame (``lat_deg``, ``lon_deg`` on
        ``/navigation``; null without).
    start_unix_s : float
        Wall-clock time of ``t = 0`` (s since the Unix epoch).
    """
    col = {name: trajectory[name].to_numpy(dtype=float) for name in trajectory.columns}
    dt = scenario.simulation.dt
    rate_hz = scenario.guidance.rate_hz
    every = round(1.0 / (rate_hz * dt))
    period_s = every * dt
    rows = np.arange(0, col["t"].size, every)
    t = col["t"][rows]
    get = {name: a[rows] for name, a in col.items()}
    ekf = scenario.navigation.mode == "ekf"
    if ekf:
        vx = get["u_hat"] * np.cos(get["psi_hat"]) + get["current_n_hat"]
        vy = get["u_hat"] * np.sin(get["psi_hat"]) + get["current_e_hat"]
        beta = [wrap_angle(float(b)) for b in np.arctan2(vy, vx) - get["psi_f"]]
    else:
        vx = get["U"] * np.cos(get["chi"])
        vy = get["U"] * np.sin(get["chi"])
        beta = get["beta"].tolist()
    if origin is not None:
        lat, lon = ned_to_geodetic(get["x_hat"], get["y_hat"], *origin)
        lat, lon = np.atleast_1d(lat).tolist(), np.atleast_1d(lon).tolist()
    else:
        lat = lon = [None] * rows.size
    start_ns = round(start_unix_s * 1e9)

    def stamp(tk: float) -> int:
        return start_ns + round(tk * 1e9)

    yield "/meta", {
        "t": 0.0, "version": usvgnc.__version__, "source": "simulate",
        "law": scenario.guidance.law, "plant": scenario.vehicle.model,
        "rate_hz": float(rate_hz),
        "origin_lat_deg": None if origin is None else float(origin[0]),
        "origin_lon_deg": None if origin is None else float(origin[1]),
        "start_unix_s": float(start_unix_s), "config": scenario_toml(scenario, source),
    }, stamp(0.0)
    yield "/path", path_message(path, 0.0), stamp(0.0)
    events = {}
    for k, kind, detail in _events(t, get["mode"], get["leg"], get["direction"],
                                   get["nav_degraded"]):
        events.setdefault(k, []).append((kind, detail))
    g = {name: get[name].tolist() for name in (
        "x_hat", "y_hat", "psi_hat", "u_hat", "r_hat", "current_n_hat", "current_e_hat",
        "gps_age_s", "s", "s_dot", "s1_hat", "y1_hat", "phi", "c_c", "psi_f", "u_ref",
        "r_ref", "x", "y", "psi", "u", "v", "r", "n", "delta")}
    mode = get["mode"].astype(int).tolist()
    leg = get["leg"].astype(int).tolist()
    direction = get["direction"].astype(int).tolist()
    vx, vy, t_list = vx.tolist(), vy.tolist(), t.tolist()
    for k, tk in enumerate(t_list):
        ns = stamp(tk)
        p = path.at(g["s"][k], direction[k])
        yield "/navigation", {
            "t": tk, "x": g["x_hat"][k], "y": g["y_hat"][k], "psi": g["psi_hat"][k],
            "u": g["u_hat"][k], "r": g["r_hat"][k], "vx": vx[k], "vy": vy[k],
            "current_n": g["current_n_hat"][k], "current_e": g["current_e_hat"][k],
            "lat_deg": lat[k], "lon_deg": lon[k], "fix_age_s": g["gps_age_s"][k],
            "source": "sim"}, ns
        yield "/guidance", {
            "t": tk, "s": g["s"][k], "s_dot": g["s_dot"][k], "s1": g["s1_hat"][k],
            "y1": g["y1_hat"][k], "beta": beta[k], "phi": g["phi"][k], "c_c": g["c_c"][k],
            "psi_f": g["psi_f"][k], "x_p": p.x, "y_p": p.y, "u_ref": g["u_ref"][k],
            "r_ref": g["r_ref"][k], "mode": mode[k], "leg": leg[k],
            "direction": direction[k]}, ns
        yield "/command", {"t": tk, "vx": g["u_ref"][k], "yaw_rate": g["r_ref"][k],
                           "sent": True, "reason": "guided"}, ns
        yield "/vehicle", {"t": tk, "x": g["x"][k], "y": g["y"][k], "psi": g["psi"][k],
                           "u": g["u"][k], "v": g["v"][k], "r": g["r"][k], "n": g["n"][k],
                           "delta": g["delta"][k]}, ns
        yield "/timing", {"t": tk, "latency_s": 0.0, "period_s": period_s, "missed": 0,
                          "p50_s": 0.0, "p99_s": 0.0}, ns
        for kind, detail in events.get(k, ()):
            yield "/event", {"t": tk, "kind": kind, "detail": detail}, ns
    t_end = float(col["t"][-1])
    yield "/event", {"t": t_end, "kind": "end",
                     "detail": f"simulation ended at t = {t_end:g} s"}, stamp(t_end)


def write_simulation_log(file: str | os.PathLike, trajectory: pd.DataFrame,
                         scenario: Scenario, path: Path, *, source: str = "<scenario>",
                         origin: tuple[float, float] | None = None,
                         start_unix_s: float | None = None) -> FsPath:
    """Write the log of a simulated run (:func:`simulation_messages`) to ``file``.

    The file is written under a temporary name next to it and renamed into place (its
    folder is created), so a failure never leaves half a log. ``start_unix_s`` defaults
    to now. Returns the file.

    Raises
    ------
    ConfigError
        ``file`` names a directory, or a folder of its path is a file.
    OutputError
        The file cannot be written (permission, space: one line naming it).
    """
    with staged_simulation_log(file, trajectory, scenario, path, source=source,
                               origin=origin, start_unix_s=start_unix_s) as out:
        return out  # nothing to write beside it: leaving the block renames it into place


@contextlib.contextmanager
def staged_simulation_log(file: str | os.PathLike, trajectory: pd.DataFrame,
                          scenario: Scenario, path: Path, *, source: str = "<scenario>",
                          origin: tuple[float, float] | None = None,
                          start_unix_s: float | None = None) -> Iterator[FsPath]:
    """:func:`write_simulation_log` in two halves: the log is written under a temporary
    name on entry, renamed into place when the body ends without an error and deleted
    when it raises. ``usvgnc simulate --mcap`` publishes its output directory in the body,
    so the command writes both or neither. Yields the final file name."""
    out = check_log_file(file)
    tmp = out.with_name(f".{out.name}.tmp-{os.getpid()}")
    start = time.time() if start_unix_s is None else float(start_unix_s)
    try:
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            with LogWriter(tmp, flush_s=None) as log:
                for topic, msg, ns in simulation_messages(trajectory, scenario, path,
                                                          source=source, origin=origin,
                                                          start_unix_s=start):
                    log.write(topic, msg, ns)
        except OSError as exc:
            reason = exc.strerror or str(exc) or type(exc).__name__
            raise OutputError(f"{out}: cannot write the MCAP log ({reason}); nothing was "
                              "written there") from None
        yield out
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)


def config_value(config_toml: str, *keys: str) -> Any:
    """The value of the first dotted key (``"navigation.gps_timeout_s"``) found in a
    log's ``/meta`` configuration text; None when none is (or the text is no TOML)."""
    try:
        doc = tomllib.loads(config_toml)
    except tomllib.TOMLDecodeError:
        return None
    for key in keys:
        node: Any = doc
        for part in key.split("."):
            node = node.get(part) if isinstance(node, dict) else None
        if node is not None:
            return node
    return None
