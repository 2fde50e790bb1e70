"""The plant process loop: vehicle, sensors and ESCs on one side, the HIL link on the other.

Lockstep (the plant is the clock): for each tick at simulated ``t`` the bridge sends
the tick's sensor messages stamped ``t``, waits for the actuator message answering
``t``, hands it to the PWM→DroneCAN gateway, then advances ESCs and vehicle by one
tick (the vehicle integrates it in 1 ms RK4 steps). Nothing here reads the wall clock except the
I/O timeout on the blocking receive (``io_clock``).

Start-up handshake: until the first answer arrives, tick 0 is re-sent every
``resend_s`` (a UDP peer may not be listening yet); later ticks are re-sent the
same way when their answer is late (a datagram lost to a full socket buffer).
The autopilot answers a re-sent tick with its previous answer and never uses
the tick's measurements twice, so a re-send changes nothing. PX4's rule is to
send without waiting before the first actuator message; free-running until the
autopilot happens to be up would let its start-up time (wall time) decide the
trajectory, so tick 0 waits, the way a TCP simulator waits for PX4 to connect.

Real time: the same steps paced by a :class:`~cuv_hil.clock.MonotonicClock`; the
latest actuator message received before a tick applies to it (one tick of
latency, as on a real vehicle), and :class:`~cuv_hil.plant.timing.TickTiming`
records jitter and missed deadlines.

Failsafe: no usable actuator command for ``failsafe_timeout_s`` of simulated time
→ the gateway commands zero thrust; counted and logged; the next usable command
ends it.
"""

from __future__ import annotations

import hashlib
import math
import struct
from dataclasses import asdict, dataclass
from typing import Callable, Protocol, Sequence

from cuv_hil.clock import Clock, MonotonicClock
from cuv_hil.errors import PeerError
from cuv_hil.geo import GeoOrigin
from cuv_hil.mavlink import hil
from cuv_hil.mavlink.connection import Link
from cuv_hil.plant.bridge_params import BridgeParams
from cuv_hil.plant.hil_encoder import esc_status_messages, tick_messages
from cuv_hil.plant.state import Truth
from cuv_hil.plant.telemetry import PlantTelemetry
from cuv_hil.plant.timing import TickTiming, frozen_heap

_TRUTH_RECORD = struct.Struct("<q12d")
_STOP_CHECK_S = 0.1  # a blocking wait looks at the stop flag this often (wall time)
_ZERO6 = (0.0,) * 6


def _never() -> bool:
    return False


class _Vehicle(Protocol):
    def step(self, thrust_demand_n: Sequence[float], dt_ns: int) -> object: ...
    def truth(self) -> Truth: ...


class _Sensors(Protocol):
    def sample(self, truth: Truth) -> list: ...


class _Gateway(Protocol):
    def send_pwm(self, pwm_us: Sequence[int], now_ns: int) -> object: ...
    def send_normalized(self, values: Sequence[float], now_ns: int) -> object: ...
    def poll(self, now_ns: int) -> object: ...


class _Escs(Protocol):
    thrust_n: Sequence[float]

    def poll(self, now_ns: int) -> object: ...


@dataclass
class ActuatorCounters:
    answered: int = 0  # actuator messages applied
    stale: int = 0  # answers to a tick already answered (duplicates, late ones)
    other: int = 0  # accepted messages that are no actuator message (heartbeats, ...)
    clamped_channels: int = 0  # PWM outside [min, max] (or 0) / controls outside −1…1
    rejected: int = 0  # non-finite controls: the whole message dropped
    resent_ticks: int = 0  # a tick's messages sent again while waiting for its answer
    failsafe_entries: int = 0
    failsafe_ticks: int = 0


