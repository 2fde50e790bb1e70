"""The whole loop in the test's process (plant, ESCs, autopilot with its GCS server), stepped by
the test in simulated time, and a pymavlink ground station on its own UDP socket on 127.0.0.1.

The GCS services run on simulated time here (``autopilot.gcs_time: simulated``, stepped on every
serve), so each exchange is: the client sends, the test advances the loop, the client reads what
came back. Nothing depends on the host's speed.
"""

from __future__ import annotations

import contextlib
from typing import Iterator

from gcs_support import Client

from cuv_hil.config import with_overrides
from cuv_hil.launch import with_free_port
from cuv_hil.mavlink.gcs.dialect import mavlink
from cuv_hil.system import build_autopilot, build_plant, close_all, load_run_config


def statustext(msgs) -> str:
    """All STATUSTEXT of ``msgs`` joined (a long one comes in 50-byte chunks)."""
    return "".join(m.text for m in msgs if m.get_type() == "STATUSTEXT")


class Loop:
    def __init__(self, config) -> None:
        self.config = config
        self.process, self._ap_closers = build_autopilot(config)
        self.bridge, self._plant_closers = build_plant(config)
        self.adapter = self.process.gcs._vehicle
        self.store = self.process.gcs.parameters._store

    def advance(self, seconds: float) -> None:
        until = self.bridge.t_ns + round(seconds * 1e9)
        timeout = self.config.bridge.peer_timeout_s
        self.bridge.run_lockstep(until, peer_step=lambda: self.process.serve_once(timeout))

    def close(self) -> None:
        close_all(self._plant_closers + self._ap_closers)


class Station(Client):
    """The client side, stepped with the loop: ``exchange`` sends, advances, returns what came back."""

    def __init__(self, loop_factory) -> None:
        super().__init__()
        self.loop: Loop = loop_factory(self.port)
        self.beating = True

    def run(self, seconds: float, step_s: float = 0.1) -> list:
        """Advance the loop ``seconds`` (heartbeat every simulated second while ``beating``); all received."""
        out: list = []
        t = 0.0
        while t < seconds - 1e-9:
            if self.beating and round(t / step_s) % round(1.0 / step_s) == 0:
                self.heartbeat()
            self.loop.advance(step_s)
            out += self.drain(0.005)
            t += step_s
        return out

    def exchange(self, send=None, seconds: float = 0.1) -> list:
        if send is not None:
            send()
        return self.run(seconds)

    def command(self, cmd: int, *params: float):
        msgs = self.exchange(lambda: self.command_long(cmd, *params), 0.2)
        acks = [m for m in msgs if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        assert len(acks) == 1, f"expected one COMMAND_ACK for {cmd}, got {acks}"
        return acks[0], statustext(msgs)

    def arm_when_ready(self, max_s: float = 15.0):
        for _ in range(round(max_s / 0.5)):
            ack, texts = self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            if ack.result == mavlink.MAV_RESULT_ACCEPTED:
                return ack
            self.run(0.3)
        raise AssertionError(f"never armed: {texts}")


def loop_config(port: int, **overrides):
    base = load_run_config()
    config = with_overrides(base, {
        "autopilot.initial_mode": "DISARMED",
        "autopilot.manual.profile": (),
        "autopilot.gcs.connection": f"udpout:127.0.0.1:{port}",
        "autopilot.gcs_time": "simulated",
        "autopilot.gcs_step_s": 0.001,
        "duration_s": 600.0,
        **overrides,
    })  # fmt: skip
    return with_free_port(config)


@contextlib.contextmanager
def station(**overrides) -> Iterator[Station]:
    s = Station(lambda port: Loop(loop_config(port, **overrides)))
    try:
        s.run(0.3)  # the GCS heard our heartbeat, we heard its own
        yield s
    finally:
        s.loop.close()
        s.close()
