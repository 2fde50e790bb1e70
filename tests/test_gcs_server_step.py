"""GcsServer.step: every service sees the vehicle as a fresh snapshot shows it, built once per step."""

from __future__ import annotations

from dataclasses import dataclass

from gcs_support import Client, SimpleStore, SimpleVehicle, default_defs, gcs_params

from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.mavlink.gcs.server import GcsServer
from cuv_hil.mavlink.gcs.vehicle import VehicleSnapshot

S = 1_000_000_000


@dataclass
class CountingVehicle(SimpleVehicle):
    snapshots: int = 0

    def snapshot(self, now_ns: int) -> VehicleSnapshot:
        self.snapshots += 1
        return super().snapshot(now_ns)


def test_a_step_builds_one_snapshot_and_a_handled_command_shows_in_the_same_step():
    vehicle = CountingVehicle()
    client = Client()
    server = GcsServer(gcs_params(client.port), vehicle, SimpleStore(vehicle, default_defs()))
    try:
        # GIVEN a first step, where the heartbeat, every telemetry stream, MISSION_CURRENT and the
        # status monitor all want the vehicle's state
        server.step(0)
        assert client.recv("HEARTBEAT", 2.0) is not None
        # THEN the vehicle built it once (it was 5 snapshots before they shared one)
        assert vehicle.snapshots == 1
        # WHEN the ground station arms and the next step handles it
        client.heartbeat()
        client.command_long(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert server.link.wait(2.0)
        before = vehicle.snapshots
        server.step(S // 2)
        # THEN the services polled after the command saw the armed vehicle in that same step
        texts = [m.text for m in client.drain(0.3) if m.get_type() == "STATUSTEXT"]
        assert "Armed" in texts
        assert vehicle.snapshots - before == 1
        # AND a step with nothing handled builds it once again (the autopilot moved on in between)
        before = vehicle.snapshots
        server.step(S)
        assert vehicle.snapshots - before == 1
    finally:
        server.close()
        client.close()