class PlantBridge:
    def __init__(
        self,
        params: BridgeParams,
        *,
        link: Link,
        vehicle: _Vehicle,
        sensors: _Sensors,
        gateway: _Gateway,
        escs: _Escs,
        origin: GeoOrigin,
        dvl_variance_m2ps2: float,
        recorder=None,
        io_clock: Clock | None = None,
        events: Callable[[int], object] | None = None,
    ) -> None:
        self.params = params
        self.events = events  # a scripted timeline (faults, current): called with t_ns at each tick boundary
        self.link = link
        self.vehicle = vehicle
        self.sensors = sensors
        self.gateway = gateway
        self.escs = escs
        self.origin = origin
        self.dvl_variance_m2ps2 = dvl_variance_m2ps2
        self.telemetry = None if recorder is None else PlantTelemetry(recorder, origin, lambda: self.t_ns)
        if self.telemetry is not None:
            self.telemetry.attach(link, gateway)
        self.io_clock = io_clock or MonotonicClock()
        self.counters = ActuatorCounters()
        self.timing: TickTiming | None = None
        self.ticks = 0
        self.t_ns = 0  # simulated time of the next tick
        self._tick_ns = params.tick_ns
        self._esc_period_ns = round(1e9 / params.esc_status_hz) if params.esc_status_hz else 0
        self._esc_max_age_ns = round(params.esc_status_max_age_s * 1e9)
        self._failsafe_timeout_ns = int(params.failsafe_timeout_s * 1e9)
        self._channels = params.esc_channels
        self._command: tuple[bool, tuple] | None = None  # (is PWM, sanitized values) of the last usable one
        self._command_t_ns: int | None = None
        self._in_failsafe = False
        self._last_msgs: list = []
        self._hash = hashlib.sha256()
        self._wall_start_ns = 0
        self._wall_end_ns = 0

    # ------------------------------------------------------------------ loops

    def run_lockstep(
        self,
        duration_ns: int,
        should_stop: Callable[[], bool] = _never,
        *,
        peer_step: Callable[[], object] | None = None,
        progress: Callable[[int], None] | None = None,
    ) -> dict:
        """Run ``duration_ns`` of simulated time, each tick waiting for its answer.

        ``peer_step`` (single-process runs) is called after the tick's messages are
        sent and before the wait: the in-process autopilot answers there.
        ``progress(t_ns)`` is called once per simulated second.
        """
        self._wall_start_ns = self.io_clock.now_ns()
        second_ns = 1_000_000_000
        while self.t_ns < duration_ns and not should_stop():
            t_ns = self.t_ns
            if self.events is not None:
                self.events(t_ns)
            time_usec = self._emit(t_ns)
            if peer_step is not None:
                peer_step()
            first = self.counters.answered == 0
            if not self._await_answer(time_usec, t_ns, should_stop, first=first):
                break
            if first:  # the peer's start-up is not the loop's speed
                self._wall_start_ns = self.io_clock.now_ns()
            self._advance(t_ns)
            self.t_ns = t_ns + self._tick_ns
            if progress is not None and self.t_ns % second_ns < self._tick_ns:
                progress(self.t_ns)
        self._wall_end_ns = self.io_clock.now_ns()
        return self.summary()

    def run_realtime(
        self,
        duration_ns: int,
        clock: MonotonicClock,
        should_stop: Callable[[], bool] = _never,
        *,
        progress: Callable[[int], None] | None = None,
    ) -> dict:
        """Run paced by ``clock``; the latest command received before a tick applies to it.

        Tick 0 is a lockstep handshake (the autopilot is up before the clock starts), so
        a peer's start-up shows neither as failsafe nor as missed deadlines.
        """
        speed = clock.speed
        self.timing = TickTiming(round(self._tick_ns / speed))
        second_ns = 1_000_000_000
        if not self._await_answer(self._emit(0), 0, should_stop, first=True):
            return self.summary()
        self._advance(0)
        self.t_ns = self._tick_ns
        self._wall_start_ns = self.io_clock.now_ns()
        with frozen_heap():  # a full GC of the start-up objects stopped the loop for ~85 ms
            base_ns = clock.now_ns() - self._tick_ns  # the clock's time of tick 0
            while self.t_ns < duration_ns and not should_stop():
                t_ns = self.t_ns
                clock.sleep_until_ns(base_ns + t_ns)
                start_ns = clock.now_ns() - base_ns
                if self.events is not None:
                    self.events(t_ns)
                self._take_latest(self.link.receive(), t_ns)
                self._emit(t_ns)
                self._advance(t_ns)
                end_ns = clock.now_ns() - base_ns
                self.timing.record(round(start_ns / speed), round(end_ns / speed), round(t_ns / speed))
                self.t_ns = t_ns + self._tick_ns
                if progress is not None and self.t_ns % second_ns < self._tick_ns:
                    progress(self.t_ns)
        self._wall_end_ns = self.io_clock.now_ns()
        return self.summary()

    # ------------------------------------------------------------ tick steps

    def _emit(self, t_ns: int) -> int:
        """Send the tick's messages, then do the bookkeeping while the autopilot computes."""
        truth = self.vehicle.truth()
        samples = self.sensors.sample(truth)
        msgs = tick_messages(
            truth,
            samples,
            self.origin,
            dvl_variance_m2ps2=self.dvl_variance_m2ps2,
            send_truth=self.params.send_truth,
        )
        if self._esc_period_ns and t_ns % self._esc_period_ns < self._tick_ns:  # the ESCs' telemetry, 10 Hz
            msgs = esc_status_messages(hil.t_ns_to_usec(t_ns), self.gateway.statuses, t_ns, self._esc_max_age_ns) + msgs
        self.link.send_many(msgs)
        self._last_msgs = msgs
        self._hash.update(_TRUTH_RECORD.pack(truth.t_ns, *truth.eta, *truth.nu))
        self.gateway.poll(t_ns)  # the ESCs' Status frames of the last tick
        if self.telemetry is not None:
            self.telemetry.tick(truth, samples, self.escs.duty_pct, self.gateway.statuses)  # statuses last
        return hil.t_ns_to_usec(t_ns)

    def _await_answer(self, time_usec: int, t_ns: int, should_stop: Callable[[], bool], *, first: bool) -> bool:
        """True once the answer to ``time_usec`` is applied; False if stopped while waiting."""
        if self._take_answer(self.link.receive(), time_usec, t_ns):
            return True  # already there (one process: the autopilot answered in peer_step)
        p = self.params
        timeout_ns = int((p.startup_timeout_s if first else p.peer_timeout_s) * 1e9)
        deadline_ns = self.io_clock.now_ns() + timeout_ns
        slice_s = min(p.resend_s, _STOP_CHECK_S)
        resend_ns = self.io_clock.now_ns() + int(p.resend_s * 1e9)
        while True:
            if self._take_answer(self.link.receive(), time_usec, t_ns):
                return True
            remaining_s = (deadline_ns - self.io_clock.now_ns()) / 1e9
            if remaining_s <= 0:
                what = "the first answer" if first else f"the answer to HIL_SENSOR t={t_ns / 1e9:.3f} s"
                raise PeerError(
                    f"autopilot silent on HIL link {self.link.url}: no actuator message "
                    f"({what}) within {timeout_ns / 1e9:g} s (lockstep)"
                )
            if should_stop():
                return False
            self.link.wait(min(slice_s, remaining_s), p.spin_wait_s)
            if self.io_clock.now_ns() >= resend_ns:  # the peer starting up, or a datagram lost
                self.link.send_many(self._last_msgs)
                self.counters.resent_ticks += 1
                resend_ns = self.io_clock.now_ns() + int(p.resend_s * 1e9)

    def _take_answer(self, msgs: list, time_usec: int, t_ns: int) -> bool:
        answered = False
        for msg in msgs:
            cmd = hil.parse_actuators(msg, self._channels)
            if cmd is None:
                self.counters.other += 1
            elif answered or not cmd.answers(time_usec):
                self.counters.stale += 1
            else:
                answered = True
                self._apply(cmd, t_ns)
        return answered

    def _take_latest(self, msgs: list, t_ns: int) -> None:
        latest = None
        for msg in msgs:
            cmd = hil.parse_actuators(msg, self._channels)
            if cmd is None:
                self.counters.other += 1
                continue
            if latest is not None:
                self.counters.stale += 1
            latest = cmd
        if latest is not None:
            self._apply(latest, t_ns)

    def _apply(self, cmd: hil.ActuatorCommand, t_ns: int) -> None:
        p = self.params
        if cmd.pwm_us is not None:
            clean = hil.sanitize_pwm(cmd.pwm_us, min_us=p.pwm_min_us, max_us=p.pwm_max_us)
        else:
            clean = hil.sanitize_normalized(cmd.normalized if cmd.armed else _ZERO6)
        self.counters.answered += 1
        self.counters.clamped_channels += clean.clamped
        if clean.rejected:
            self.counters.rejected += 1
            return
        self._command = (cmd.pwm_us is not None, clean.values)
        self._command_t_ns = t_ns
        if self._in_failsafe:
            self._in_failsafe = False
            self._event(t_ns, "failsafe_end")

    def _advance(self, t_ns: int) -> None:
        """Command → CAN → ESCs at ``t_ns``; the vehicle holds their thrust over the tick.

        The vehicle splits the tick into its own RK4 steps (``integrator.dt_s``, 1 ms:
        4 per tick); the ESCs move once per tick, as often as they get a command.
        """
        self._send_command(t_ns)
        self.escs.poll(t_ns)
        self.vehicle.step(self.escs.thrust_n, self._tick_ns)
        self.ticks += 1

    def _send_command(self, t_ns: int) -> None:
        timeout_ns = self._failsafe_timeout_ns
        last_ns = 0 if self._command_t_ns is None else self._command_t_ns  # the run's start counts as a command
        if t_ns - last_ns >= timeout_ns:
            if not self._in_failsafe:
                self._in_failsafe = True
                self.counters.failsafe_entries += 1
                self._event(t_ns, "failsafe_start")
            self.counters.failsafe_ticks += 1
        if self._command is None or self._in_failsafe:
            sent = self.gateway.send_normalized(_ZERO6, t_ns)
        elif self._command[0]:
            sent = self.gateway.send_pwm(self._command[1], t_ns)
        else:
            sent = self.gateway.send_normalized(self._command[1], t_ns)
        if self.telemetry is not None:
            self.telemetry.command(t_ns, sent, self._in_failsafe)

    def _event(self, t_ns: int, kind: str) -> None:
        if self.telemetry is not None:
            self.telemetry.event(t_ns, kind)

    # --------------------------------------------------------------- summary

    def summary(self) -> dict:
        wall_s = (self._wall_end_ns - self._wall_start_ns) / 1e9
        sim_s = self.t_ns / 1e9
        out = {
            "ticks": self.ticks,
            "sim_time_s": sim_s,
            "wall_time_s": wall_s,
            "real_time_factor": sim_s / wall_s if wall_s > 0 else None,
            "link": self.link.counters.as_dict(),
            "actuators": asdict(self.counters),
            "gateway": dict(getattr(self.gateway, "counters", {})),
            "escs": dict(getattr(self.escs, "counters", {})),
            "truth_sha256": self._hash.hexdigest(),
            "final": _final_state(self.vehicle.truth()),
        }
        if self.timing is not None:
            out["timing"] = self.timing.summary()
        return out


def _final_state(truth: Truth) -> dict:
    x, y, z, _, _, psi = truth.eta
    return {
        "north_m": x,
        "east_m": y,
        "depth_m": z,
        "heading_deg": math.degrees(psi),
        "speed_mps": math.hypot(truth.nu[0], truth.nu[1]),
    }
