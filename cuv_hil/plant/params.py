"""Parameters of the plant's physics: vehicle, thrusters, integrator and environment.

Sign convention for hydrodynamic coefficients: Table 2 gives drag coefficients and the
inertia sums (m - X_u̇, I_z - N_ṙ) as positive magnitudes, and so does every field
here: the surge drag force is -(drag_linear·u_r + drag_quadratic·|u_r|·u_r). The
off-diagonal coupling terms of the 6-DOF model are entries of the matrices M_A and
D_lin of eq. (5)/(13) as they act (the damping force is -D_lin·ν_r), so their sign is
physical; the loader refuses couplings that would make M or D_lin indefinite
(a vehicle that creates energy).

The shipped configs live at the repository root in ``configs/``; they are found
relative to this package (``cuv_hil.paths.CONFIG_DIR``), so an editable install or a
checkout finds them without any environment variable.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from pydantic import Field, model_validator

from cuv_hil.config import Model, load
from cuv_hil.paths import CONFIG_DIR, DEFAULT_VEHICLE  # noqa: F401  (this module's names too)
from cuv_hil.plant.state import THRUSTER_NAMES

DEFAULT_ENVIRONMENT = CONFIG_DIR / "environment" / "still_water.yaml"

Vec3 = tuple[float, float, float]


class TranslationDof(Model):
    """One translational DOF of the diagonal model, eq. (18)-(19)."""

    mass_kg: float = Field(gt=0)  # m - X_u̇ (rigid body plus added mass)
    drag_linear_kg_s: float = Field(ge=0)  # X_u
    drag_quadratic_kg_m: float = Field(ge=0)  # X_u|u|


class RotationDof(Model):
    """One rotational DOF of the diagonal model, eq. (18)-(19)."""

    inertia_kgm2: float = Field(gt=0)  # I - N_ṙ (rigid body plus added inertia)
    drag_linear_nms: float = Field(ge=0)  # N_r [N·m·s/rad]
    drag_quadratic_nms2: float = Field(ge=0)  # N_r|r| [N·m·s²/rad²]


class Hydrodynamics(Model):
    """The diagonals of M and D, eq. (18)-(19)."""

    surge: TranslationDof
    sway: TranslationDof
    heave: TranslationDof
    roll: RotationDof
    pitch: RotationDof
    yaw: RotationDof


class RigidBody(Model):
    """Rigid-body mass, inertia and buoyancy (eq. 3-4, 16-17); CG at the body origin (§2.3)."""

    mass_kg: float = Field(gt=0)
    inertia_kgm2: Vec3 = Field()  # I_xx, I_yy, I_zz about the CG
    ixz_kgm2: float = 0.0  # product of inertia kept by eq. (4)
    net_buoyancy_n: float  # B - W; > 0 floats up
    centre_of_buoyancy_m: Vec3  # (x_B, y_B, z_B) in body FRD; z_B < 0 is above the CG (upright stability)

    @model_validator(mode="after")
    def _inertias_positive(self) -> RigidBody:
        if min(self.inertia_kgm2) <= 0:
            raise ValueError(f"inertia_kgm2 = {self.inertia_kgm2}: every moment of inertia must be > 0")
        return self


class AddedMassCoupling(Model):
    """Off-diagonal added-mass derivatives of eq. (7), SNAME signs (M_A = -[...])."""

    x_wdot_kg: float = 0.0
    x_qdot_kgm: float = 0.0
    y_pdot_kgm: float = 0.0
    y_rdot_kgm: float = 0.0
    z_qdot_kgm: float = 0.0
    k_rdot_kgm2: float = 0.0


class DragCoupling(Model):
    """Off-diagonal entries of D_lin (eq. 13) as they act: force_i = -sum_j D_ij·ν_r,j."""

    x_w_kg_s: float = 0.0
    x_q_kgm_s: float = 0.0
    y_p_kgm_s: float = 0.0
    y_r_kgm_s: float = 0.0
    z_u_kg_s: float = 0.0
    z_q_kgm_s: float = 0.0
    k_v_kgm_s: float = 0.0
    k_r_kgm2_s: float = 0.0
    m_u_kgm_s: float = 0.0
    m_w_kgm_s: float = 0.0
    n_v_kgm_s: float = 0.0
    n_p_kgm2_s: float = 0.0


class SixDofOptions(Model):
    """What the general model of §2.2-2.7 adds to the diagonal one."""

    coriolis: bool = True  # C_RB(ν)ν + C_A(ν_r)ν_r, eq. (8)-(11)
    off_diagonal: bool = True  # the couplings below and I_xz
    added_mass: AddedMassCoupling = AddedMassCoupling()
    drag: DragCoupling = DragCoupling()


class ThrusterFit(Model):
    """Duty cycle -> thrust, §2.8: τ = sign(D)·max(0, slope·|D| - offset), |D| <= max_duty."""

    slope_n_per_pct: float = Field(gt=0)
    offset_n: float = Field(ge=0)
    max_duty_pct: float = Field(gt=0, le=100)


class ThrusterMount(Model):
    """Where a thruster sits and which way positive thrust pushes the vehicle (body FRD)."""

    name: str
    position_m: Vec3
    direction: Vec3

    @model_validator(mode="after")
    def _unit_direction(self) -> ThrusterMount:
        norm = math.sqrt(sum(c * c for c in self.direction))
        if abs(norm - 1.0) > 1e-6:
            raise ValueError(f"{self.name}: direction = {self.direction}: must be a unit vector (norm {norm:.6g})")
        return self


class ThrusterParams(Model):
    fit: ThrusterFit
    time_constant_s: float = Field(ge=0)  # first-order thrust lag; 0 = none
    layout: tuple[ThrusterMount, ...]

    @model_validator(mode="after")
    def _layout_in_esc_order(self) -> ThrusterParams:
        names = tuple(m.name for m in self.layout)
        if names != THRUSTER_NAMES:
            raise ValueError(f"layout names = {list(names)}: must be {list(THRUSTER_NAMES)} in this order (ESC order)")
        return self


class IntegratorParams(Model):
    dt_s: float = Field(default=0.001, gt=0, le=0.1)  # fixed RK4 step


class VehicleParams(Model):
    name: str
    gravity_mps2: float = Field(gt=0)
    rigid_body: RigidBody
    hydrodynamics: Hydrodynamics
    sixdof: SixDofOptions = SixDofOptions()
    thrusters: ThrusterParams
    integrator: IntegratorParams = IntegratorParams()

    @model_validator(mode="after")
    def _physical(self) -> VehicleParams:
        h, rb = self.hydrodynamics, self.rigid_body
        for dof in ("surge", "sway", "heave"):
            total = getattr(h, dof).mass_kg
            if total < rb.mass_kg:
                raise ValueError(
                    f"hydrodynamics.{dof}.mass_kg = {total:g} < rigid_body.mass_kg = {rb.mass_kg:g}: added mass cannot be negative"
                )
        for dof, rigid in zip(("roll", "pitch", "yaw"), rb.inertia_kgm2):
            total = getattr(h, dof).inertia_kgm2
            if total < rigid:
                raise ValueError(
                    f"hydrodynamics.{dof}.inertia_kgm2 = {total:g} < rigid-body inertia {rigid:g}: added inertia cannot be negative"
                )
        if np.linalg.eigvalsh(mass_matrix(self)).min() <= 0:
            raise ValueError("sixdof.added_mass / rigid_body.ixz_kgm2: the mass matrix M must be positive definite")
        d = linear_drag_matrix(self)
        if np.linalg.eigvalsh(0.5 * (d + d.T)).min() < 0:
            raise ValueError("sixdof.drag: D_lin + D_lin^T must be positive semi-definite (drag cannot create energy)")
        return self


class CurrentParams(Model):
    """Ocean current in NED: a constant plus first-order Gauss-Markov variation per axis."""

    mean_ned_mps: Vec3 = (0.0, 0.0, 0.0)
    sigma_ned_mps: Vec3 = (0.0, 0.0, 0.0)  # stationary standard deviation of the variation
    time_constant_s: float = Field(default=60.0, gt=0)

    @model_validator(mode="after")
    def _sigma_non_negative(self) -> CurrentParams:
        if min(self.sigma_ned_mps) < 0:
            raise ValueError(f"sigma_ned_mps = {self.sigma_ned_mps}: every standard deviation must be >= 0")
        return self


class EnvironmentParams(Model):
    current: CurrentParams = CurrentParams()


# --------------------------------------------------------------------------- matrices


def _coupling(params: VehicleParams) -> tuple[AddedMassCoupling, DragCoupling, float]:
    s = params.sixdof
    if not s.off_diagonal:
        return AddedMassCoupling(), DragCoupling(), 0.0
    return s.added_mass, s.drag, params.rigid_body.ixz_kgm2


def rigid_body_mass_matrix(params: VehicleParams) -> np.ndarray:
    """M_RB of eq. (4) (CG at the origin, x-z symmetry)."""
    rb = params.rigid_body
    _, _, ixz = _coupling(params)
    m = rb.mass_kg
    ixx, iyy, izz = rb.inertia_kgm2
    out = np.diag([m, m, m, ixx, iyy, izz])
    out[3, 5] = out[5, 3] = -ixz
    return out


def mass_matrix(params: VehicleParams) -> np.ndarray:
    """M = M_RB + M_A, eq. (2), (4), (7): diagonal from the totals, couplings from ``sixdof``."""
    h = params.hydrodynamics
    am, _, ixz = _coupling(params)
    out = np.diag(
        [h.surge.mass_kg, h.sway.mass_kg, h.heave.mass_kg, h.roll.inertia_kgm2, h.pitch.inertia_kgm2, h.yaw.inertia_kgm2]
    )
    out[3, 5] = out[5, 3] = -ixz
    for (i, j), value in {
        (0, 2): am.x_wdot_kg,
        (0, 4): am.x_qdot_kgm,
        (1, 3): am.y_pdot_kgm,
        (1, 5): am.y_rdot_kgm,
        (2, 4): am.z_qdot_kgm,
        (3, 5): am.k_rdot_kgm2,
    }.items():
        out[i, j] -= value  # M_A = -[derivatives], eq. (7)
        out[j, i] -= value
    return out


def linear_drag_matrix(params: VehicleParams) -> np.ndarray:
    """D_lin as it acts (force = -D_lin·ν_r): Table 2 diagonal plus the ``sixdof.drag`` couplings."""
    h = params.hydrodynamics
    _, dc, _ = _coupling(params)
    out = np.diag(
        [
            h.surge.drag_linear_kg_s,
            h.sway.drag_linear_kg_s,
            h.heave.drag_linear_kg_s,
            h.roll.drag_linear_nms,
            h.pitch.drag_linear_nms,
            h.yaw.drag_linear_nms,
        ]
    )
    for (i, j), value in {
        (0, 2): dc.x_w_kg_s,
        (0, 4): dc.x_q_kgm_s,
        (1, 3): dc.y_p_kgm_s,
        (1, 5): dc.y_r_kgm_s,
        (2, 0): dc.z_u_kg_s,
        (2, 4): dc.z_q_kgm_s,
        (3, 1): dc.k_v_kgm_s,
        (3, 5): dc.k_r_kgm2_s,
        (4, 0): dc.m_u_kgm_s,
        (4, 2): dc.m_w_kgm_s,
        (5, 1): dc.n_v_kgm_s,
        (5, 3): dc.n_p_kgm2_s,
    }.items():
        out[i, j] = value
    return out


def quadratic_drag(params: VehicleParams) -> tuple[float, ...]:
    """The diagonal of the quadratic drag of eq. (15)/(19), in DOF order."""
    h = params.hydrodynamics
    return (
        h.surge.drag_quadratic_kg_m,
        h.sway.drag_quadratic_kg_m,
        h.heave.drag_quadratic_kg_m,
        h.roll.drag_quadratic_nms2,
        h.pitch.drag_quadratic_nms2,
        h.yaw.drag_quadratic_nms2,
    )


# --------------------------------------------------------------------------- loading


def load_vehicle(path: str | Path = DEFAULT_VEHICLE) -> VehicleParams:
    return load(path, VehicleParams)


def load_environment(path: str | Path = DEFAULT_ENVIRONMENT) -> EnvironmentParams:
    return load(path, EnvironmentParams)
