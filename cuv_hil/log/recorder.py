"""The flight recorder: one process, one MCAP segment, JSON channels, zstd chunks.

Durability: every ``flush_period_ns`` of the injected clock (checked on each write and on
:meth:`Recorder.poll`) and whenever ``chunk_size`` bytes are pending, the chunk in progress
is closed and written with its message indexes (:class:`SegmentWriter`, the same layout
as ``mcap.writer.Writer`` with a cheaper per-message path). The file object has no
user-space buffer, so those bytes are in the kernel at once and survive a SIGKILL of the
process; there is no fsync, so a power cut may lose more. After a failed write the file
is cut back to the end of the last whole chunk, so the written/dropped counters are exact.

Failure: a file that cannot be created or written at start is a :class:`UserError`
naming the path and the reason. A write error in flight (disk full, I/O error) never
raises into the caller's loop: the recorder turns *degraded*, stops writing, keeps what
was already flushed (a truncated segment that ``cuv-hil log recover`` repairs) and counts
every message it drops from then on, including those of the unflushed chunk.
"""

from __future__ import annotations

import base64
import os
import platform
import struct
import threading
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any

import orjson

from cuv_hil.clock import Clock, wall_time_ns
from cuv_hil.errors import UserError
from cuv_hil.log.errors import LogSchemaError
from cuv_hil.log.schemas import KNOWN_SCHEMAS, LINK_BYTES, JsonSchema, infer_schema
from cuv_hil.log.segment_writer import SegmentWriter

