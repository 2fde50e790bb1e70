"""The plant's truth snapshot: what the simulated vehicle really does.

Shared by the dynamics (which produce it), the sensors (which measure it), the
bridge (which sends it as HIL_STATE_QUATERNION) and the flight log.
Conventions: NED earth frame, FRD body frame, SNAME symbols, SI units, rad.
"""

from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]
Vec6 = tuple[float, float, float, float, float, float]

# ESC / thruster order, everywhere in the project.
THRUSTER_NAMES: tuple[str, ...] = ("HL", "HR", "VFL", "VFR", "VBL", "VBR")


@dataclass(frozen=True, slots=True)
class Truth:
    t_ns: int
    eta: Vec6  # x_m, y_m, z_m (NED, z down, 0 at the surface), phi_rad, theta_rad, psi_rad
    nu: Vec6  # u, v, w [m/s] and p, q, r [rad/s], body FRD, relative to the earth
    nu_dot: Vec6  # time derivative of nu
    thrust_n: Vec6  # thrust each thruster delivers now (after its lag), THRUSTER_NAMES order
    current_ned_mps: Vec3  # water velocity in NED at the vehicle

    @property
    def depth_m(self) -> float:
        return self.eta[2]
