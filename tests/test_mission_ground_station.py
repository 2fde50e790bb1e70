"""The mission runner's ground station against the real GCS server (tests/gcs_support.py's vehicle)."""

from __future__ import annotations

import time

import gcs_support
from cuv_hil.autopilot.modes import Mode
from cuv_hil.clock import MonotonicClock
from cuv_hil.geo import GeoOrigin
from cuv_hil.mavlink.gcs.server import GcsServer
from cuv_hil.mission.ground_station import GroundStation
from cuv_hil.mission.items import to_items
from cuv_hil.mission.mission_file import Mission, ParamChange, Waypoint

ORIGIN = GeoOrigin(-43.615, 172.730)


def _fly(station: GroundStation, vehicle, until, clock: MonotonicClock, timeout_s: float = 10.0) -> None:
    end = time.monotonic() + timeout_s
    while not until() and time.monotonic() < end:
        vehicle.hil_seen_ns = clock.now_ns()  # the vehicle hears its plant: arming allowed
        station.step(clock.now_ns())
        time.sleep(0.002)


def test_uploads_arms_and_starts_a_mission_as_a_ground_station_would():
    # GIVEN a mission with a speed change and a hold, and a vehicle behind the real GCS server
    mission = Mission(
        name="gs",
        duration_s=60,
        waypoints=(
            Waypoint(north_m=10.0, east_m=0.0, depth_m=2.0, speed_mps=0.4),
            Waypoint(north_m=10.0, east_m=10.0, depth_m=3.0, hold_s=5.0),
        ),
        events=(ParamChange(at_s=0.0, kind="param", name="DEPTH_KP", value=3.5),),
    )
    items = to_items(mission, ORIGIN)
    station = GroundStation(items, mission.events)
    vehicle = gcs_support.SimpleVehicle()
    store = gcs_support.SimpleStore(vehicle, gcs_support.default_defs())
    server = GcsServer(gcs_support.gcs_params(station.port), vehicle, store)
    try:
        with gcs_support.running(server):
            # WHEN it is stepped until it has started the mission
            clock = MonotonicClock()
            _fly(station, vehicle, lambda: station.state in ("flying", "failed"), clock)
            vehicle.reach(0)
            _fly(station, vehicle, lambda: station.log.reached, clock, timeout_s=3.0)
    finally:
        station.close()
    # THEN the vehicle holds the three items (speed, two waypoints, depth as z = -depth), armed in AUTO
    assert station.state == "flying", station.log
    assert [i.command for i in vehicle.mission] == [178, 16, 16]
    assert [i.z for i in vehicle.mission] == [0.0, -2.0, -3.0]
    assert vehicle.mission[2].param1 == 5.0 and abs(vehicle.mission[0].param2 - 0.4) < 1e-6  # REAL32 on the wire
    assert abs(vehicle.mission[2].lat_deg - items[2].lat_deg) < 1e-7
    assert vehicle.mode is Mode.AUTO
    assert store.values["DEPTH_KP"] == 3.5
    assert [seq for _, seq in station.log.reached] == [0]


def test_gcs_loss_silences_the_station_and_a_parameter_waits_for_the_link():
    from cuv_hil.mission.mission_file import GcsLoss

    # GIVEN a started mission, then the ground station silent from 1 s for 1.5 s, a PARAM_SET due meanwhile
    mission = Mission(name="gs", duration_s=60, waypoints=(Waypoint(north_m=5.0, east_m=0.0, depth_m=1.0),))
    events = (GcsLoss(at_s=1.0, kind="gcs_loss", duration_s=1.5), ParamChange(at_s=1.2, kind="param", name="HDG_KP", value=4.0))
    station = GroundStation(to_items(mission, ORIGIN), events)
    vehicle = gcs_support.SimpleVehicle()
    store = gcs_support.SimpleStore(vehicle, gcs_support.default_defs())
    server = GcsServer(gcs_support.gcs_params(station.port, gcs_timeout_s=1.0), vehicle, store)
    clock = MonotonicClock()
    try:
        with gcs_support.running(server):
            _fly(station, vehicle, lambda: clock.now_ns() > 2.3e9, clock, timeout_s=5.0)
            during = (station.state, vehicle.failsafe, store.values["HDG_KP"])
            _fly(station, vehicle, lambda: store.values["HDG_KP"] == 4.0, clock, timeout_s=3.0)
    finally:
        station.close()
    # THEN the vehicle's GCS-loss failsafe fired while the station was silent, and the parameter came after
    assert during == ("flying", "GCS lost", 1.5)
    assert store.values["HDG_KP"] == 4.0
