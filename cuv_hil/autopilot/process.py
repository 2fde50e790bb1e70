"""The autopilot process loop: HIL link in, actuator messages out, the mode machine between.

Event driven, as PX4 is in HIL: every new HIL_SENSOR (stamped with the plant's
simulated time) is one control step, answered by one actuator message carrying
the same ``time_usec``; so lockstep and real time run the same code here. The
measurements of a tick (GPS, DVL, truth) arrive before its HIL_SENSOR.

A HIL_SENSOR whose time equals the last one is a re-send (the plant's start-up
handshake, or a duplicated datagram): it is answered with the same message again
and never fed to the estimator twice; an older one is dropped. Both are counted.

Hooks:
- ``navigator``: the navigation stack (EKF, guidance, control). It is fed every
  measurement and asked for six thrusts (N) in the modes it serves.
- ``gcs``: the GCS server (``cuv_hil.mavlink.gcs.server.GcsServer``, its own link on
  UDP 14550) with ``gcs_adapter.GcsAdapter`` as its vehicle, stepped at most every
  ``gcs_step_s`` after a batch of HIL messages or an idle poll (10 ms while a GCS is
  attached), on the clock ``gcs_time`` names: ``wall`` (default: a real ground station's
  heartbeats and timeouts are in wall time, and lockstep may run 10x faster than it) or
  ``simulated`` (a ground station stepped in simulated time, as the mission runner does).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Callable, Protocol

from cuv_hil.autopilot import manual
from cuv_hil.autopilot.esc_monitor import EscMonitor
from cuv_hil.autopilot.allocation import thrust_to_duty_pct, thrusts_to_duty_pct
from cuv_hil.autopilot.hil_decoder import HilDecoder
from cuv_hil.autopilot.measurements import Measurement, sample_measurements
from cuv_hil.autopilot.modes import Mode, ModeInputs, Transition, transition
from cuv_hil.autopilot.outputs import ENCODERS
from cuv_hil.autopilot.process_params import AutopilotProcessParams
from cuv_hil.autopilot.telemetry import AutopilotTelemetry
from cuv_hil.clock import Clock, MonotonicClock
from cuv_hil.errors import PeerError
from cuv_hil.geo import GeoOrigin
from cuv_hil.mavlink import hil
from cuv_hil.mavlink.connection import Link

Six = tuple[float, float, float, float, float, float]
_ZERO6: Six = (0.0,) * 6
GCS_TIME: dict[str, Callable[["AutopilotProcess"], Callable[[], int]]] = {
    "wall": lambda process: process.io_clock.now_ns,
    "simulated": lambda process: lambda: process.t_ns,
}
_DISARMED, _MANUAL = Mode.DISARMED, Mode.MANUAL  # (``Mode.X`` is a lookup through the enum's metaclass: ~0.2 us)
_GCS_IDLE_POLL_S = 0.01  # idle wait on the HIL link while a GCS is attached: its requests are served this soon


class Navigator(Protocol):
    def update(self, measurement: Measurement) -> None: ...
    def inputs(self, t_ns: int) -> ModeInputs: ...  # heading / depth / position / mission available
    def thrust_demand_n(self, mode: Mode, t_ns: int) -> Six: ...


class GcsHost(Protocol):
    """The GCS side (``cuv_hil.mavlink.gcs.server.GcsServer``): owns its link, routes, answers."""

    def step(self, now_ns: int) -> None: ...

    @property
    def link(self) -> Link: ...  # its socket also wakes the loop's idle wait


@dataclass
class AutopilotCounters:
    steps: int = 0  # HIL_SENSOR answered with a fresh command
    duplicates: int = 0  # messages of a tick already stepped (re-sent): HIL_SENSOR answered again, none re-used
    out_of_order: int = 0  # HIL_SENSOR older than the last one: dropped
    measurements: int = 0
    manual_control: int = 0
    other: int = 0  # accepted messages nobody here uses
    mode_refusals: int = 0
    plant_lost: int = 0  # silences longer than peer_timeout_s after the start


class AutopilotProcess:
    def __init__(
        self,
        params: AutopilotProcessParams,
        *,
        link: Link,
        navigator: Navigator | None = None,
        gcs: GcsHost | None = None,
        recorder=None,
        io_clock: Clock | None = None,
    ) -> None:
        self.params = params
        self.link = link
        self.navigator = navigator
        self.gcs = gcs
        origin = GeoOrigin(params.decoder.origin_lat_deg, params.decoder.origin_lon_deg)
        self.telemetry = None if recorder is None else AutopilotTelemetry(recorder, origin, lambda: self.t_ns)
        if self.telemetry is not None:
            self.telemetry.attach(link)
        self.io_clock = io_clock or MonotonicClock()
        self.decoder = HilDecoder(params.decoder)
        self.counters = AutopilotCounters()
        self.mode = Mode.DISARMED
        self.last_refusal = ""
        self.t_ns = 0  # the plant's simulated time, from the last HIL_SENSOR
        self._last_sensor_usec = -1
        self._last_answer = None
        self._manual_sticks: tuple[int, int, int] | None = None
        self._manual_t_ns: int | None = None
        self._profile_starts_ns = tuple(round(s.start_s * 1e9) for s in params.manual.profile)
        self._profile_thrusts = tuple(s.thrust_n for s in params.manual.profile)
        self._encode = ENCODERS[params.output.message]
        # an encoder that packs the answer's payload itself: the link frames it (no message object a tick)
        self._encode_payload = getattr(self._encode, "payload", None)
        self._answer_args: tuple = ()
        self._schedule = [(round(r.at_s * 1e9), Mode[r.mode]) for r in params.mode_schedule]
        self._handlers: dict[int, Callable] = {
            hil.ID_HIL_SENSOR: self._on_sensor,
            hil.ID_VISION_SPEED_ESTIMATE: lambda m: self._feed_sensor(m, m.usec, self.decoder.velocity),
            hil.ID_HIL_GPS: lambda m: self._feed_sensor(m, m.time_usec, self.decoder.position),
            hil.ID_HIL_STATE_QUATERNION: self._on_truth,
            hil.ID_MANUAL_CONTROL: self._on_manual_control,
        }
        self.escs = EscMonitor(round(params.esc_timeout_s * 1e9))
        self._handlers[hil.ID_ESC_STATUS] = lambda m: self.escs.on_status(m, self.t_ns)
        self._gcs_due_ns = 0
        self._gcs_now = GCS_TIME[params.gcs_time](self)
        self.thrust_n: Six = _ZERO6
        fit = params.navigation.allocation.fit
        self.duty_pct: Six = tuple(thrust_to_duty_pct(f, fit) for f in _ZERO6)  # of thrust_n, as last sent
        self._heard_ns: int | None = None  # io_clock time of the last message from the plant
        self._lost = False
        set_unread = getattr(link, "set_unread", None)
        if set_unread is not None and not params.perfect_sensors:  # (not a runtime parameter)
            set_unread((hil.ID_HIL_STATE_QUATERNION,))  # _on_truth would do nothing with it
        self.request_mode(params.start_mode)  # a refusal leaves DISARMED and says why in last_refusal

    # ------------------------------------------------------------------ loop

    def run(self, should_stop: Callable[[], bool] = lambda: False, *, poll_s: float = 0.2) -> dict:
        """Serve the links until ``should_stop()``; PeerError if the plant never speaks."""
        p = self.params
        started_ns = self.io_clock.now_ns()
        if self.gcs is not None:
            poll_s = min(poll_s, _GCS_IDLE_POLL_S)
        while not should_stop():
            self.serve_once(poll_s)
            now_ns = self.io_clock.now_ns()
            if self._heard_ns is None and now_ns - started_ns > p.startup_timeout_s * 1e9:
                raise PeerError(
                    f"plant silent on HIL link {self.link.url}: no HIL_SENSOR within {p.startup_timeout_s:g} s"
                )
            if self._heard_ns is not None and not self._lost and now_ns - self._heard_ns > p.peer_timeout_s * 1e9:
                self._lost = True
                self.counters.plant_lost += 1
                self._event("plant_lost")
        return self.summary()

    def serve_once(self, timeout_s: float) -> None:
        """Wait up to ``timeout_s`` (wall time, I/O) for the HIL link, handle all pending, serve the GCS."""
        also = (self.gcs.link,) if self.gcs is not None else ()
        if not self.link.wait(timeout_s, self.params.spin_wait_s, also=also):
            self._serve_gcs(at_once=True)  # idle, or woken by the ground station: answer it now
            return
        msgs = self.link.receive()
        if msgs:
            self._heard_ns = self.io_clock.now_ns()
            self._lost = False
        for msg in msgs:
            self.handle(msg)
        self._serve_gcs()

    def handle(self, msg) -> None:
        handler = self._handlers.get(msg._header.msgId)  # msg.get_msgId()
        if handler is None:
            self.counters.other += 1
        else:
            handler(msg)

    def _serve_gcs(self, at_once: bool = False) -> None:
        """Between HIL ticks at most every ``gcs_step_s`` (a tick must stay cheap); ``at_once`` when idle."""
        if self.gcs is None:
            return
        now_ns = self._gcs_now()
        if at_once or now_ns >= self._gcs_due_ns:
            self._gcs_due_ns = now_ns + round(self.params.gcs_step_s * 1e9)
            self.gcs.step(now_ns)

    @property
    def plant_alive(self) -> bool:
        """The plant has spoken and has not been silent for ``peer_timeout_s``."""
        return self._heard_ns is not None and not self._lost

    @property
    def plant_lost(self) -> bool:
        return self._lost

    # -------------------------------------------------------------- messages

    def _on_sensor(self, msg) -> None:
        self.on_sensor_fields(msg.__dict__.get("_cuv_fields"), msg)  # the link's wire tuple, if it set one

    def on_sensor_fields(self, fields: tuple | None, msg=None) -> None:
        """A HIL_SENSOR handled from its unpacked payload (``fields``, wire order) or, without, from ``msg``
        (a replay hands its datagrams' tuples here without a message object)."""
        time_usec = fields[0] if fields is not None else msg.time_usec
        last_usec = self._last_sensor_usec
        if time_usec <= last_usec:
            if time_usec < last_usec:
                self.counters.out_of_order += 1
                return
            if self._last_answer is not None:
                self.counters.duplicates += 1
                last = self._last_answer
                if type(last) is bytes:  # a packed payload (of the message ``_answer_message`` makes)
                    self.link.send_packed(self._encode.msg_id, last, self._answer_message)
                else:
                    self.link.send(last)
                return
        self._last_sensor_usec = time_usec
        self.t_ns = t_ns = time_usec * 1000  # hil.usec_to_t_ns (a call less per tick)
        params = self.params  # read per tick: a PARAM_SET may replace it
        if not params.perfect_sensors:  # with perfect sensors, HIL_STATE_QUATERNION fed them
            decoder = self.decoder
            sample = decoder.sensor_sample_fields(fields) if fields is not None else decoder.sensor_sample(msg)
            update_sample = getattr(self.navigator, "update_sample", None)
            if update_sample is not None:  # the tick's IMU, heading and depth in one call, no Measurement objects
                self.counters.measurements += update_sample(sample)
            else:
                for m in sample_measurements(sample):
                    self._feed(m)
        schedule = self._schedule
        while schedule and schedule[0][0] <= t_ns:
            self.request_mode(schedule.pop(0)[1])
        thrust = self.thrust_n = self._thrust_demand_n(t_ns)
        allocation = params.navigation.allocation
        duty = self.duty_pct = thrusts_to_duty_pct(thrust, allocation.fit)
        args = (time_usec, duty, self.mode is not _DISARMED, params.output, allocation.pwm)  # .armed
        encode_payload = self._encode_payload
        answer = encode_payload(*args) if encode_payload is not None else None
        if answer is not None:
            self._answer_args = args
            self.link.send_packed(self._encode.msg_id, answer, self._answer_message)
        else:
            answer = self._encode(*args)
            self.link.send(answer)
        self._last_answer = answer
        self.counters.steps += 1
        if self.telemetry is not None:
            self.telemetry.step(t_ns, self.mode, thrust, duty, self.navigator)

    def _answer_message(self):
        """The message of the last answer sent as a packed payload (for a tap, or a signing link)."""
        return self._encode(*self._answer_args)

    def _feed_sensor(self, msg, time_usec: int, decode: Callable) -> None:
        """A measurement of a tick not yet stepped; one of a re-sent tick is a duplicate."""
        if self.params.perfect_sensors:
            return
        if time_usec <= self._last_sensor_usec:
            self.counters.duplicates += 1
            return
        self._feed(decode(msg))

    def _feed(self, measurement: Measurement) -> None:
        self.counters.measurements += 1
        if self.navigator is not None:
            self.navigator.update(measurement)

    def _on_truth(self, msg) -> None:
        """Ground truth (logged by the link's tap); it steers only when the config asks for perfect sensors."""
        if self.params.perfect_sensors:
            if msg.time_usec <= self._last_sensor_usec:
                self.counters.duplicates += 1
                return
            for m in self.decoder.truth(msg):
                self._feed(m)

    def _on_manual_control(self, msg) -> None:
        self.counters.manual_control += 1
        self.manual_input(msg.x, msg.z, msg.r)

    def manual_input(self, x: int, z: int, r: int) -> None:
        """Sticks in MANUAL_CONTROL units (x, r: ±1000; z: 0..1000, 500 neutral), from either link."""
        self._manual_sticks = (x, z, r)
        self._manual_t_ns = self.t_ns

    # ----------------------------------------------------------------- modes

    def inputs(self) -> ModeInputs:
        nav = self.navigator.inputs(self.t_ns) if self.navigator is not None else ModeInputs()
        return ModeInputs(
            manual_input=bool(self._profile_thrusts) or self._sticks_fresh(),
            heading=nav.heading,
            depth=nav.depth,
            position=nav.position,
            mission=nav.mission,
        )

    def request_mode(self, requested: Mode) -> Transition:
        result = transition(self.mode, requested, self.inputs())
        if result.accepted:
            if result.mode is not self.mode:
                self._event(f"mode {self.mode.name} -> {result.mode.name}")
                if self.telemetry is not None:
                    self.telemetry.mode(self.t_ns, self.mode.name, result.mode.name)
            self.mode = result.mode
        else:
            self.counters.mode_refusals += 1
            self.last_refusal = result.reason
            self._event(result.reason)
        return result

    def _sticks_fresh(self) -> bool:
        if self._manual_t_ns is None:
            return False
        return self.t_ns - self._manual_t_ns <= self.params.manual.manual_control_timeout_s * 1e9

    def _thrust_demand_n(self, t_ns: int) -> Six:
        mode = self.mode
        if mode is _DISARMED:
            return _ZERO6
        if mode is _MANUAL:
            if self._manual_t_ns is not None and self._sticks_fresh():
                x, z, r = self._manual_sticks
                return manual.sticks_thrust_n(x, z, r, self.params.manual.max_thrust_n)
            return manual.profile_thrust_n(self._profile_starts_ns, self._profile_thrusts, t_ns)
        return self.navigator.thrust_demand_n(mode, t_ns)

    # --------------------------------------------------------------- summary

    def log_event(self, text: str) -> None:
        """An event from outside the loop (the GCS adapter's failsafes) into the flight log."""
        self._event(text)

    def _event(self, text: str) -> None:
        if self.telemetry is not None:
            self.telemetry.event(self.t_ns, text)

    def summary(self) -> dict:
        out = {
            "mode": self.mode.name,
            "sim_time_s": self.t_ns / 1e9,
            "link": self.link.counters.as_dict(),
            "autopilot": asdict(self.counters),
            "escs": {"messages": self.escs.messages, "bad": self.escs.bad},
        }
        if self.gcs is not None and hasattr(self.gcs, "all_counters"):
            out["gcs"] = self.gcs.all_counters()
        if self.last_refusal:
            out["last_refusal"] = self.last_refusal
        return out
