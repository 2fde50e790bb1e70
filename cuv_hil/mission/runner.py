"""Run one scripted mission and judge it.

Both sides of the loop run in this process over a real UDP socket pair, as ``cuv-hil run
--single-process`` does, plus a pymavlink ground station (:mod:`cuv_hil.mission.ground_station`)
on its own UDP socket on 127.0.0.1, talking to the autopilot's GCS server.

Why in one process: lockstep runs many times faster than real time, and the vehicle must not
wait in the water for a mission upload that runs on wall time. Here the ground station is
stepped once per tick in simulated time, right before the autopilot serves its links, and the
autopilot's GCS server is stepped on every serve in simulated time (``gcs_time: simulated``,
``gcs_step_s`` tiny: heartbeats, GCS-loss timeouts and retries all count simulated time), so upload, arming and
MISSION_START complete in the first ticks, whatever the host's speed, and a run is the same for
the same seed. With ``realtime`` the autopilot serves from a thread and the plant is paced
by the clock; the ground station is still stepped at each tick boundary.

The plant's events (faults, current) are played by :class:`~cuv_hil.mission.events.PlantTimeline`
through the bridge's ``events`` hook; the truth is watched by
:class:`~cuv_hil.mission.criteria.TrackMonitor` at the same boundary.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from cuv_hil.autopilot.modes import Mode
from cuv_hil.clock import MonotonicClock
from cuv_hil.config import with_overrides
from cuv_hil.errors import PeerError, UserError
from cuv_hil.esc import motor
from cuv_hil.geo import GeoOrigin
from cuv_hil.mission.criteria import TrackMonitor, Verdict, judge, passed
from cuv_hil.mission.events import PlantTargets, PlantTimeline, check_plant_events, ground_events
from cuv_hil.mission.ground_station import GroundStation
from cuv_hil.mission.items import to_items
from cuv_hil.mission.mission_file import Mission
from cuv_hil.system import RunConfig, build_autopilot, build_plant, close_all

StopFlag = Callable[[], bool]
_GCS_STEP_S = 1e-9  # serve the GCS on every autopilot serve: its pace is the loop's, not the wall clock's


@dataclass
class MissionResult:
    mission: str
    seed: int
    passed: bool
    verdicts: list[Verdict]
    metrics: dict
    track: list[tuple[float, float, float, float]]  # t_s, north_m, east_m, depth_m (5 Hz)
    events: list[tuple[float, str]]  # applied plant events and ground-station notes, simulated s
    summary: dict = field(default_factory=dict)  # plant and autopilot summaries
    log_path: str | None = None
    error: str | None = None

    def as_dict(self) -> dict:
        return {
            "mission": self.mission,
            "seed": self.seed,
            "passed": self.passed,
            "verdicts": [v.__dict__ for v in self.verdicts],
            "metrics": self.metrics,
            "events": self.events,
            "log": self.log_path,
            "error": self.error,
            "summary": self.summary,
        }


def mission_config(mission: Mission, base: RunConfig, *, seed: int | None = None, station_url: str | None = None,
                   realtime: bool = False, source: str = "mission") -> RunConfig:
    """The run config of ``mission``: its overrides, its seed and duration, DISARMED at the start, a GCS link."""
    overrides = {
        "seed": mission.seed if seed is None else seed,
        "duration_s": mission.duration_s,
        "timing": "realtime" if realtime else "lockstep",
        "autopilot.initial_mode": "DISARMED",
        "autopilot.manual.profile": (),
        **mission.config,
    }
    config = with_overrides(base, overrides, source=f"{source}: config")
    if station_url is not None:
        gcs = {"connection": station_url, "origin": {"lat_deg": config.autopilot.decoder.origin_lat_deg,
                                                     "lon_deg": config.autopilot.decoder.origin_lon_deg, "alt_m": 0.0}}
        base_gcs = config.autopilot.gcs.model_dump() if config.autopilot.gcs is not None else {}
        config = with_overrides(config, {"autopilot.gcs": {**base_gcs, **gcs}, "autopilot.gcs_time": "simulated",
                                         "autopilot.gcs_step_s": _GCS_STEP_S},
                                source=f"{source}: ground station")
    return config


def run_origin(config: RunConfig) -> GeoOrigin:
    o = config.sensors.gps.origin
    return GeoOrigin(o.lat_deg, o.lon_deg)


class _Watch:
    """The bridge's events hook: plant events, the truth monitor and the ground station, per tick."""

    def __init__(self, timeline: PlantTimeline, monitor: TrackMonitor, station: GroundStation, bridge, escs) -> None:
        self.timeline, self.monitor, self.station = timeline, monitor, station
        self._bridge, self._escs = bridge, escs
        self._motor = escs.params.motor

    def __call__(self, t_ns: int) -> None:
        self.timeline(t_ns)
        truth = self._bridge.vehicle.truth()
        currents = self._escs.current_a
        total_a = sum(currents)
        power_w = total_a * motor.pack_voltage_v(total_a, self._motor)
        self.monitor.record(t_ns, truth.eta[0], truth.eta[1], truth.eta[2], power_w)
        self.station.step(t_ns)