PROFILE = "cuv-hil"
METADATA_NAME = "cuv-hil"
_ORJSON_OPTIONS = orjson.OPT_SERIALIZE_NUMPY
_VERSIONED = ("cuv-hil", "numpy", "pymavlink", "python-can", "mcap", "zstandard", "orjson")
_PROTOCOLS = frozenset({"mavlink", "can"})
_DIRECTIONS = frozenset({"rx", "tx"})


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages a flight depends on, for the metadata record."""
    found = {"python": platform.python_version()}
    for name in _VERSIONED:
        try:
            found[name] = version(name)
        except PackageNotFoundError:
            found[name] = "not installed"
    return found


def run_metadata(*, config: Any, seed: int, argv: list[str] | tuple[str, ...], segment: str, **extra: Any) -> dict:
    """The metadata a flight's segment carries: config (a dict or a pydantic model), seed,
    command line and segment name (``plant``, ``autopilot``, ...). Versions and the wall-clock
    start are added by :class:`Recorder`.
    """
    if hasattr(config, "model_dump"):
        config = config.model_dump(mode="json")
    return {"config": config, "seed": seed, "command_line": list(argv), "segment": segment, **extra}


def _as_text(value: Any) -> str:
    return value if isinstance(value, str) else orjson.dumps(value, option=_ORJSON_OPTIONS).decode()


class _DirectFile:
    """A file with no user-space buffer: each write reaches the kernel or raises, so the
    file can be cut back to the end of the last whole chunk after a failed write, and a
    SIGKILL loses nothing that was written. The writer writes once per chunk."""

    def __init__(self, path: Path, *, overwrite: bool) -> None:
        flags = os.O_WRONLY | os.O_CREAT | (os.O_TRUNC if overwrite else os.O_EXCL)
        self._fd = os.open(path, flags | getattr(os, "O_CLOEXEC", 0), 0o644)
        self._pos = 0

    def write(self, data: bytes | memoryview) -> int:
        view = memoryview(data)
        while view:
            n = os.write(self._fd, view)
            self._pos += n
            view = view[n:]
        return len(data)

    def tell(self) -> int:
        return self._pos

    def cut(self, size: int) -> None:
        """Drop the torn tail after a failed write (a device such as /dev/full cannot be cut)."""
        try:
            os.ftruncate(self._fd, size)
            os.lseek(self._fd, size, os.SEEK_SET)
            self._pos = size
        except OSError:
            pass

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


@dataclass(frozen=True)
class _Channel:
    id: int
    schema_name: str


@dataclass(frozen=True)
class RecorderStats:
    """Counters for the run summary: messages in the file per topic, and those lost."""

    written: dict[str, int]
    dropped: dict[str, int]
    degraded: bool
    error: str | None = None
    chunks_flushed: int = 0
    warnings: tuple[str, ...] = field(default=())


class Recorder:
    """Write one MCAP segment. ``log_time`` of every message is the caller's ``t_ns``
    (simulated time); ``publish_time`` is the same unless given.

    Usable as a context manager; :meth:`close` is idempotent. A lock makes every method
    safe to call from several threads (it costs ~0.1 us uncontended).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        metadata: Mapping[str, Any],
        clock: Clock,
        profile: str = PROFILE,
        flush_period_ns: int = 1_000_000_000,
        chunk_size: int = 1 << 20,
        overwrite: bool = False,
    ) -> None:
        if flush_period_ns <= 0:
            raise ValueError("flush_period_ns must be > 0")
        self.path = Path(path)
        self._clock = clock
        self._flush_period_ns = int(flush_period_ns)
        self._chunk_size = int(chunk_size)
        self._lock = threading.Lock()
        self._channels: dict[str, _Channel] = {}
        self._schemas: dict[str, tuple[int, bytes]] = {}  # name -> (id, schema JSON)
        self._written: Counter[str] = Counter()  # flushed to the file
        self._pending: Counter[str] = Counter()  # in the open chunk
        self._dropped: Counter[str] = Counter()
        self._chunks_flushed = 0
        self._error: str | None = None
        self._closed = False
        try:
            self._file = _DirectFile(self.path, overwrite=overwrite)
        except OSError as exc:
            raise UserError(f"cannot create flight log {self.path}: {exc.strerror or exc}") from exc
        self._writer = SegmentWriter(self._file)
        self._last_flush_ns = clock.now_ns()
        versions = package_versions()
        record = {key: _as_text(value) for key, value in metadata.items()}
        record.setdefault("versions", _as_text(versions))
        record.setdefault("start_wall_ns", str(wall_time_ns()))
        try:  # unbuffered: a full disk or a dead device is an error here, at start
            self._writer.start(profile=profile, library=f"cuv-hil/{versions['cuv-hil']}")
            self._writer.add_metadata(METADATA_NAME, record)
        except OSError as exc:
            self._abandon_at_start()
            raise UserError(f"cannot write flight log {self.path}: {exc.strerror or exc}") from exc

    def _abandon_at_start(self) -> None:
        self._file.close()
        if self.path.is_file():  # never unlink a device such as /dev/full
            self.path.unlink(missing_ok=True)

    # -- channels ---------------------------------------------------------------------

    def channel(self, topic: str, schema_name: str, json_schema: JsonSchema | None = None) -> None:
        """Declare ``topic`` with a named JSON schema (a known one if ``json_schema`` is None).

        Declaring the same topic again with the same schema name is a no-op; with another,
        a :class:`LogSchemaError`.
        """
        with self._lock:
            self._declare(topic, schema_name, json_schema)

    def _declare(self, topic: str, schema_name: str, json_schema: JsonSchema | None) -> _Channel:
        existing = self._channels.get(topic)
        if existing is not None:
            if existing.schema_name != schema_name:
                raise LogSchemaError(f"topic {topic!r} has schema {existing.schema_name!r}, not {schema_name!r}")
            return existing
        if json_schema is None:
            json_schema = KNOWN_SCHEMAS.get(schema_name)
            if json_schema is None:
                raise LogSchemaError(f"schema {schema_name!r} is not known: give its JSON schema")
        data = orjson.dumps(json_schema, option=orjson.OPT_SORT_KEYS)
        known = self._schemas.get(schema_name)
        if known is None:
            known = (self._writer.register_schema(schema_name, "jsonschema", data), data)
            self._schemas[schema_name] = known
        elif known[1] != data:
            raise LogSchemaError(f"schema {schema_name!r} is already registered with another layout")
        channel = _Channel(self._writer.register_channel(topic, "json", known[0]), schema_name)
        self._channels[topic] = channel
        return channel

    # -- writing ----------------------------------------------------------------------

    def write(
        self,
        topic: str,
        t_ns: int,
        message: Mapping[str, Any],
        *,
        schema_name: str | None = None,
        publish_ns: int | None = None,
    ) -> bool:
        """Log ``message`` (a JSON-able dict; numpy values allowed) at simulated ``t_ns``.

        An undeclared topic gets a known schema by ``schema_name``, or one inferred from
        this first message (named ``schema_name`` or after the topic). Returns False when
        the message was dropped (degraded recorder).
        """
        with self._lock:
            channel = self._channels.get(topic)
            if channel is None:
                channel = self._declare_first(topic, message, schema_name)
            elif schema_name is not None and schema_name != channel.schema_name:
                raise LogSchemaError(f"topic {topic!r} has schema {channel.schema_name!r}, not {schema_name!r}")
            try:
                data = orjson.dumps(message, option=_ORJSON_OPTIONS)
            except TypeError as exc:
                raise LogSchemaError(f"message on {topic!r} is not JSON-able: {exc}") from exc
            return self._add(topic, channel.id, t_ns, data, publish_ns)

    def _declare_first(self, topic: str, message: Mapping[str, Any], schema_name: str | None) -> _Channel:
        if schema_name is not None and schema_name in KNOWN_SCHEMAS:
            return self._declare(topic, schema_name, None)
        name = schema_name or "cuv_hil.inferred" + topic.replace("/", ".")
        try:
            inferred = infer_schema(message, title=name)
        except TypeError as exc:
            raise LogSchemaError(f"message on {topic!r}: {exc}") from exc
        return self._declare(topic, name, inferred)

    def write_raw(
        self,
        topic: str,
        t_ns: int,
        data: bytes,
        *,
        protocol: str,
        link: str,
        direction: str,
        ids: Mapping[str, int] | None = None,
        publish_ns: int | None = None,
    ) -> bool:
        """Log bytes that crossed a link: one MAVLink datagram, or one CAN frame's payload
        (its identifier in ``ids``, e.g. ``{"can_id": 0x1401, "extended": 1}``).

        Stored as a ``cuv_hil.LinkBytes`` JSON message with the bytes in base64 (Foxglove
        shows it decoded; replay and ``--tlog`` export read it back exactly).
        """
        if protocol not in _PROTOCOLS or direction not in _DIRECTIONS:
            raise LogSchemaError(f"write_raw: protocol must be one of {sorted(_PROTOCOLS)}, direction rx|tx")
        message = {
            "protocol": protocol,
            "link": link,
            "direction": direction,
            "size": len(data),
            "data": base64.b64encode(data).decode("ascii"),
            "ids": dict(ids) if ids else {},
        }
        with self._lock:
            channel = self._channels.get(topic) or self._declare(topic, LINK_BYTES, None)
            if channel.schema_name != LINK_BYTES:
                raise LogSchemaError(f"topic {topic!r} has schema {channel.schema_name!r}, not {LINK_BYTES!r}")
            return self._add(topic, channel.id, t_ns, orjson.dumps(message), publish_ns)

    def _add(self, topic: str, channel_id: int, t_ns: int, data: bytes, publish_ns: int | None) -> bool:
        if self._error is not None or self._closed:
            self._dropped[topic] += 1
            return False
        # add_message only appends to the chunk in memory: I/O happens in _flush
        try:
            self._writer.add_message(channel_id, t_ns, data, t_ns if publish_ns is None else publish_ns)
        except struct.error as exc:
            raise LogSchemaError(f"message on {topic!r}: times must be integer ns in [0, 2**64): {exc}") from exc
        self._pending[topic] += 1
        now_ns = self._clock.now_ns()
        if now_ns - self._last_flush_ns >= self._flush_period_ns or self._writer.pending_bytes >= self._chunk_size:
            self._flush(now_ns)
        return self._error is None

    def attach(self, name: str, data: bytes, media_type: str = "application/octet-stream") -> bool:
        """Store a file (a config, a mission) in the log; False when dropped (degraded)."""
        with self._lock:
            if self._error is not None or self._closed:
                return False
            durable = self._file.tell()
            try:
                self._writer.add_attachment(wall_time_ns(), self._clock.now_ns(), name, media_type, bytes(data))
            except OSError as exc:
                self._file.cut(durable)
                self._degrade(exc)
                return False
            return True

    def attach_file(self, path: str | os.PathLike, name: str | None = None) -> bool:
        """Attach a text or binary file; YAML and JSON get their media type."""
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as exc:
            raise UserError(f"cannot attach {path} to the flight log: {exc.strerror or exc}") from exc
        media_type = {".yaml": "application/yaml", ".yml": "application/yaml", ".json": "application/json"}.get(
            path.suffix.lower(), "application/octet-stream"
        )
        return self.attach(name or path.name, data, media_type)

    # -- durability -------------------------------------------------------------------

    def poll(self) -> None:
        """Flush if a period has passed; call it from a loop that may stop writing for a while."""
        with self._lock:
            now_ns = self._clock.now_ns()
            if self._error is None and not self._closed and now_ns - self._last_flush_ns >= self._flush_period_ns:
                self._flush(now_ns)

    def flush(self) -> None:
        """Close the chunk in progress and push it to the kernel now."""
        with self._lock:
            if self._error is None and not self._closed:
                self._flush(self._clock.now_ns())

    def _flush(self, now_ns: int) -> None:
        self._last_flush_ns = now_ns
        if not self._pending:
            return
        durable = self._file.tell()
        try:
            self._writer.flush()
        except OSError as exc:
            self._file.cut(durable)
            self._degrade(exc)
            return
        self._written.update(self._pending)
        self._pending.clear()
        self._chunks_flushed += 1

    def _degrade(self, exc: OSError) -> None:
        # the open chunk never reached the file whole: its messages are lost
        self._error = f"{self.path}: {exc.strerror or exc}"
        self._dropped.update(self._pending)
        self._pending.clear()

    # -- state ------------------------------------------------------------------------

    @property
    def degraded(self) -> bool:
        """True after a write error: the log stopped growing and messages are being dropped."""
        return self._error is not None

    @property
    def warning(self) -> str | None:
        """A loud one-line warning for the run summary, or None while healthy."""
        if self._error is None:
            return None
        lost = sum(self._dropped.values())
        return f"FLIGHT LOG DEGRADED: {self._error}; {lost} messages dropped (recover the segment with 'cuv-hil log recover')"

    def stats(self) -> RecorderStats:
        with self._lock:
            return RecorderStats(
                written=dict(self._written),
                dropped=dict(self._dropped),
                degraded=self._error is not None,
                error=self._error,
                chunks_flushed=self._chunks_flushed,
                warnings=() if self.warning is None else (self.warning,),
            )

    def close(self) -> RecorderStats:
        """Finish the file (summary and indexes); idempotent. Never raises on I/O errors."""
        with self._lock:
            if not self._closed:
                if self._error is None:
                    durable = self._file.tell()
                    try:
                        self._writer.finish()
                        self._written.update(self._pending)
                        self._pending.clear()
                    except OSError as exc:
                        self._file.cut(durable)
                        self._degrade(exc)
                self._closed = True
                self._file.close()
        return self.stats()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
