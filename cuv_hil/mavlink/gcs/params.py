"""The parameter protocol over an injected store, with the values persisted to a file.

- Every parameter is MAV_PARAM_TYPE_REAL32 (QGroundControl, MAVSDK and MAVProxy decode
  integer types differently for a generic autopilot); ``param_index`` is the position
  in the store's definitions, so ``param_count`` and indices never change while running.
- A list is sent paced (``send_rate_hz``, ``burst``) so a GCS socket is not flooded.
- PARAM_SET is always answered with PARAM_VALUE: the new value, or the unchanged one
  when the set is refused (out of range, not finite, refused by the store), plus a
  STATUSTEXT saying why. An unknown name gets no PARAM_VALUE (there is none to send)
  but a STATUSTEXT.
- Persistence: a JSON object ``{name: value}`` written atomically after every accepted
  set. A file that cannot be read, is not such an object, or holds a value outside its
  parameter's bounds stops the start with one line naming the file (a vehicle must not
  quietly fly defaults its operator believes were tuned). Names the store no longer has
  are skipped with a STATUSTEXT warning.
"""

from __future__ import annotations

import json
import math
import os
from collections import OrderedDict
from pathlib import Path
from typing import Sequence

from cuv_hil.errors import ConfigError
from cuv_hil.mavlink.gcs.dialect import Message, mavlink
from cuv_hil.mavlink.gcs.status import statustext
from cuv_hil.mavlink.gcs.vehicle import ParamDef, ParamStore

NAME_LEN = 16


class ParamFile:
    """``{name: value}`` JSON, replaced atomically (write to a temporary file, then rename)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def load(self) -> dict[str, float]:
        if not self.path.exists():
            return {}
        try:
            data = json.loads(self.path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise ConfigError(f"{self.path}: parameter file is corrupt ({exc}); fix or delete it") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{self.path}: parameter file must be a JSON object of name: number")
        for name, value in data.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ConfigError(f"{self.path}: {name} = {value!r}: must be a finite number")
        return {k: float(v) for k, v in data.items()}

    def save(self, values: dict[str, float]) -> None:
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(values, indent=1, sort_keys=True) + "\n", encoding="utf-8")
        os.replace(tmp, self.path)


def check_definitions(defs: Sequence[ParamDef]) -> None:
    seen: set[str] = set()
    for d in defs:
        if not d.name or len(d.name.encode()) > NAME_LEN:
            raise ConfigError(f"parameter {d.name!r}: names must be 1..{NAME_LEN} characters")
        if d.name in seen:
            raise ConfigError(f"parameter {d.name!r}: defined twice")
        if not (d.min <= d.default <= d.max):
            raise ConfigError(f"parameter {d.name}: default {d.default} outside [{d.min}, {d.max}]")
        seen.add(d.name)


class ParameterService:
    def __init__(
        self, store: ParamStore, file: ParamFile | None, *, send_rate_hz: float, burst: int
    ) -> None:
        self._store = store
        self._defs = tuple(store.definitions())
        check_definitions(self._defs)
        self._index = {d.name: i for i, d in enumerate(self._defs)}
        self._file = file
        self._period_ns = int(1e9 / send_rate_hz)
        self._burst = burst
        self._tokens = float(burst)
        self._refill_ns: int | None = None
        self._queue: OrderedDict[int, None] = OrderedDict()  # indices still to send, each once
        self._pending_text: list[Message] = []
        self.refused_sets = 0
        self.unknown_requests = 0
        if file is not None:
            self._restore(file)

    def _restore(self, file: ParamFile) -> None:
        for name, value in file.load().items():
            i = self._index.get(name)
            if i is None:
                self._pending_text += statustext(
                    mavlink.MAV_SEVERITY_WARNING, f"{file.path.name}: unknown parameter {name} ignored"
                )
                continue
            d = self._defs[i]
            if not (d.min <= value <= d.max):
                raise ConfigError(f"{file.path}: {name} = {value:g}: outside [{d.min:g}, {d.max:g}]")
            ok, reason = self._store.set(name, value)
            if not ok:
                raise ConfigError(f"{file.path}: {name} = {value:g}: refused: {reason}")

    @property
    def count(self) -> int:
        return len(self._defs)

    def _value(self, i: int) -> Message:
        d = self._defs[i]
        return mavlink.MAVLink_param_value_message(
            d.name.encode(), float(self._store.get(d.name)), mavlink.MAV_PARAM_TYPE_REAL32, len(self._defs), i
        )

    def handle(self, msg: Message, now_ns: int) -> list[Message]:
        kind = msg.get_type()
        if kind == "PARAM_REQUEST_LIST":
            for i in range(len(self._defs)):
                self._queue[i] = None
            return []
        if kind == "PARAM_REQUEST_READ":
            i = self._lookup(msg.param_index, msg.param_id)
            return [self._value(i)] if i is not None else []
        if kind == "PARAM_SET":
            return self._set(msg)
        return []

    def _lookup(self, index: int, name: str) -> int | None:
        if index >= 0:
            if index < len(self._defs):
                return index
        elif name in self._index:
            return self._index[name]
        self.unknown_requests += 1
        return None

    def _set(self, msg: Message) -> list[Message]:
        name = msg.param_id
        i = self._index.get(name)
        if i is None:
            self.unknown_requests += 1
            return statustext(mavlink.MAV_SEVERITY_WARNING, f"No parameter {name}")
        d = self._defs[i]
        value = float(msg.param_value)
        reason = ""
        if not math.isfinite(value):
            reason = f"{name}: {value} is not a number"
        elif not (d.min <= value <= d.max):
            reason = f"{name} {value:g} outside [{d.min:g}, {d.max:g}]"
        else:
            ok, why = self._store.set(name, value)
            if not ok:
                reason = f"{name} refused: {why}"
        if reason:
            self.refused_sets += 1
            return [self._value(i)] + statustext(mavlink.MAV_SEVERITY_WARNING, reason)
        if self._file is not None:
            self._file.save({dd.name: float(self._store.get(dd.name)) for dd in self._defs})
        return [self._value(i)]

    def poll(self, now_ns: int) -> list[Message]:
        out, self._pending_text = self._pending_text, []
        if not self._queue:
            self._refill_ns = None
            return out
        if self._refill_ns is None:
            self._refill_ns = now_ns
        gained = (now_ns - self._refill_ns) / self._period_ns
        self._tokens = min(float(self._burst), self._tokens + gained)
        self._refill_ns = now_ns
        while self._queue and self._tokens >= 1.0:
            i, _ = self._queue.popitem(last=False)
            out.append(self._value(i))
            self._tokens -= 1.0
        return out