class _ModeWatch:
    """Whether the autopilot left AUTO once in it (a failsafe took over), and for what."""

    def __init__(self, process) -> None:
        self._process = process
        self.was_auto = False
        self.left_for: str | None = None

    def __call__(self) -> None:
        mode = self._process.mode
        if mode is Mode.AUTO:
            self.was_auto = True
        elif self.was_auto and self.left_for is None:
            self.left_for = mode.name


def run_mission(
    mission: Mission,
    base: RunConfig,
    *,
    seed: int | None = None,
    realtime: bool = False,
    log_path: str | None = None,
    should_stop: StopFlag = lambda: False,
    source: str = "mission",
    finalize_log: bool = True,
) -> MissionResult:
    """Fly ``mission`` once; its verdicts. A crashed part is an ``error`` and a failed run, not an exception.

    ``finalize_log=False`` leaves the flight log a compact segment (campaigns expand only the logs they keep)."""
    from cuv_hil.launch import FollowClock, open_recorder, with_free_port

    probe = mission_config(mission, base, seed=seed, realtime=realtime, source=source)
    check_plant_events(mission.events, has_current=_has_current(probe), source=source)
    origin = run_origin(probe)
    station = GroundStation(to_items(mission, origin), ground_events(mission.events))
    config = with_free_port(mission_config(mission, base, seed=seed, station_url=station.url, realtime=realtime,
                                           source=source))
    waypoints = mission.ned_waypoints(origin)
    radius = config.autopilot.navigation.guidance.acceptance_radius_m
    monitor = TrackMonitor(waypoints, tuple(wp.accept_radius_m or radius for wp in mission.waypoints))
    clock = FollowClock()
    recorder = open_recorder(log_path, config, "mission", clock, finalize=finalize_log)
    closers: list = [station]
    error = None
    try:
        process, ap_closers = build_autopilot(config, recorder=recorder)
        closers += ap_closers
        bridge, plant_closers = build_plant(config, recorder=recorder)
        closers += plant_closers
        clock.source = lambda: bridge.t_ns
        timeline = PlantTimeline(mission.events, PlantTargets(bridge.escs, bridge.sensors, bridge.vehicle.environment))
        bridge.events = _Watch(timeline, monitor, station, bridge, bridge.escs)
        modes = _ModeWatch(process)
        try:
            if realtime:
                plant = _fly_realtime(config, bridge, process, modes, should_stop)
            else:
                plant = bridge.run_lockstep(config.duration_ns, should_stop, peer_step=lambda: (
                    process.serve_once(config.bridge.peer_timeout_s), modes()))
        except PeerError as exc:
            plant = bridge.summary()
            error = plant["error"] = str(exc)
        summary = {"plant": plant, "autopilot": process.summary()}
    except Exception as exc:  # a crashed run is recorded, not fatal (campaigns go on)
        summary, error, timeline, modes = {}, f"{type(exc).__name__}: {exc}", None, None
    finally:
        close_all(closers)
    metrics = monitor.metrics() if monitor.track else {"reached": 0, "waypoints": len(waypoints), "all_reached_s": None,
                                                      "max_cross_track_m": float("inf"), "final_error_m": float("inf"),
                                                      "final_depth_m": float("nan"), "energy_wh": 0.0}
    metrics["failsafe"] = _failsafe(summary, modes, station, error)
    verdicts = judge(mission.criteria, metrics)
    ok = passed(verdicts) and error is None
    events = [(t / 1e9, what) for t, what in (timeline.applied if timeline else [])]
    events += [(t / 1e9, f"GCS: {text}") for t, text in station.log.statustext]
    result = MissionResult(mission.name, config.seed, ok, verdicts, metrics, monitor.track, sorted(events), summary,
                           log_path, error)
    if recorder is not None:
        recorder.write("mission/verdict", clock.now_ns(), {
            "mission": result.mission, "seed": result.seed, "passed": ok, "error": error,
            "verdicts": [{"criterion": v.criterion, "value": str(v.value), "limit": str(v.limit), "ok": v.ok} for v in verdicts],
        })
        recorder.close()
    return result


