"""Parameters of the autopilot's navigation stack: estimation, guidance, control, allocation.

The autopilot keeps its OWN copy of what it knows about the vehicle (thruster fit, lever
arms, net buoyancy): a real autopilot does not read the simulator's config, and
``cuv_hil.autopilot`` never imports ``cuv_hil.plant``. Numbers live in
``configs/autopilot/*.yaml`` with unit and source.
"""

from __future__ import annotations

from pydantic import Field, field_validator

from cuv_hil.config import Model

Six = tuple[float, float, float, float, float, float]


# --------------------------------------------------------------------------- estimation


class ChannelParams(Model):
    """One measurement channel of the EKF: its noise (a diagonal entry of R) and its gate."""

    sigma: float = Field(gt=0)  # in the channel's unit (rad, rad/s, m/s, m/s^2, m)
    gate_chi2: float = Field(gt=0)  # reject when the squared Mahalanobis distance of the innovation exceeds this
    reset_after_rejections: int = Field(ge=1)  # this many rejections in a row re-initialise the channel's states


class EkfChannels(Model):
    heading: ChannelParams
    yaw_rate: ChannelParams
    surge_velocity: ChannelParams
    surge_accel: ChannelParams
    position: ChannelParams  # sigma is a floor: a fix's own sigma_m is used when larger


class EkfHealthParams(Model):
    max_sigma: Six  # per state, in the state's unit; any exceeded -> unhealthy
    max_trace: float = Field(gt=0)  # trace of P -> unhealthy beyond this
    imu_timeout_s: float = Field(gt=0)  # no IMU sample for this long -> unhealthy (only when a time is given)


class EkfParams(Model):
    """The filter of §3: state x = [ψ, ψ̇, x, y, u, u̇] (eq. 25), measurements of eq. (26)."""

    initial_state: Six  # x̂₀
    initial_covariance_diag: Six  # P₀ (diagonal)
    process_noise_diag: Six  # Q of eq. (28), per prediction step of length process_noise_period_s
    process_noise_period_s: float = Field(gt=0)  # the Δt the Q above belongs to; Q scales with dt / this
    channels: EkfChannels
    health: EkfHealthParams

    @field_validator("initial_covariance_diag", "process_noise_diag")
    @classmethod
    def _non_negative(cls, value: Six) -> Six:
        if any(v < 0 for v in value):
            raise ValueError("every entry must be >= 0")
        return value


class DepthFilterParams(Model):
    """The heave channel: a two-state filter [depth, depth rate] apart from the EKF."""

    depth_sigma_m: float = Field(gt=0)  # R of a depth reading
    accel_noise_mps2: float = Field(gt=0)  # white-acceleration process noise (continuous, per sqrt(s))
    initial_rate_sigma_mps: float = Field(gt=0)
    gate_chi2: float = Field(gt=0)
    reset_after_rejections: int = Field(ge=1)
    timeout_s: float = Field(gt=0)  # no depth reading for this long -> no depth estimate


# --------------------------------------------------------------------------- guidance


class EllipseParams(Model):
    """Fig. 5: an ellipse followed several times, the vehicle starting at its centre."""

    centre_north_m: float
    centre_east_m: float
    semi_axis_north_m: float = Field(gt=0)
    semi_axis_east_m: float = Field(gt=0)
    period_s: float = Field(gt=0)  # one lap
    laps: int = Field(ge=1)


class GuidanceParams(Model):
    acceptance_radius_m: float = Field(gt=0)  # a waypoint counts as reached inside this distance
    hold_radius_m: float = Field(gt=0)  # at the last point: inside this, the heading is held, not re-aimed
    hold_release_radius_m: float = Field(gt=0)  # ... until the vehicle drifts beyond this (hysteresis)
    speed_limit_mps: float = Field(0.0, ge=0)  # |u| cap in POSITION_HOLD and AUTO when none is commanded; 0: none
    ellipse: EllipseParams


# --------------------------------------------------------------------------- control


class PidGains(Model):
    kp: float = Field(ge=0)
    ki: float = Field(ge=0)
    kd: float = Field(ge=0)  # on the measured rate (no derivative kick on a setpoint change)
    integral_limit: float = Field(ge=0)  # |ki * integral| never exceeds this (in the output's unit)
    output_limit: float = Field(gt=0)


class SpeedLimitParams(Model):
    """The cap on |X| that holds |u| under a commanded limit: the drag at the limit plus a P term on u."""

    kp_n_per_mps: float = Field(ge=0)  # N per m/s of limit - u
    drag_linear_kg_s: float = Field(ge=0)  # the autopilot's copy of X_u (Table 2)
    drag_quadratic_kg_m: float = Field(ge=0)  # and of X_u|u|


class ControlParams(Model):
    surge: PidGains  # error in m (along the heading), output N
    yaw: PidGains  # error in rad, output N·m
    depth: PidGains  # error in m (positive: too shallow), output N (heave, positive down)
    speed_limit: SpeedLimitParams  # how a commanded speed limit caps the surge force
    net_buoyancy_n: float  # B - W, feed-forward on the heave force; positive = the vehicle floats up
    surface_vertical_thrust_n: float  # per vertical thruster in SURFACE, negative = pushing up; 0 = off


# --------------------------------------------------------------------------- allocation


class ThrusterFitParams(Model):
    """The autopilot's copy of §2.8's fit τ = sign(D)·max(0, slope·|D| − offset)."""

    slope_n_per_pct: float = Field(gt=0)
    offset_n: float = Field(ge=0)
    max_duty_pct: float = Field(gt=0, le=100)
    min_thrust_n: float = Field(ge=0)  # |demand| below this -> duty 0 (no chatter across the dead band)


class PwmMapParams(Model):
    neutral_us: float = Field(gt=0)
    full_scale_us: float = Field(gt=0)  # µs from neutral at ±100 % duty
    reversed: tuple[bool, bool, bool, bool, bool, bool]  # per thruster (HL, HR, VFL, VFR, VBL, VBR)


class AllocationParams(Model):
    lever_left_m: float = Field(gt=0)  # l_L of eq. (29)
    lever_right_m: float = Field(gt=0)  # l_R of eq. (29)
    fit: ThrusterFitParams
    pwm: PwmMapParams


class NavigationParams(Model):
    ekf: EkfParams
    depth_filter: DepthFilterParams
    guidance: GuidanceParams
    control: ControlParams
    allocation: AllocationParams
