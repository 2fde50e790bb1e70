"""A lockstep `cuv-hil run` (plant and autopilot as two processes) flown entirely from a
pymavlink ground station over real UDP on 127.0.0.1: heartbeat, mission upload (three
waypoints 5 m apart at 1 m depth), arm, AUTO by DO_SET_MODE, every MISSION_ITEM_REACHED,
disarm.

Why lockstep with the GCS on wall time (``autopilot.gcs_time: wall``, the default):
lockstep runs as fast as the two processes can exchange ticks (2-10x real time on this
machine), while this client lives in wall time. The GCS services run on the wall clock,
so the mission protocol's 250 ms item timeout and the 5 s GCS-heartbeat timeout are what
a real ground station gets, however fast the simulation runs; the client keeps its
heartbeat going while it waits. The vehicle floats disarmed until the client arms it, so
how far the simulated time ran ahead does not matter. The flight itself is ~27 s simulated
(measured: ~35 s wall from AUTO to the last item at a load average of 16 on 2 cores, where
lockstep ran at 0.8x; the two children's start-up took another 20 s there, ~5 s when idle).
Every wait below is bounded. ``--realtime --speed N``
would also work but would fail on a machine slower than N x; lockstep cannot.
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

from gcs_support import Client

from cuv_hil.geo import GeoOrigin, ned_to_lat_lon
from cuv_hil.mavlink.gcs.dialect import mavlink

LYTTELTON = GeoOrigin(-43.615, 172.730)  # configs/default.yaml: autopilot.decoder origin = gcs.origin
WAYPOINTS_NED = ((5.0, 0.0), (10.0, 0.0), (15.0, 0.0))  # 5 m apart, straight ahead (north): no turns to wait for
DEPTH_M = 1.0
AUTO, POSITION_HOLD = 4, 3


class Station(Client):
    """The test's ground station: keeps its 1 Hz heartbeat going while it waits."""

    def __init__(self) -> None:
        super().__init__()
        self._beat = 0.0

    def recv(self, kind, timeout_s: float = 2.0, cond=None):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if time.monotonic() - self._beat > 0.5:
                self.heartbeat()
                self._beat = time.monotonic()
            msg = super().recv(kind, min(0.2, end - time.monotonic()), cond)
            if msg is not None:
                return msg
        return None


def start_run(port: int, *extra: str) -> subprocess.Popen:
    argv = [
        sys.executable, "-m", "cuv_hil", "run", "--lockstep", "--no-log", "--json", "--duration", "600",
        "--set", "autopilot.initial_mode=DISARMED", "--set", "autopilot.manual.profile=[]",
        "--set", f"autopilot.gcs.connection=udpout:127.0.0.1:{port}", *extra,
    ]  # fmt: skip
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def stop_run(proc: subprocess.Popen) -> dict:
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=30)
    assert proc.returncode in (0, 130), err[-2000:]
    return json.loads(out)


def command(station: Station, cmd: int, *params: float, timeout_s: float = 3.0):
    station.command_long(cmd, *params)
    return station.recv("COMMAND_ACK", timeout_s, lambda m: m.command == cmd)


def arm_when_ready(station: Station, timeout_s: float = 30.0):
    """Arm as soon as the pre-arm checks pass (the estimator needs a few seconds of sensors)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        ack = command(station, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        if ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED:
            return ack
        time.sleep(0.5)
    raise AssertionError("the vehicle never passed its pre-arm checks")


def mission_items() -> list:
    items = []
    for seq, (n, e) in enumerate(WAYPOINTS_NED):
        lat, lon = ned_to_lat_lon(n, e, LYTTELTON)
        items.append(mavlink.MAVLink_mission_item_int_message(
            1, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1,
            0.0, 1.0, 0.0, math.nan, round(lat * 1e7), round(lon * 1e7), -DEPTH_M, mavlink.MAV_MISSION_TYPE_MISSION,
        ))  # fmt: skip
    return items


def upload(station: Station, items: list):
    station.conn.mav.mission_count_send(1, 1, len(items), mavlink.MAV_MISSION_TYPE_MISSION)
    while True:
        msg = station.recv(["MISSION_REQUEST_INT", "MISSION_ACK"], 3.0)
        assert msg is not None, "upload stalled"
        if msg.get_type() == "MISSION_ACK":
            return msg
        station.send(items[msg.seq])


def test_a_lockstep_run_flown_from_a_ground_station_reaches_every_waypoint():
    station = Station()
    proc = start_run(station.port)
    try:
        # GIVEN the vehicle's heartbeat (a submarine, disarmed) and its position at Lyttelton
        hb = station.recv("HEARTBEAT", 60.0, lambda m: m.get_srcComponent() == 1)
        assert hb is not None, "no heartbeat from the autopilot"
        assert hb.type == mavlink.MAV_TYPE_SUBMARINE and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        pos = station.recv("GLOBAL_POSITION_INT", 30.0)
        assert pos is not None and math.isclose(pos.lat * 1e-7, LYTTELTON.lat_deg, abs_tol=1e-4)
        assert math.isclose(pos.lon * 1e-7, LYTTELTON.lon_deg, abs_tol=1e-4)
        # WHEN a mission is uploaded, the vehicle armed and put in AUTO
        assert upload(station, mission_items()).type == mavlink.MAV_MISSION_ACCEPTED
        arm_when_ready(station)
        assert station.recv("HEARTBEAT", 3.0, lambda m: m.custom_mode == POSITION_HOLD) is not None
        ack = command(station, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, AUTO)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        # THEN every item is reported reached, in order
        reached = []
        end = time.monotonic() + 50.0
        while len(reached) < len(WAYPOINTS_NED) and time.monotonic() < end:
            msg = station.recv("MISSION_ITEM_REACHED", 1.0)
            if msg is not None:
                reached.append(msg.seq)
        assert reached == [0, 1, 2]
        # AND the position the GCS sees is near the last waypoint, at about the waypoint depth
        n, e = WAYPOINTS_NED[-1]
        lat, lon = ned_to_lat_lon(n, e, LYTTELTON)
        pos = station.recv("GLOBAL_POSITION_INT", 3.0)
        assert abs(pos.lat * 1e-7 - lat) * LYTTELTON.m_per_deg_lat < 3.0
        assert abs(pos.lon * 1e-7 - lon) * LYTTELTON.m_per_deg_lon < 3.0
        assert 0.5 < -pos.relative_alt / 1000 < 2.5
        # AND disarming is acknowledged and shown in the heartbeat
        ack = command(station, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
        assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
        hb = station.recv("HEARTBEAT", 3.0, lambda m: not m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb is not None and hb.custom_mode == 0
    finally:
        summary = stop_run(proc)
        station.close()
    assert summary["ok"], summary
    assert summary["autopilot"]["mode"] == "DISARMED"
