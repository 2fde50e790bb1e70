"""Replay a logged flight through a fresh autopilot and compare, as PX4's ekf2 replay does.

The input is what the autopilot received on the HIL link: the raw datagrams of
``/autopilot/link/hil`` (direction ``rx``), in log order, with their simulated times.
They are sent over a loopback UDP socket to a new :class:`AutopilotProcess` built by
``system.build_autopilot`` from the logged config (or another one, or with overrides),
which is stepped in this process after each datagram (without its GCS link, whose
input is not replayed), as fast as possible or paced at
``speed`` x the logged time. Its answers are compared byte for byte with the logged
ones (``/autopilot/link/hil``, ``tx``); its estimates with the logged estimates.

The replay is open loop: the plant does not react to changed outputs, so what a changed
parameter does is seen in the estimate (against the logged truth), in the commands and
in the effort, on exactly the inputs of the flight.
"""

from __future__ import annotations

import binascii
import json
import math
import struct
from dataclasses import dataclass, field
from typing import Any, Callable

import orjson

from cuv_hil.clock import MonotonicClock
from cuv_hil.config import from_mapping, with_overrides
from cuv_hil.errors import ConfigError, UserError
from cuv_hil.log import FlightLog, open_log
from cuv_hil.log.errors import DamagedLogError
from cuv_hil.log.expand import is_compact, link_message
from cuv_hil.log.recorder import Recorder, run_metadata
from cuv_hil.mission.replay_link import ReplayLink

HIL_TOPIC = "/autopilot/link/hil"
#: what replay reads of a log: the input and answers, the estimates, the thrusts, the truth
REPLAY_TOPICS = (HIL_TOPIC, "/autopilot/estimate", "/autopilot/output", "/plant/truth")
_SEGMENTS = ("autopilot", "single-process")


@dataclass
class Flight:
    """What replay needs of a log: the autopilot's input and outputs, its estimates, the truth."""

    rx: list[tuple[int, bytes]] = field(default_factory=list)  # (t_ns, datagram) the autopilot received
    tx: list[bytes] = field(default_factory=list)  # its answers
    estimates: dict[int, tuple[float, float, float]] = field(default_factory=dict)  # t -> north, east, heading
    thrusts: dict[int, tuple[float, ...]] = field(default_factory=dict)  # t -> six thrusts (N)
    truth: dict[int, tuple[float, float, float]] = field(default_factory=dict)  # t -> north, east, heading
    config: dict | None = None
    damage: str | None = None
    defaults_filled: list[str] = field(default_factory=list)  # parameters the log predates: today's defaults


