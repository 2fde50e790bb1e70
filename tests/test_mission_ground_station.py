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


def _fly(station: GroundStation, vehicle, until, timeout_s: float = 10.0) -> None:
    clock = MonotonicClock()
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
            _fly(station, vehicle, lambda: station.state in ("flying", "failed"))
            vehicle.reach(0)
            _fly(station, vehicle, lambda: station.log.reached, timeout_s=3.0)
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
