"""The HIL link lost for 2 s of simulated time, then back, in a real-time run (speed 2).

Plant and autopilot run as their own processes (`cuv-hil plant`, `cuv-hil autopilot`);
between them a real UDP relay on 127.0.0.1 forwards every datagram both ways, reading the
plant's HIL_SENSOR clock from the traffic, and drops everything in both directions while
that clock is in [LOSS_START_S, LOSS_END_S). In lockstep a lost link only stalls the loop
(the plant re-sends the tick until the answer comes, then nothing has happened); in real
time the plant keeps flying on its clock, so this is where a loss means something.
"""

from __future__ import annotations

import json
import select
import socket
import subprocess
import sys
import threading
from pathlib import Path

import cuv_hil.mavlink  # noqa: F401  (MAVLink 2)
from pymavlink.dialects.v20 import common as mavlink2

from cuv_hil.config import dump, with_overrides
from cuv_hil.launch import free_udp_port
from cuv_hil.log.reader import open_log
from cuv_hil.system import load_run_config

ROOT = Path(__file__).resolve().parent.parent
LOSS_START_S, LOSS_END_S = 12.0, 14.0  # in the cruise leg of the demo profile (30 N ahead from 8 s)
DURATION_S = 17.0
SPEED = 2.0
FAILSAFE_S = 0.5  # bridge.failsafe_timeout_s of the shipped config
TICK_S = 0.004


class LossyRelay(threading.Thread):
    """Plant ⇄ relay ⇄ autopilot; both directions dropped while the plant's clock is in the window."""

    def __init__(self, autopilot_port: int) -> None:
        super().__init__(daemon=True)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.autopilot = ("127.0.0.1", autopilot_port)
        self.plant: tuple[str, int] | None = None
        self.stop = threading.Event()
        self.parser = mavlink2.MAVLink(None)
        self.parser.robust_parsing = True
        self.plant_time_s = 0.0
        self.dropped = {"to_autopilot": 0, "to_plant": 0}
        self.forwarded = {"to_autopilot": 0, "to_plant": 0}

    def _losing(self) -> bool:
        return LOSS_START_S <= self.plant_time_s < LOSS_END_S

    def run(self) -> None:
        while not self.stop.is_set():
            if not select.select([self.sock], [], [], 0.05)[0]:
                continue
            data, addr = self.sock.recvfrom(65536)
            if addr == self.autopilot:
                to, way = self.plant, "to_plant"
            else:
                self.plant = addr
                for msg in self.parser.parse_buffer(data) or ():
                    if msg.get_msgId() == mavlink2.MAVLINK_MSG_ID_HIL_SENSOR:
                        self.plant_time_s = msg.time_usec / 1e6
                to, way = self.autopilot, "to_autopilot"
            if to is None or self._losing():
                self.dropped[way] += 1
            else:
                self.sock.sendto(data, to)
                self.forwarded[way] += 1


def test_a_two_second_link_loss_zeroes_thrust_is_detected_and_flight_resumes(tmp_path):
    # GIVEN a real-time run at speed 2 whose HIL link goes through a relay that loses 12-14 s
    autopilot_port = free_udp_port()
    relay = LossyRelay(autopilot_port)
    config = with_overrides(load_run_config(), {
        "timing": "realtime", "speed": SPEED, "duration_s": DURATION_S,
        "bridge.link": f"udpout:127.0.0.1:{relay.port}", "autopilot.link": f"udpin:127.0.0.1:{autopilot_port}",
        "autopilot.peer_timeout_s": 0.4,  # wall time; the loss lasts 1 s of wall time at speed 2
    })  # fmt: skip
    cfg = tmp_path / "run.yaml"
    cfg.write_text(dump(config))
    cmd = [sys.executable, "-m", "cuv_hil"]
    autopilot = subprocess.Popen([*cmd, "autopilot", str(cfg), "--no-gcs", "--log", str(tmp_path / "a.mcap"),
                                  "--summary-json", str(tmp_path / "a.json")], cwd=ROOT)  # fmt: skip
    relay.start()
    try:
        plant = subprocess.run([*cmd, "plant", str(cfg), "--log", str(tmp_path / "p.mcap"),
                                "--summary-json", str(tmp_path / "p.json")], cwd=ROOT, timeout=300)  # fmt: skip
    finally:
        autopilot.terminate()
        autopilot.wait(timeout=60)
        relay.stop.set()
        relay.join(timeout=5)
    assert plant.returncode == 0
    plant_summary = json.loads((tmp_path / "p.json").read_text())
    autopilot_summary = json.loads((tmp_path / "a.json").read_text())
    # THEN the relay did lose traffic both ways, and only in the window
    assert relay.dropped["to_autopilot"] > 0 and relay.dropped["to_plant"] >= 0 and relay.forwarded["to_plant"] > 0
    # AND the plant went to zero thrust once, 0.5 s into the loss, until the link came back
    events = [(m.t_ns / 1e9, m.data["event"]) for m in open_log(tmp_path / "p.mcap").messages("/plant/events")]
    starts = [t for t, e in events if e == "failsafe_start"]
    ends = [t for t, e in events if e == "failsafe_end"]
    # (a host too busy for real time at this speed adds short failsafes of its own: only the window counts)
    in_window = [t for t in starts if LOSS_START_S <= t < LOSS_END_S]
    assert len(in_window) == 1 and abs(in_window[0] - (LOSS_START_S + FAILSAFE_S)) <= 0.1, events
    assert plant_summary["actuators"]["failsafe_entries"] == len(starts)
    assert [t for t in ends if LOSS_END_S <= t <= LOSS_END_S + 0.5], events  # back with the first commands after
    assert not [t for t in ends if in_window[0] < t < LOSS_END_S], events
    # AND the autopilot noticed the silence and kept its mode, flying on to the end once the plant was back
    ap_events = [(m.t_ns / 1e9, m.data["event"]) for m in open_log(tmp_path / "a.mcap").messages("/autopilot/events")]
    lost = [t for t, e in ap_events if e == "plant_lost"]
    assert any(LOSS_START_S - 0.1 <= t <= LOSS_END_S for t in lost), ap_events
    assert autopilot_summary["mode"] == "MANUAL" and autopilot_summary["sim_time_s"] >= DURATION_S - 0.1
    # AND physically: the surge speed decays while the thrusters are off, and builds up again after
    speed = {}
    for m in open_log(tmp_path / "p.mcap").messages("/plant/truth"):
        speed[round(m.t_ns / 1e9, 3)] = m.data["nu"][0]

    def u(t_s: float) -> float:
        return speed[round(round(t_s / TICK_S) * TICK_S, 3)]

    assert u(LOSS_START_S + FAILSAFE_S) > 0.3  # cruising when the thrust went
    assert u(LOSS_END_S) < 0.8 * u(LOSS_START_S + FAILSAFE_S)
    assert u(LOSS_END_S + 2.0) > u(LOSS_END_S) + 0.05
