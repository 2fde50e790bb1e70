"""Replay a logged flight through a fresh autopilot and compare, as PX4's ekf2 replay does.

The input is what the autopilot received on the HIL link: the raw datagrams of
``/autopilot/link/hil`` (direction ``rx``), in log order, with their simulated times.
They are fed through a :class:`ReplayLink` (no socket) to a new :class:`AutopilotProcess`
built as ``system.build_autopilot`` builds it from the logged config (or another one, or
with overrides), which is stepped in this process after each datagram (without its GCS
link, whose input is not replayed), as fast as possible or paced at ``speed`` x the logged
time. Its answers are compared byte for byte with the logged ones (``/autopilot/link/hil``,
``tx``); its estimates with the logged estimates.

``replay`` reads the log in a forked child while the loop runs
(:mod:`cuv_hil.mission.replay_read`): decoding the four topics costs about what the loop
does, and the loop takes one core of two. The comparison reads arrays (:func:`compare`),
with the figures of the per-sample computation, bit for bit.

The replay is open loop: the plant does not react to changed outputs, so what a changed
parameter does is seen in the estimate (against the logged truth), in the commands and
in the effort, on exactly the inputs of the flight.
"""

from __future__ import annotations

import gc
import json
import math
import os
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from itertools import chain, repeat
from typing import Any, Callable

import numpy as np

from cuv_hil.clock import MonotonicClock
from cuv_hil.errors import ConfigError, UserError
from cuv_hil.log import FlightLog, open_log
from cuv_hil.log.recorder import Recorder, run_metadata
# the config (pydantic), the link (pymavlink) and the autopilot are imported where they are used:
# ``replay`` forks its log reader first, and imports them while the child indexes the log
from cuv_hil.mission.replay_read import (  # noqa: F401  (HIL_TOPIC, REPLAY_TOPICS: this module's names too)
    HIL_TOPIC,
    REPLAY_TOPICS,
    Columns,
    ReaderChild,
    Track,
    check_replayable,
    decode,
    logged_config,
    topic_total,
)

@dataclass
class Flight:
    """What replay needs of a log: the autopilot's input and outputs, its estimates, the truth."""

    rx: list[tuple[int, bytes]] = field(default_factory=list)  # (t_ns, datagram) the autopilot received
    tx: list[bytes] = field(default_factory=list)  # its answers
    estimates: Track = field(default_factory=Track)  # north, east, heading
    thrusts: Track = field(default_factory=Track)  # six thrusts (N)
    truth: Track = field(default_factory=Track)  # north, east, heading
    config: dict | None = None
    damage: str | None = None
    defaults_filled: list[str] = field(default_factory=list)  # parameters the log predates: today's defaults
    logged_figures: tuple | None = None  # the comparison's logged side, if the reader computed it (logged_figures)

    def take(self, columns: Columns) -> None:
        self.tx, self.estimates, self.thrusts, self.truth = columns.tx, columns.estimates, columns.thrusts, columns.truth
        self.damage = columns.damage
        self.logged_figures = columns.logged_figures


_REPLAY_NEUTRAL = frozenset({"log"})  # config sections a replay's outputs do not depend on