def read_flight(log: FlightLog, progress: Callable[[int, int], None] | None = None) -> Flight:
    """The replay's view of a log; a damaged log gives what is readable (and says so).

    ``progress(done, total)`` in messages of the topics read, every 1 % or so. Only the four
    topics' records are built and decoded (a finished log keeps them in chunks of their own:
    ``log.merge.OWN_CHUNK_TOPICS``; open the log with ``check_chunks=False`` and no other chunk
    is even decompressed).
    """
    flight = Flight()
    for name, meta in log.metadata:
        if name == "cuv-hil" and meta.get("segment") in _SEGMENTS and "config" in meta:
            flight.config = json.loads(meta["config"])
    channels = log.channels
    topics = {c.topic for c in channels.values()}
    if HIL_TOPIC not in topics:
        raise UserError(f"{log.path}: no {HIL_TOPIC} topic (the autopilot's HIL link bytes): nothing to replay")
    wanted = [t for t in REPLAY_TOPICS if t in topics]
    for channel in channels.values():
        if channel.topic in wanted and channel.message_encoding != "json" and not is_compact(channel):
            raise UserError(f"{log.path}: topic {channel.topic!r} is encoded as {channel.message_encoding!r}, not json")
    total = sum(t.count for t in log.summary().topics if t.topic in wanted)
    every = max(1, total // 100)
    rx, tx, estimates, thrusts, truth = flight.rx, flight.tx, flight.estimates, flight.thrusts, flight.truth
    loads, b64decode = orjson.loads, binascii.a2b_base64  # base64.b64decode's checks cost more than the decoding
    for i, (channel, raw) in enumerate(log.raw_messages(wanted, allow_damaged=True)):
        if progress is not None and i % every == 0:
            progress(i, total)
        topic, t_ns = channel.topic, raw.log_time
        try:
            d = loads(raw.data) if channel.message_encoding == "json" else link_message(channel, raw.data)
        except (ValueError, struct.error) as exc:  # orjson's decode error is a ValueError
            raise DamagedLogError(f"{log.path}: a message on {topic!r} at t={t_ns} ns does not decode: {exc}", offset=-1) from exc
        if topic == HIL_TOPIC:
            data = b64decode(d["data"])
            (rx.append((t_ns, data)) if d["direction"] == "rx" else tx.append(data))
        elif topic == "/autopilot/estimate":
            estimates[t_ns] = (d["north_m"], d["east_m"], d["heading_rad"])
        elif topic == "/autopilot/output":
            thrusts[t_ns] = tuple(d["thrust_n"])
        else:
            eta = d["eta"]
            truth[t_ns] = (eta[0], eta[1], eta[5])
    if progress is not None:
        progress(total, total)
    error = log.damage_error()
    flight.damage = None if error is None else str(error)
    return flight


@dataclass
class Replayed:
    """What the fresh autopilot did, per control step (keyed by simulated time, as the log is)."""

    estimates: dict[int, tuple[float, float, float]] = field(default_factory=dict)
    thrusts: dict[int, tuple[float, ...]] = field(default_factory=dict)

    def take(self, process) -> None:
        """The step just taken: its thrusts, and the estimate as telemetry logs it."""
        self.thrusts[process.t_ns] = tuple(process.thrust_n)
        estimator = getattr(process.navigator, "estimator", None)
        est = estimator.estimate() if estimator is not None else None
        if est is not None:
            self.estimates[process.t_ns] = (est.north_m, est.east_m, est.heading_rad)


def replay_config(flight: Flight, *, config=None, overrides: dict[str, Any] | None = None):
    """The logged run config (or ``config``), with ``overrides`` (dotted names) applied.

    A log written before a parameter existed lacks it: such parameters take today's default
    (``configs/default.yaml``) and are named in ``flight.defaults_filled``, also those the
    config model would fill silently with a default of its own (``guidance.speed_limit_mps``);
    a logged config that is wrong otherwise is an error, as before.
    """
    from cuv_hil.system import RunConfig, load_run_config

    if config is None:
        if flight.config is None:
            raise UserError("the log carries no autopilot config (metadata 'config'): give one with --config")
        merged, filled = _with_missing(flight.config, load_run_config().model_dump(mode="json"), RunConfig)
        try:
            config = from_mapping(merged, RunConfig, source="the log's metadata")
        except ConfigError:
            if filled:  # the logged config's own error, not one the filled defaults made
                from_mapping(flight.config, RunConfig, source="the log's metadata")
            raise
        flight.defaults_filled = filled
    return with_overrides(config, overrides) if overrides else config


def _with_missing(logged: Any, default: Any, model: Any, prefix: str = "") -> tuple[Any, list[str]]:
    """``logged`` with every field of ``model`` it lacks taken from ``default``; the dotted names taken.

    It descends only into fields that are themselves a model (or a model or None): the keys
    of a union of models (a reference of another kind than the default's) are the log's own,
    not missing ones."""
    if not (isinstance(logged, dict) and isinstance(default, dict)):
        return logged, []
    out, filled = dict(logged), []
    for key, value in default.items():
        if key not in logged:
            out[key] = value
            filled.append(prefix + key)
            continue
        field_info = model.model_fields.get(key)
        sub = _single_model(field_info.annotation) if field_info is not None else None
        if sub is not None:
            out[key], more = _with_missing(logged[key], value, sub, f"{prefix}{key}.")
            filled += more
    return out, filled


def _single_model(annotation: Any) -> Any:
    """The model class of a field typed ``Model`` or ``Model | None``; None for anything else."""
    import types
    import typing

    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        annotation = args[0] if len(args) == 1 else None
    return annotation if isinstance(annotation, type) and hasattr(annotation, "model_fields") else None


def build_replay_autopilot(config, *, recorder=None) -> tuple:
    """A fresh autopilot as ``system.build_autopilot`` builds it, on a :class:`ReplayLink`, and no GCS link.

    The GCS link's input is not replayed (and a live ground station would see the replay).
    """
    from cuv_hil.autopilot.process import AutopilotProcess
    from cuv_hil.system import build_navigator, build_reference

    a = config.autopilot
    link = ReplayLink(name="autopilot→plant (replay)", source_system=a.system_id, source_component=a.component_id,
                      peer=(a.plant_system_id, a.plant_component_id))
    navigator = build_navigator(a.navigation, a.estimator)
    if a.reference is not None:
        navigator.set_reference(build_reference(a.reference, a.navigation.guidance))
    process = AutopilotProcess(a, link=link, navigator=navigator, recorder=recorder)
    return process, link


def run_replay(
    flight: Flight,
    config,
    *,
    speed: float | None = None,
    out: str | None = None,
    argv: tuple[str, ...] = (),
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[bytes], Replayed, float]:
    """Feed the flight's input to a fresh autopilot; its answers, what it did, wall seconds.

    Each logged datagram is parsed as the autopilot's link parses one and its messages are
    handled by the process, in log order; the answers are what the process sent. Without
    ``out`` the autopilot logs nothing (replay at full speed); with it, everything.
    """
    from cuv_hil.launch import FollowClock

    config = with_overrides(config, {"autopilot.gcs": None})
    recorder = None
    log_clock = FollowClock()
    if out is not None:
        meta = run_metadata(config=config, seed=config.seed, argv=argv, segment="replay")
        recorder = Recorder(out, metadata=meta, clock=log_clock)
    replayed = Replayed()
    try:
        process, link = build_replay_autopilot(config, recorder=recorder)
        log_clock.source = lambda: process.t_ns
        clock = MonotonicClock(speed) if speed else None
        wall = MonotonicClock()
        t0_ns = flight.rx[0][0] if flight.rx else 0
        total = len(flight.rx)
        every = max(1, total // 200)  # progress: 200 updates, whatever the length
        counters, handle, feed, take = process.counters, process.handle, link.feed, replayed.take
        for i, (t_ns, data) in enumerate(flight.rx):
            if clock is not None:
                clock.sleep_until_ns(t_ns - t0_ns)
            steps = counters.steps
            for msg in feed(data):
                handle(msg)
            if counters.steps != steps:
                take(process)
            if progress is not None and (i % every == 0 or i + 1 == total):
                progress(i + 1, total)
        wall_s = wall.now_ns() / 1e9
    finally:
        if recorder is not None:
            recorder.close()
    return link.sent, replayed, wall_s


def _position_errors(estimates: dict, truth: dict) -> dict:
    errors, heading = [], []
    for t_ns, (n, e, psi) in estimates.items():
        true = truth.get(t_ns)
        if true is None:
            continue
        errors.append(math.hypot(n - true[0], e - true[1]))
        heading.append(math.remainder(psi - true[2], math.tau))
    if not errors:
        return {"samples": 0}
    return {
        "samples": len(errors),
        "position_rms_m": math.sqrt(sum(x * x for x in errors) / len(errors)),
        "position_max_m": max(errors),
        "heading_rms_deg": math.degrees(math.sqrt(sum(x * x for x in heading) / len(heading))),
    }


def _effort(thrusts: dict[int, tuple[float, ...]]) -> float:
    """∫ Σ thrust² dt (N²·s) over the steps, each held until the next."""
    times = sorted(thrusts)
    return sum(sum(f * f for f in thrusts[a]) * (b - a) * 1e-9 for a, b in zip(times, times[1:]))


def compare(flight: Flight, answers: list[bytes], replayed: Replayed) -> dict:
    """Logged vs replayed: outputs byte for byte, estimates, commands and effort."""
    first_diff = next((i for i, (a, b) in enumerate(zip(flight.tx, answers)) if a != b), None)
    # a damaged log may end between a datagram and its logged answer: compare what both have
    if first_diff is None and len(flight.tx) != len(answers) and not (flight.damage and len(answers) > len(flight.tx)):
        first_diff = min(len(flight.tx), len(answers))
    outputs_identical = first_diff is None
    estimates_identical = all(replayed.estimates.get(t) == v for t, v in flight.estimates.items()) and (
        bool(flight.damage) or len(flight.estimates) == len(replayed.estimates))
    common = sorted(set(flight.thrusts) & set(replayed.thrusts))
    diffs = [max(abs(a - b) for a, b in zip(flight.thrusts[t], replayed.thrusts[t])) for t in common]
    return {
        "identical": outputs_identical and estimates_identical,
        "outputs": {
            "identical": outputs_identical,
            "logged": len(flight.tx),
            "replayed": len(answers),
            "first_difference": first_diff,  # index of the first answer that differs (None: none)
            "max_thrust_difference_n": max(diffs, default=0.0),
        },
        "estimate": {
            "identical": estimates_identical,
            "logged": _position_errors(flight.estimates, flight.truth),
            "replayed": _position_errors(replayed.estimates, flight.truth),
        },
        "effort_n2s": {"logged": _effort(flight.thrusts), "replayed": _effort(replayed.thrusts)},
    }


def replay(
    path: str,
    *,
    config=None,
    overrides: dict[str, Any] | None = None,
    speed: float | None = None,
    out: str | None = None,
    argv: tuple[str, ...] = (),
    progress: Callable[[str, int, int], None] | None = None,
) -> dict:
    """Replay ``path``; the comparison as a dict (``identical``, outputs, estimate, effort)."""
    # only the replay's chunks are decompressed (and checked: damage found there is reported)
    log = open_log(path, None if progress is None else lambda done, total: progress("reading", done, total), check_chunks=False)
    flight = read_flight(log, None if progress is None else lambda done, total: progress("decoding", done, total))
    if not flight.rx:
        raise UserError(f"{path}: {HIL_TOPIC} holds no received datagram: nothing to replay")
    cfg = replay_config(flight, config=config, overrides=overrides)
    answers, replayed, wall_s = run_replay(
        flight, cfg, speed=speed, out=out, argv=argv,
        progress=None if progress is None else lambda done, total: progress("replaying", done, total),
    )
    result = compare(flight, answers, replayed)
    sim_s = (flight.rx[-1][0] - flight.rx[0][0]) / 1e9
    result.update({
        "log": str(path),
        "datagrams": len(flight.rx),
        "sim_time_s": sim_s,
        "wall_time_s": wall_s,
        "speed_x": sim_s / wall_s if wall_s > 0 else None,
        "overrides": dict(overrides or {}),
        "out": out,
        "damaged": flight.damage,
        "defaults_filled": flight.defaults_filled,
    })
    return result
