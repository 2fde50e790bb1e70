"""The GCS link's ``ParamStore`` backed by the autopilot's own config.

Each parameter names one field of ``AutopilotProcessParams`` (a dotted path, with an
index for an element of a tuple such as the EKF's Q diagonal). Its bounds are the
pydantic Field constraints of that field (``ge``/``gt`` → min, ``le``/``lt`` → max; a
strict bound is met by revalidation, which refuses the bound itself; no bound → the
REAL32 limit), its default the config's value at start. A PARAM_SET builds a new config
with ``cuv_hil.config.with_overrides`` (so every model validator runs) and hands it to
what depends on it: the process (``process.params``), the Navigator (``retune``: gains,
limits, guidance radii) and the estimator (``retune_estimator``: EKF and heave-filter
noise, gates, health limits) — live, without losing the filter's state.

``FS_GCS_ACTION`` is the GCS-loss failsafe as a number: 0 continue, 1 surface.
Persistence is the GCS parameter service's (``gcs.params.file``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import annotated_types
from pydantic import BaseModel

from cuv_hil.autopilot.navigation import Navigator
from cuv_hil.autopilot.params import NavigationParams
from cuv_hil.autopilot.process import AutopilotProcess
from cuv_hil.autopilot.process_params import AutopilotProcessParams
from cuv_hil.config import with_overrides
from cuv_hil.errors import ConfigError
from cuv_hil.mavlink.gcs.vehicle import Outcome, ParamDef

FLT_MAX = 3.4028234663852886e38
_NAV = "navigation."
_LOSS_ACTIONS = ("continue", "surface")  # FS_GCS_ACTION 0, 1

# name (<= 16 chars), config path (".N" = tuple element), what the operator reads
PARAMETERS: tuple[tuple[str, str, str], ...] = (
    ("SURGE_KP", "navigation.control.surge.kp", "surge PI proportional gain (N/m of along-track error)"),
    ("SURGE_KI", "navigation.control.surge.ki", "surge PI integral gain (N/(m s))"),
    ("SURGE_I_LIM", "navigation.control.surge.integral_limit", "surge integral term limit (N)"),
    ("SURGE_MAX_N", "navigation.control.surge.output_limit", "surge force limit (N)"),
    ("YAW_KP", "navigation.control.yaw.kp", "yaw proportional gain (N m/rad)"),
    ("YAW_KI", "navigation.control.yaw.ki", "yaw integral gain (N m/(rad s))"),
    ("YAW_KD", "navigation.control.yaw.kd", "yaw rate damping (N m/(rad/s))"),
    ("YAW_MAX_NM", "navigation.control.yaw.output_limit", "yaw moment limit (N m)"),
    ("DEPTH_KP", "navigation.control.depth.kp", "depth PI proportional gain (N/m)"),
    ("DEPTH_KI", "navigation.control.depth.ki", "depth PI integral gain (N/(m s))"),
    ("DEPTH_KD", "navigation.control.depth.kd", "depth rate damping (N/(m/s))"),
    ("DEPTH_I_LIM", "navigation.control.depth.integral_limit", "depth integral term limit (N)"),
    ("NET_BUOY_N", "navigation.control.net_buoyancy_n", "net buoyancy feed-forward B - W (N, + floats)"),
    ("SURF_THRUST_N", "navigation.control.surface_vertical_thrust_n", "SURFACE thrust per vertical (N, - is up)"),
    ("WP_RADIUS_M", "navigation.guidance.acceptance_radius_m", "waypoint acceptance radius (m), next mission"),
    ("HOLD_RADIUS_M", "navigation.guidance.hold_radius_m", "final point: heading held inside (m)"),
    ("HOLD_RELEASE_M", "navigation.guidance.hold_release_radius_m", "final point: re-aim beyond (m)"),
    ("WP_SPEED_MPS", "navigation.guidance.speed_limit_mps", "speed limit (m/s) unless commanded; 0 none"),
    ("EKF_HDG_SIG", "navigation.ekf.channels.heading.sigma", "EKF heading noise sigma (rad)"),
    ("EKF_YAWR_SIG", "navigation.ekf.channels.yaw_rate.sigma", "EKF yaw-rate noise sigma (rad/s)"),
    ("EKF_VEL_SIG", "navigation.ekf.channels.surge_velocity.sigma", "EKF DVL surge noise sigma (m/s)"),
    ("EKF_ACC_SIG", "navigation.ekf.channels.surge_accel.sigma", "EKF surge accel noise sigma (m/s^2)"),
    ("EKF_POS_SIG", "navigation.ekf.channels.position.sigma", "EKF position fix sigma floor (m)"),
    ("EKF_Q_PSI", "navigation.ekf.process_noise_diag.0", "EKF Q heading, per period"),
    ("EKF_Q_PSIDOT", "navigation.ekf.process_noise_diag.1", "EKF Q yaw rate, per period"),
    ("EKF_Q_X", "navigation.ekf.process_noise_diag.2", "EKF Q north, per period"),
    ("EKF_Q_Y", "navigation.ekf.process_noise_diag.3", "EKF Q east, per period"),
    ("EKF_Q_U", "navigation.ekf.process_noise_diag.4", "EKF Q surge speed, per period"),
    ("EKF_Q_UDOT", "navigation.ekf.process_noise_diag.5", "EKF Q surge accel, per period"),
    ("DEPTH_SIG_M", "navigation.depth_filter.depth_sigma_m", "depth filter reading sigma (m)"),
    ("DEPTH_ACC_NOISE", "navigation.depth_filter.accel_noise_mps2", "depth filter heave accel noise"),
    ("MAN_MAX_N", "manual.max_thrust_n", "MANUAL thrust per thruster at full stick (N)"),
    ("ESC_TIMEOUT_S", "esc_timeout_s", "ESC dead after no status for (s)"),
)


@dataclass(frozen=True)
class _Entry:
    definition: ParamDef
    path: str  # the field's dotted path
    index: int | None  # element of a tuple field
    apply: Callable[[AutopilotProcessParams], None]  # hands the new config to what depends on the field


def _leaf(model: BaseModel, dotted: str) -> tuple[BaseModel, str]:
    node = model
    parts = dotted.split(".")
    for part in parts[:-1]:
        node = getattr(node, part)
    return node, parts[-1]


def _bounds(model: BaseModel, field: str, is_element: bool) -> tuple[float, float]:
    if is_element:  # tuple elements: the model's validator asks for >= 0 (variances)
        return 0.0, FLT_MAX
    lo, hi = -FLT_MAX, FLT_MAX
    for c in type(model).model_fields[field].metadata:
        if isinstance(c, (annotated_types.Ge, annotated_types.Gt)):
            lo = float(getattr(c, "ge", getattr(c, "gt", lo)))
        elif isinstance(c, (annotated_types.Le, annotated_types.Lt)):
            hi = float(getattr(c, "le", getattr(c, "lt", hi)))
    return lo, hi


class AutopilotParamStore:
    def __init__(
        self,
        process: AutopilotProcess,
        navigator: Navigator,
        retune_estimator: Callable[[NavigationParams], None],
    ) -> None:
        self._process = process
        self._nav = navigator
        self._retune_estimator = retune_estimator
        self._entries: dict[str, _Entry] = {}
        self._appliers = {"esc_timeout_s": self._retune_escs}  # fields the process does not read live
        params = process.params
        for name, path, text in PARAMETERS:
            field_path, index = path, None
            head, _, last = path.rpartition(".")
            if last.isdigit():
                field_path, index = head, int(last)
            model, field = _leaf(params, field_path)
            value = getattr(model, field)
            default = float(value[index] if index is not None else value)
            lo, hi = _bounds(model, field, index is not None)
            apply = self._appliers.get(field_path, self._retune_navigation if path.startswith(_NAV) else _read_live)
            self._entries[name] = _Entry(ParamDef(name, default, lo, hi, text), field_path, index, apply)
        actions = ParamDef("FS_GCS_ACTION", float(_LOSS_ACTIONS.index(params.gcs_loss_action)), 0.0, 1.0,
                           "GCS heartbeat lost while armed: 0 continue, 1 surface")
        self._entries[actions.name] = _Entry(actions, "gcs_loss_action", None, _read_live)  # the adapter reads it

    def definitions(self) -> Sequence[ParamDef]:
        return [e.definition for e in self._entries.values()]

    def get(self, name: str) -> float:
        e = self._entries[name]
        params = self._process.params
        if e.path == "gcs_loss_action":
            return float(_LOSS_ACTIONS.index(params.gcs_loss_action))
        value = getattr(*_leaf(params, e.path))
        return float(value[e.index] if e.index is not None else value)

    def set(self, name: str, value: float) -> Outcome:
        e = self._entries[name]
        params = self._process.params
        if e.path == "gcs_loss_action":
            if value not in (0.0, 1.0):
                return False, "0 (continue) or 1 (surface)"
            new_value: object = _LOSS_ACTIONS[int(value)]
        elif e.index is not None:
            old = list(getattr(*_leaf(params, e.path)))
            old[e.index] = value
            new_value = tuple(old)
        else:
            new_value = value
        try:
            new = with_overrides(params, {e.path: new_value}, source="PARAM_SET")
        except ConfigError as exc:  # a model validator said no (e.g. hold radius beyond its release radius)
            return False, str(exc)
        self._process.params = new
        e.apply(new)
        return True, ""

    def _retune_navigation(self, new: AutopilotProcessParams) -> None:
        self._nav.retune(new.navigation)
        self._retune_estimator(new.navigation)

    def _retune_escs(self, new: AutopilotProcessParams) -> None:
        self._process.escs.timeout_ns = round(new.esc_timeout_s * 1e9)


def _read_live(new: AutopilotProcessParams) -> None:
    """The process reads this field from ``process.params`` at every step: nothing to rebuild."""