def read_flight(log: FlightLog, progress: Callable[[int, int], None] | None = None) -> Flight:
    """The replay's view of a log, in this process; a damaged log gives what is readable (and says so).

    ``progress(done, total)`` in messages of the topics read, every 1 % or so. Only the four
    topics' records are built and decoded (a finished log keeps them in chunks of their own:
    ``log.merge.OWN_CHUNK_TOPICS``; open the log with ``check_chunks=False`` and no other chunk
    is even decompressed).
    """
    flight = Flight(config=logged_config(log))
    wanted = check_replayable(log)
    total = topic_total(log, wanted)
    every = max(1, total // 100)
    rx = flight.rx
    mark = [0]

    def on_rx(times: list[int], datas: list[bytes], done: int, answers: int) -> None:
        rx.extend(zip(times, datas))
        if progress is not None and done >= mark[0]:
            progress(done, total)
            mark[0] = done + every

    flight.take(decode(log, wanted, on_rx))
    if progress is not None:
        progress(total, total)
    return flight


@dataclass
class Replayed:
    """What the fresh autopilot did, per control step (keyed by simulated time, as the log is)."""

    estimates: Track = field(default_factory=Track)
    thrusts: Track = field(default_factory=Track)


def _pose_of(est) -> tuple[float, float, float] | None:
    return None if est is None else (est.north_m, est.east_m, est.heading_rad)


class _Taker:
    """Collects each step's thrusts, and the estimate as telemetry logs it, as the loop runs."""

    def __init__(self, process) -> None:
        self.process = process
        self.estimator = estimator = getattr(process.navigator, "estimator", None)
        # the three values compared, read without building the estimate where the estimator can
        self._pose = getattr(estimator, "pose", None) or (lambda: _pose_of(estimator.estimate()))
        self.thr_t: list[int] = []
        self.thr_rows: list[tuple] = []
        self.est_t: list[int] = []
        self.est_rows: list[tuple] = []

    def take(self) -> None:
        process = self.process
        t_ns = process.t_ns
        self.thr_t.append(t_ns)
        self.thr_rows.append(tuple(process.thrust_n))
        pose = self._pose() if self.estimator is not None else None
        if pose is not None:
            self.est_t.append(t_ns)
            self.est_rows.append(pose)

    def replayed(self) -> Replayed:
        return Replayed(Track.of(self.est_t, self.est_rows), Track.of(self.thr_t, self.thr_rows))


def replay_config(flight: Flight, *, config=None, overrides: dict[str, Any] | None = None):
    """The logged run config (or ``config``), with ``overrides`` (dotted names) applied.

    A log written before a parameter existed lacks it: such parameters take today's default
    (``configs/default.yaml``) and are named in ``flight.defaults_filled``, also those the
    config model would fill silently with a default of its own (``guidance.speed_limit_mps``);
    a logged config that is wrong otherwise is an error, as before.
    """
    from cuv_hil.config import from_mapping, with_overrides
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
        # the flight log's own settings (``log:``, newer than some logs) cannot change a replay's outputs
        flight.defaults_filled = [name for name in filled if name.split(".")[0] not in _REPLAY_NEUTRAL]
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
    from cuv_hil.mission.replay_link import ReplayLink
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
    batches: Iterable[tuple[list[int], list[bytes]]] | None = None,
) -> tuple[list[bytes], Replayed, float]:
    """Feed the flight's input to a fresh autopilot; its answers, what it did, wall seconds.

    Each logged datagram is parsed as the autopilot's link parses one and its messages are
    handled by the process, in log order; the answers are what the process sent. Without
    ``out`` the autopilot logs nothing (replay at full speed); with it, everything.
    ``batches``: the input as it is read, ``(times, datagrams)`` at a time (appended to
    ``flight.rx`` as they come; ``progress`` is then the caller's); without, ``flight.rx``.
    """
    from cuv_hil.config import with_overrides

    config = with_overrides(config, {"autopilot.gcs": None})
    recorder = log_clock = None
    if out is not None:
        from cuv_hil.launch import FollowClock  # (launch imports the plant's side: only for a new log)

        log_clock = FollowClock()
        meta = run_metadata(config=config, seed=config.seed, argv=argv, segment="replay")
        recorder = Recorder(out, metadata=meta, clock=log_clock)
    try:
        process, link = build_replay_autopilot(config, recorder=recorder)
        if log_clock is not None:
            log_clock.source = lambda: process.t_ns
        taker = _Taker(process)
        clock = MonotonicClock(speed) if speed else None
        wall = MonotonicClock()
        counters, handle, feed, take = process.counters, process.handle, link.feed, taker.take
        if batches is None:
            batches, rx = _batches(flight.rx, progress), None
        else:
            rx = flight.rx
        # the loop makes no reference cycles (messages, frames, rows): without a recorder, the collector
        # is off while it runs (its walks of the growing heap cost ~0.15 s of a 10-minute flight)
        collecting = recorder is None and gc.isenabled()
        if collecting:
            gc.disable()
        try:
            _loop(batches, rx, clock, counters, handle, feed, take, link.sensor_fields, process.on_sensor_fields)
        finally:
            if collecting:
                gc.enable()
        wall_s = wall.now_ns() / 1e9
    finally:
        if recorder is not None:
            recorder.close()
    return link.sent, taker.replayed(), wall_s


