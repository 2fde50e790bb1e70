"""The run config: one file composing plant, sensors, ESCs, autopilot, links, seed and duration.

``configs/default.yaml`` is the shipped one; each part may be a file name of its
own (``vehicle: vehicle/canterbury.yaml``). This module also builds each side of
the loop from the config, so ``cuv-hil plant``, ``cuv-hil autopilot``, ``cuv-hil
run`` and the benchmarks assemble exactly the same objects. The two sides share
nothing but the config file: the plant's builder reads only its sections, the
autopilot's only ``autopilot``.

Seeding: ``SeedSequence(seed).spawn(2)`` → (sensors, environment), in that order.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Literal

import numpy as np
from pydantic import Field

from cuv_hil.autopilot.params import GuidanceParams, NavigationParams
from cuv_hil.autopilot.process_params import (
    AutopilotProcessParams,
    EllipseReference,
    PointReference,
    Reference,
)
from cuv_hil.config import Model, load, with_overrides
from cuv_hil.esc.params import EscParams
from cuv_hil.geo import GeoOrigin
from cuv_hil.log.log_params import LogParams
from cuv_hil.mavlink.connection import Link
from cuv_hil.paths import CONFIG_DIR
from cuv_hil.plant.bridge_params import BridgeParams
from cuv_hil.plant.params import EnvironmentParams, VehicleParams
from cuv_hil.plant.sensor_params import SensorParams

if TYPE_CHECKING:  # each side's modules are imported where it is built: the autopilot's never
    # need the plant's (a replay builds only the autopilot), nor the plant's the autopilot's
    from cuv_hil.autopilot.guidance import EllipseTrajectory, PointTarget, WaypointMission
    from cuv_hil.autopilot.navigation import Navigator
    from cuv_hil.autopilot.process import AutopilotProcess
    from cuv_hil.plant.bridge import PlantBridge

DEFAULT_CONFIG = CONFIG_DIR / "default.yaml"


class RunConfig(Model):
    seed: int = Field(ge=0, lt=1 << 63)
    duration_s: float = Field(gt=0)  # simulated time
    timing: Literal["lockstep", "realtime"] = "lockstep"
    speed: float = Field(default=1.0, gt=0)  # real time only: X times real time
    dynamics: Literal["decoupled", "sixdof"] = "decoupled"
    vehicle: VehicleParams
    environment: EnvironmentParams = EnvironmentParams()
    sensors: SensorParams
    esc: EscParams = EscParams()
    bridge: BridgeParams = BridgeParams()
    autopilot: AutopilotProcessParams
    log: LogParams = LogParams()

    @property
    def duration_ns(self) -> int:
        return round(self.duration_s * 1e9)


def load_run_config(path: str | Path | None = None) -> RunConfig:
    return load(path or DEFAULT_CONFIG, RunConfig)


def load_demo_config() -> RunConfig:
    """The shipped run config with the demo mission of ``configs/demo.yaml`` (dotted overrides)."""
    import yaml

    demo_path = DEFAULT_CONFIG.with_name("demo.yaml")
    overrides = yaml.safe_load(demo_path.read_text(encoding="utf-8"))
    return with_overrides(load_run_config(), overrides, source=str(demo_path))


# ------------------------------------------------------------------ the plant side


def build_plant(config: RunConfig, *, recorder=None) -> tuple[PlantBridge, list]:
    """The plant bridge and the objects to close after the run (link, buses)."""
    from cuv_hil.esc.bus import open_bus
    from cuv_hil.esc.emulator import EscBank
    from cuv_hil.esc.gateway import EscGateway
    from cuv_hil.plant.bridge import PlantBridge
    from cuv_hil.plant.environment import Environment
    from cuv_hil.plant.sensors import SensorSuite
    from cuv_hil.plant.thrusters import duty_to_thrust_n
    from cuv_hil.plant.vehicle import Vehicle

    sensor_seed, environment_seed = np.random.SeedSequence(config.seed).spawn(2)
    vehicle = Vehicle(
        config.vehicle,
        config.dynamics,
        Environment(config.environment, np.random.default_rng(environment_seed)),
    )
    sensors = SensorSuite(config.sensors, sensor_seed)
    esc_bus = open_bus(config.esc.bus)
    gateway_bus = open_bus(config.esc.bus)
    escs = EscBank(config.esc.bank, esc_bus, partial(duty_to_thrust_n, fit=config.vehicle.thrusters.fit), config.esc.backend)
    gateway = EscGateway(config.esc.gateway, gateway_bus)
    b = config.bridge
    link = Link(
        b.link,
        name="plant→autopilot",
        source_system=b.system_id,
        source_component=b.component_id,
        peer=(b.autopilot_system_id, b.autopilot_component_id),
    )
    origin = config.sensors.gps.origin
    bridge = PlantBridge(
        b,
        link=link,
        vehicle=vehicle,
        sensors=sensors,
        gateway=gateway,
        escs=escs,
        origin=GeoOrigin(origin.lat_deg, origin.lon_deg),
        dvl_variance_m2ps2=config.sensors.dvl.sigma_mps**2,
        recorder=recorder,
    )
    return bridge, [link, esc_bus, gateway_bus]


# -------------------------------------------------------------- the autopilot side

def _ekf_estimator(nav: NavigationParams):
    from cuv_hil.autopilot.ekf import EkfEstimator

    return EkfEstimator(nav.ekf, nav.depth_filter)


def _raw_estimator(nav: NavigationParams):
    from cuv_hil.autopilot.raw_estimator import RawEstimator

    return RawEstimator(nav.ekf.health.imu_timeout_s, nav.depth_filter.timeout_s)


ESTIMATORS = {"ekf": _ekf_estimator, "raw": _raw_estimator}


RETUNE = {  # a PARAM_SET of the navigation config reaching the estimator (the raw one has no noise model)
    "ekf": lambda estimator, nav: estimator.retune(nav.ekf, nav.depth_filter),
    "raw": lambda estimator, nav: None,
}


def build_navigator(params: NavigationParams, estimator: str) -> Navigator:
    from cuv_hil.autopilot.navigation import Navigator

    return Navigator(params, ESTIMATORS[estimator](params))



def build_reference(ref: Reference, guidance: GuidanceParams) -> PointTarget | WaypointMission | EllipseTrajectory:
    """AUTO's reference from a run config's ``autopilot.reference``."""
    from cuv_hil.autopilot.guidance import EllipseTrajectory, PointTarget, Waypoint, WaypointMission

    if isinstance(ref, PointReference):
        return PointTarget(ref.north_m, ref.east_m, ref.depth_m)
    if isinstance(ref, EllipseReference):
        return EllipseTrajectory(guidance.ellipse, ref.start_s, ref.depth_m)
    waypoints = tuple(Waypoint(w.north_m, w.east_m, w.depth_m) for w in ref.waypoints)
    return WaypointMission(waypoints, guidance.acceptance_radius_m)


def build_autopilot(config: RunConfig, *, recorder=None) -> tuple[AutopilotProcess, list]:
    from cuv_hil.autopilot.process import AutopilotProcess

    a = config.autopilot
    link = Link(
        a.link,
        name="autopilot→plant",
        source_system=a.system_id,
        source_component=a.component_id,
        peer=(a.plant_system_id, a.plant_component_id),
    )
    closers = [link]
    navigator = build_navigator(a.navigation, a.estimator)
    if a.reference is not None:
        navigator.set_reference(build_reference(a.reference, a.navigation.guidance))
    process = AutopilotProcess(a, link=link, navigator=navigator, recorder=recorder)
    if a.gcs is not None:
        closers.append(attach_gcs(process, navigator, a))
    return process, closers


def attach_gcs(process: AutopilotProcess, navigator: Navigator, a: AutopilotProcessParams):
    """The GCS server with the process as its vehicle and the config as its parameters (``process.gcs``)."""
    from cuv_hil.autopilot.gcs_adapter import GcsAdapter
    from cuv_hil.autopilot.param_store import AutopilotParamStore
    from cuv_hil.mavlink.gcs.server import GcsServer

    adapter = GcsAdapter(process, navigator, GeoOrigin(a.gcs.origin.lat_deg, a.gcs.origin.lon_deg))
    store = AutopilotParamStore(process, navigator, partial(RETUNE[a.estimator], navigator.estimator))
    process.gcs = GcsServer(a.gcs, adapter, store)
    if process.telemetry is not None:
        process.telemetry.attach_gcs(process.gcs.link)
    return process.gcs


def close_all(closers: list) -> None:
    for obj in reversed(closers):
        close = getattr(obj, "close", None) or getattr(obj, "shutdown", None)
        if close is not None:
            try:
                close()
            except Exception:  # closing on the way out must not hide the run's own outcome
                pass
