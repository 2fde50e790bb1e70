"""MAVLink 2 message signing on the GCS link, with counted rejections.

pymavlink's own check updates a stream's timestamp before it verifies the signature,
so one forged packet with a far-future timestamp would lock the real GCS out; it also
counts replays and wrong keys together. :class:`SigningGuard` replaces that check on
our parser: signature first, then the per-(link, system, component) timestamp, and it
counts each kind of rejection. Unsigned messages pass only for the ids allowed
(HEARTBEAT and RADIO_STATUS by default, as the signing page recommends).

The key is the SHA-256 of a passphrase read from a file (MAVProxy's ``signing setup``
does the same), so keys live in neither configs nor command lines.
"""

from __future__ import annotations

import hashlib
import struct
from dataclasses import asdict, dataclass
from pathlib import Path

from cuv_hil.errors import ConfigError
from cuv_hil.mavlink.gcs.dialect import mavlink

_SIGNING_EPOCH_NS = 1_420_070_400 * 10**9  # 2015-01-01T00:00:00Z
_NEW_STREAM_WINDOW = 6_000_000  # 60 s in 10 µs units: how old a new stream's first timestamp may be


def key_from_passphrase(passphrase: str) -> bytes:
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def load_key(path: str | Path) -> bytes:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8").strip()
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{p}: cannot read the signing passphrase: {exc}") from None
    if not text:
        raise ConfigError(f"{p}: the signing passphrase file is empty")
    return key_from_passphrase(text)


def timestamp_10us(wall_ns: int) -> int:
    """The signing timestamp: 10 µs units since 2015-01-01 (from the wall clock, as the spec says)."""
    return max(0, (wall_ns - _SIGNING_EPOCH_NS) // 10_000)


@dataclass
class SigningCounters:
    signed_accepted: int = 0
    unsigned_accepted: int = 0  # allowed ids (HEARTBEAT, RADIO_STATUS)
    unsigned_rejected: int = 0
    bad_signature: int = 0  # wrong key or altered packet
    replayed: int = 0  # a valid signature with a timestamp not newer than the stream's last

    def as_dict(self) -> dict[str, int]:
        return asdict(self)


class SigningGuard:
    def __init__(self, key: bytes, *, link_id: int, unsigned_allowed: tuple[str, ...], initial_timestamp: int) -> None:
        if len(key) != 32:
            raise ConfigError("signing key must be 32 bytes")
        ids = []
        for name in unsigned_allowed:
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
            if msg_id is None:
                raise ConfigError(f"signing.unsigned_allowed: {name!r} is no MAVLink message name")
            ids.append(msg_id)
        self._key = key
        self._link_id = link_id
        self._allowed = frozenset(ids)
        self._initial_timestamp = initial_timestamp
        self._streams: dict[tuple[int, int, int], int] = {}
        self._signed_failed = False
        self._mav: mavlink.MAVLink | None = None
        self.counters = SigningCounters()

    def install(self, mav: mavlink.MAVLink) -> None:
        mav.signing.secret_key = self._key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = self._link_id
        mav.signing.timestamp = self._initial_timestamp
        mav.signing.allow_unsigned_callback = self._allow_unsigned
        mav.check_signature = self._check  # instance attribute: replaces pymavlink's check
        self._mav = mav

    def _check(self, msgbuf: bytearray, src_system: int, src_component: int) -> bool:
        assert self._mav is not None
        link_id = msgbuf[-13]
        (timestamp,) = struct.unpack("<Q", bytes(msgbuf[-12:-6]) + b"\0\0")
        digest = hashlib.sha256(self._key + bytes(msgbuf[:-6])).digest()[:6]
        if digest != bytes(msgbuf[-6:]):
            self.counters.bad_signature += 1
            self._signed_failed = True
            return False
        stream = (link_id, src_system, src_component)
        last = self._streams.get(stream)
        if (last is not None and timestamp <= last) or (
            last is None and timestamp + _NEW_STREAM_WINDOW < self._mav.signing.timestamp
        ):
            self.counters.replayed += 1
            self._signed_failed = True
            return False
        self._streams[stream] = timestamp
        self._mav.signing.timestamp = max(self._mav.signing.timestamp, timestamp)
        self.counters.signed_accepted += 1
        return True

    def _allow_unsigned(self, mav: object, msg_id: int) -> bool:
        allowed = msg_id in self._allowed
        if self._signed_failed:
            # pymavlink asks again after a failed signature: its rejection is already counted.
            self._signed_failed = False
            return allowed
        if allowed:
            self.counters.unsigned_accepted += 1
        else:
            self.counters.unsigned_rejected += 1
        return allowed