def _loop(batches, rx, clock, counters, handle, feed, take, sensor_fields, on_sensor_fields) -> None:
    """Each datagram parsed, its messages handled, the step taken when the process stepped.

    A datagram that is one HIL_SENSOR (and unread frames) goes from its wire tuple to the process
    without a message object (``ReplayLink.sensor_fields``); any other through ``feed`` and ``handle``."""
    t0_ns = None
    for times, datas in batches:
        if rx is not None:
            rx.extend(zip(times, datas))
        if t0_ns is None and times:
            t0_ns = times[0]
        for t_ns, data in zip(times, datas):
            if clock is not None:
                clock.sleep_until_ns(t_ns - t0_ns)
            steps = counters.steps
            fields = sensor_fields(data)
            if fields is not None:
                on_sensor_fields(fields)
            else:
                for msg in feed(data):
                    handle(msg)
            if counters.steps != steps:
                take()


def _batches(rx: list[tuple[int, bytes]], progress: Callable[[int, int], None] | None):
    """``rx`` in 200 batches, progress after each (200 updates, whatever the length)."""
    total = len(rx)
    step = max(1, -(-total // 200))
    for i in range(0, total, step):
        part = rx[i : i + step]
        yield [t for t, _ in part], [d for _, d in part]
        if progress is not None:
            progress(min(total, i + step), total)


def _position_errors(estimates: dict, truth: dict) -> dict:
    errors, heading = [], []
    for t_ns, (n, e, psi) in estimates.items():
        true = truth.get(t_ns)
        if true is None:
            continue
        errors.append(math.hypot(n - true[0], e - true[1]))
        heading.append(math.remainder(psi - true[2], math.tau))
    return _error_figures(errors, heading)


def _error_figures(errors: list[float], heading: list[float]) -> dict:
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


# The array path: the same figures as the dict path above, bit for bit, for tracks whose times
# strictly increase (every log replay writes): numpy does what is exact in any order (a
# difference, a product, a max), Python's own sum, hypot and remainder do the rest in the same
# order as above.


def _matched(a: Track, b: Track) -> tuple[np.ndarray, np.ndarray]:
    """Indexes ``i``, ``j`` with ``a.t_ns[i] == b.t_ns[j]``, in ``a``'s order."""
    j = np.searchsorted(b.t_ns, a.t_ns)
    j_in = np.minimum(j, max(len(b) - 1, 0))
    hit = (j < len(b)) & (b.t_ns[j_in] == a.t_ns) if len(b) else np.zeros(len(a), dtype=bool)
    return np.flatnonzero(hit), j[hit]


def _position_errors_arrays(estimates: Track, truth: Track) -> dict:
    i, j = _matched(estimates, truth)
    if not len(i):
        return {"samples": 0}
    est, true = estimates.rows[i], truth.rows[j]
    errors = list(map(math.hypot, (est[:, 0] - true[:, 0]).tolist(), (est[:, 1] - true[:, 1]).tolist()))
    heading = est[:, 2] - true[:, 2]
    wrap = np.flatnonzero(np.abs(heading) > math.pi)  # remainder(x, tau) is x itself up to half a turn
    heading[wrap] = list(map(math.remainder, heading[wrap].tolist(), repeat(math.tau)))
    e = np.array(errors)
    return {
        "samples": len(errors),
        "position_rms_m": math.sqrt(sum((e * e).tolist()) / len(errors)),
        "position_max_m": max(errors),
        "heading_rms_deg": math.degrees(math.sqrt(sum((heading * heading).tolist()) / len(heading))),
    }


#: Python's sum of floats adds them in turn up to 3.11; from 3.12 it compensates (Neumaier)
_SUM_IN_TURN = sys.version_info < (3, 12)


def _effort_arrays(thrusts: Track) -> float:
    if len(thrusts) < 2:
        return 0
    squares = thrusts.rows[:-1] * thrusts.rows[:-1]
    if _SUM_IN_TURN and squares.shape[1]:  # each row's sum as sum() adds it: column after column
        per_step = squares[:, 0].copy()
        for k in range(1, squares.shape[1]):
            per_step += squares[:, k]
    else:
        per_step = np.array(list(map(sum, squares.tolist())), dtype=np.float64)
    return sum((per_step * np.diff(thrusts.t_ns).astype(np.float64) * 1e-9).tolist())


def logged_figures(columns: Columns) -> tuple | None:
    """The comparison's figures of the log's own tracks on the array path (the logged estimate's errors
    against the truth, the logged effort), or None when its tracks are not regular: the reader child
    computes them after its last datagram is sent, while the loop runs on."""
    if not _arrays_fit((columns.estimates, columns.truth), (columns.thrusts,)):
        return None
    return _position_errors_arrays(columns.estimates, columns.truth), _effort_arrays(columns.thrusts)


def _arrays_apply(flight: Flight, replayed: Replayed) -> bool:
    """Whether the array path gives the dict path's figures for this comparison."""
    return _arrays_fit((flight.estimates, flight.truth, replayed.estimates), (flight.thrusts, replayed.thrusts))


def _arrays_fit(poses: tuple[Track, ...], thrusts: tuple[Track, ...]) -> bool:
    """Every track regular, the poses' rows (north, east, heading) 3 wide, the thrusts' of one width."""
    if not all(t.regular() for t in poses + thrusts):
        return False
    three = all(len(t) == 0 or t.rows.shape[1] == 3 for t in poses)
    return three and len({t.rows.shape[1] for t in thrusts if len(t)}) <= 1


def _compare_tracks(flight: Flight, replayed: Replayed) -> tuple[bool, float, dict, dict, tuple]:
    """(estimates identical, max thrust difference, logged errors, replayed errors, efforts)."""
    if not _arrays_apply(flight, replayed):
        # the general path: per sample, through dicts (a repeated time, NaN, rows of other lengths)
        est, thr, truth = flight.estimates.as_dict(), flight.thrusts.as_dict(), flight.truth.as_dict()
        r_est, r_thr = replayed.estimates.as_dict(), replayed.thrusts.as_dict()
        identical = all(r_est.get(t) == v for t, v in est.items()) and (bool(flight.damage) or len(est) == len(r_est))
        common = sorted(set(thr) & set(r_thr))
        diffs = [max(abs(a - b) for a, b in zip(thr[t], r_thr[t])) for t in common]
        return (identical, max(diffs, default=0.0), _position_errors(est, truth), _position_errors(r_est, truth),
                (_effort(thr), _effort(r_thr)))
    est, r_est = flight.estimates, replayed.estimates
    i, j = _matched(est, r_est)
    identical = len(i) == len(est) and bool((r_est.rows[j] == est.rows[i]).all()) and (
        bool(flight.damage) or len(est) == len(r_est))
    i, j = _matched(flight.thrusts, replayed.thrusts)
    diff = float(np.abs(flight.thrusts.rows[i] - replayed.thrusts.rows[j]).max()) if len(i) else 0.0
    logged_errors, logged_effort = flight.logged_figures or (_position_errors_arrays(est, flight.truth),
                                                             _effort_arrays(flight.thrusts))
    return (identical, diff, logged_errors, _position_errors_arrays(r_est, flight.truth),
            (logged_effort, _effort_arrays(replayed.thrusts)))


def compare(flight: Flight, answers: list[bytes], replayed: Replayed) -> dict:
    """Logged vs replayed: outputs byte for byte, estimates, commands and effort."""
    if flight.tx == answers:  # the usual verdict, at C speed
        first_diff = None
    else:
        first_diff = next((i for i, (a, b) in enumerate(zip(flight.tx, answers)) if a != b), None)
    # a damaged log may end between a datagram and its logged answer: compare what both have
    if first_diff is None and len(flight.tx) != len(answers) and not (flight.damage and len(answers) > len(flight.tx)):
        first_diff = min(len(flight.tx), len(answers))
    outputs_identical = first_diff is None
    estimates_identical, max_diff, logged_errors, replayed_errors, (logged_effort, replayed_effort) = _compare_tracks(flight, replayed)
    return {
        "identical": outputs_identical and estimates_identical,
        "outputs": {
            "identical": outputs_identical,
            "logged": len(flight.tx),
            "replayed": len(answers),
            "first_difference": first_diff,  # index of the first answer that differs (None: none)
            "max_thrust_difference_n": max_diff,
        },
        "estimate": {
            "identical": estimates_identical,
            "logged": logged_errors,
            "replayed": replayed_errors,
        },
        "effort_n2s": {"logged": logged_effort, "replayed": replayed_effort},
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
    parallel: bool = True,
) -> dict:
    """Replay ``path``; the comparison as a dict (``identical``, outputs, estimate, effort).

    ``parallel``: the log is decoded by a child process while the loop runs (see
    :mod:`cuv_hil.mission.replay_read`); without (or without ``os.fork``), first, here.
    """
    reading = None if progress is None else lambda done, total: progress("reading", done, total)
    child = None
    if parallel and hasattr(os, "fork"):
        try:
            child = ReaderChild(path)  # forked before the imports below: the index pass overlaps them
        except OSError:  # no process or pipe to be had: the log is read first, here
            child = None
    if child is None:
        # only the replay's chunks are decompressed (and checked: damage found there is reported)
        log = open_log(path, reading, check_chunks=False)
        flight = read_flight(log, None if progress is None else lambda done, total: progress("decoding", done, total))
        if not flight.rx:
            raise UserError(f"{path}: {HIL_TOPIC} holds no received datagram: nothing to replay")
        cfg = replay_config(flight, config=config, overrides=overrides)
        answers, replayed, wall_s = run_replay(
            flight, cfg, speed=speed, out=out, argv=argv,
            progress=None if progress is None else lambda done, total: progress("replaying", done, total),
        )
    else:
        with child:
            _import_autopilot()
            logged, total, hil_total = child.index(reading)
            flight = Flight(config=logged)
            cfg = replay_config(flight, config=config, overrides=overrides)
            batches = _reported(child, progress, total, hil_total)
            first = next(batches, None)  # the child sends none without a received datagram
            if first is None:
                raise UserError(f"{path}: {HIL_TOPIC} holds no received datagram: nothing to replay")
            answers, replayed, wall_s = run_replay(flight, cfg, speed=speed, out=out, argv=argv,
                                                   batches=chain([first], batches))
            flight.take(child.columns)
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


def _import_autopilot() -> None:
    """What the config and building the autopilot import (~0.7 s), while the child indexes the log."""
    import cuv_hil.autopilot.ekf  # noqa: F401
    import cuv_hil.autopilot.navigation  # noqa: F401
    import cuv_hil.autopilot.process  # noqa: F401
    import cuv_hil.config  # noqa: F401
    import cuv_hil.mission.replay_link  # noqa: F401
    import cuv_hil.system  # noqa: F401


def _reported(child: ReaderChild, progress: Callable[[str, int, int], None] | None, total: int, hil_total: int):
    """The child's batches, with the decoding and replaying bars (HIL messages, both directions, consumed)."""
    if progress is None:
        yield from child.batches()
        return
    progress("decoding", 0, total)
    progress("replaying", 0, hil_total)
    for times, datas in child.batches():
        yield times, datas
        progress("decoding", child.decoded, total)
        progress("replaying", child.hil_read, hil_total)
    progress("decoding", total, total)
    progress("replaying", hil_total, hil_total)