def _has_current(config: RunConfig) -> bool:
    c = config.environment.current
    return any(c.mean_ned_mps) or any(c.sigma_ned_mps)


def _failsafe(summary: dict, modes: _ModeWatch | None, station: GroundStation, error: str | None) -> str | None:
    if error is not None:
        return f"run error: {error}"
    entries = summary.get("plant", {}).get("actuators", {}).get("failsafe_entries", 0)
    if entries:
        return f"plant failsafe (zero thrust) x{entries}"
    if modes is not None and modes.left_for is not None:
        return f"autopilot left AUTO for {modes.left_for}"
    if station.state != "flying":
        refused = f" ({station.log.refusals[-1]})" if station.log.refusals else ""
        return f"mission never started: ground station stuck in {station.state}{refused}"
    return None


def _fly_realtime(config: RunConfig, bridge, process, modes: _ModeWatch, should_stop: StopFlag) -> dict:
    """The plant paced by the clock in this thread; the autopilot serves from another until the plant ends."""
    done = threading.Event()

    def serve() -> None:
        while not done.is_set():
            process.serve_once(0.01)
            modes()

    thread = threading.Thread(target=serve, name="autopilot", daemon=True)
    thread.start()
    try:
        return bridge.run_realtime(config.duration_ns, MonotonicClock(config.speed), should_stop)
    finally:
        done.set()
        thread.join(timeout=5)


def load_any(path: str | Path, base: RunConfig, criteria_path: str | Path | None = None) -> Mission:
    """A YAML mission, a QGC ``.plan`` or a WPL 110 file; criteria from ``criteria_path`` if given."""
    from cuv_hil.config import load
    from cuv_hil.mission.mission_file import Criteria, load_mission
    from cuv_hil.mission.qgc_plan import load_plan
    from cuv_hil.mission.wpl import HEADER, load_wpl

    path = Path(path)
    if not path.is_file():
        raise UserError(f"{path}: no such mission file")
    head = path.read_bytes()[:64].lstrip()
    if path.suffix == ".plan" or head.startswith(b"{"):
        mission = load_plan(path, run_origin(base))
    elif path.suffix in (".txt", ".waypoints", ".wpl") or head.startswith(HEADER.encode()):
        mission = load_wpl(path, run_origin(base))
    else:
        mission = load_mission(path)
    if criteria_path is not None:
        mission = mission.model_copy(update={"criteria": load(criteria_path, Criteria)})
    return mission
