"""The same-run reference of ``bench plant``: one step of Fossen's REMUS 100 model, as his simulator computes it.

Issue #2 gives our plant's targets next to "Fossen's Python Vehicle Simulator takes about
85 us per step for its REMUS 100 model on this class of machine". The machine's speed
swings between sessions, so the benchmark times that step itself, in the same run, and
reports our figures also as a ratio to it (targets 10/85 and 30/85).

Source of the model and of the way it is computed: T. I. Fossen (author), Python Vehicle
Simulator, https://github.com/cybergalactic/PythonVehicleSimulator, under the MIT licence
(its LICENSE file, whose copyright line reads "Copyright (c) 2018 The Python Packaging
Authority", kept from the packaging template; its notice is repeated at the end here),
``src/python_vehicle_simulator/vehicles/remus100.py`` (``remus100.__init__`` and
``remus100.dynamics``, at commit 7e1db8ed) and ``lib/gnc.py`` (``Smtrx``, ``Hmtrx``, ``m2c``,
``Hoerner``, ``crossFlowDrag``, ``forceLiftDrag``, ``gvect``, ``Rzyx``, ``Tzyx``,
``attitudeEuler``); references there: Fossen (2021), Handbook of Marine Craft Hydrodynamics
and Motion Control, 2nd ed., Wiley, and Allen, Vorus and Prestero (2000), OCEANS 2000.

This is a re-implementation for timing, written here: the same equations, the same
constants and, because the cost is what is measured, the same work per step in the same
form (small numpy arrays and matrix products, the 21-strip cross-flow loop, the Hoerner
table interpolated on every call, the lift/drag coefficients recomputed on every call,
forward Euler). Nothing of it is used outside the benchmark. His main loop steps a vehicle
with ``dynamics`` followed by ``attitudeEuler``; :meth:`Remus100.step` is that pair.

The MIT licence notice of the Python Vehicle Simulator:

    Permission is hereby granted, free of charge, to any person obtaining a copy of this
    software and associated documentation files (the "Software"), to deal in the Software
    without restriction, including without limitation the rights to use, copy, modify,
    merge, publish, distribute, sublicense, and/or sell copies of the Software, and to
    permit persons to whom the Software is furnished to do so, subject to the following
    conditions: The above copyright notice and this permission notice shall be included in
    all copies or substantial portions of the Software. THE SOFTWARE IS PROVIDED "AS IS",
    WITHOUT WARRANTY OF ANY KIND, EXPRESS OR IMPLIED, INCLUDING BUT NOT LIMITED TO THE
    WARRANTIES OF MERCHANTABILITY, FITNESS FOR A PARTICULAR PURPOSE AND NONINFRINGEMENT. IN
    NO EVENT SHALL THE AUTHORS OR COPYRIGHT HOLDERS BE LIABLE FOR ANY CLAIM, DAMAGES OR OTHER
    LIABILITY, WHETHER IN AN ACTION OF CONTRACT, TORT OR OTHERWISE, ARISING FROM, OUT OF OR
    IN CONNECTION WITH THE SOFTWARE OR THE USE OR OTHER DEALINGS IN THE SOFTWARE.
"""

from __future__ import annotations

import math

import numpy as np

_RHO = 1026.0  # kg/m^3, sea water (as in remus100.py and gnc.py)
_G = 9.81  # m/s^2
_D2R = math.pi / 180.0

# Hoerner's 2-D cross-flow drag coefficient against B/(2T) (gnc.Hoerner's table)
_HOERNER_B_2T = (0.0109, 0.1766, 0.3530, 0.4519, 0.4728, 0.4929, 0.4933, 0.5585, 0.6464, 0.8336,
                 0.9880, 1.3081, 1.6392, 1.8600, 2.3129, 2.6000, 3.0088, 3.4508, 3.7379, 4.0031)
_HOERNER_CD = (1.9661, 1.9657, 1.8976, 1.7872, 1.5837, 1.2786, 1.2108, 1.0836, 0.9986, 0.8796,
               0.8284, 0.7599, 0.6914, 0.6571, 0.6307, 0.5962, 0.5868, 0.5859, 0.5599, 0.5593)


def _skew(a) -> np.ndarray:
    """S(a) with S(a)·b = a × b."""
    return np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])


def _transform(r) -> np.ndarray:
    """H(r) = [I S(r)^T; 0 I]: moves a mass matrix from the CG to the CO."""
    h = np.identity(6, float)
    h[0:3, 3:6] = _skew(r).T
    return h


def _coriolis(m: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(ν) from the mass matrix, 6-DOF form of Fossen (2021), ch. 3."""
    m = 0.5 * (m + m.T)
    m11, m12, m21, m22 = m[0:3, 0:3], m[0:3, 3:6], m[0:3, 3:6].T, m[3:6, 3:6]
    nu1, nu2 = nu[0:3], nu[3:6]
    p1 = np.matmul(m11, nu1) + np.matmul(m12, nu2)
    p2 = np.matmul(m21, nu1) + np.matmul(m22, nu2)
    c = np.zeros((6, 6))
    c[0:3, 3:6] = -_skew(p1)
    c[3:6, 0:3] = -_skew(p1)
    c[3:6, 3:6] = -_skew(p2)
    return c


def _hoerner(beam_m: float, draft_m: float) -> float:
    return np.interp(beam_m / (2 * draft_m), np.array(_HOERNER_B_2T), np.array(_HOERNER_CD))


def _cross_flow_drag(length_m: float, beam_m: float, draft_m: float, nu_r: np.ndarray) -> np.ndarray:
    """Sway force and yaw moment of the cross flow, strip theory over 21 strips."""
    strips = 20
    dx = length_m / 20
    cd_2d = _hoerner(beam_m, draft_m)
    yh = nh = 0
    x_l = -length_m / 2
    for _ in range(strips + 1):
        v_r, r = nu_r[1], nu_r[5]
        u_cf = abs(v_r + x_l * r) * (v_r + x_l * r)
        yh = yh - 0.5 * _RHO * draft_m * cd_2d * u_cf * dx
        nh = nh - 0.5 * _RHO * draft_m * cd_2d * x_l * u_cf * dx
        x_l += dx
    return np.array([0, yh, 0, 0, 0, nh], float)


def _lift_drag(span_m: float, area_m2: float, cd_0: float, alpha: float, u_r: float) -> np.ndarray:
    """Lift and drag of the hull as a wing at angle of attack ``alpha`` (Beard and McLain 2012), body axes."""

    def coefficients(b, s, cd0, a, sigma):
        e = 0.7  # Oswald efficiency
        ar = b**2 / s
        cl_alpha = math.pi * ar / (1 + math.sqrt(1 + (ar / 2) ** 2))
        cl = cl_alpha * a
        cd = cd0 + cl**2 / (math.pi * e * ar)
        cl = (1 - sigma) * cl + sigma * 2 * np.sign(a) * math.sin(a) ** 2 * math.cos(a)
        return cl, cd

    cl, cd = coefficients(span_m, area_m2, cd_0, alpha, 0)
    f_drag = 1 / 2 * _RHO * u_r**2 * area_m2 * cd
    f_lift = 1 / 2 * _RHO * u_r**2 * area_m2 * cl
    return np.array([math.cos(alpha) * (-f_drag) - math.sin(alpha) * (-f_lift), 0,
                     math.sin(alpha) * (-f_drag) + math.cos(alpha) * (-f_lift), 0, 0, 0])


def _restoring(weight_n, buoyancy_n, theta, phi, r_bg, r_bb) -> np.ndarray:
    sth, cth, sphi, cphi = math.sin(theta), math.cos(theta), math.sin(phi), math.cos(phi)
    return np.array([
        (weight_n - buoyancy_n) * sth,
        -(weight_n - buoyancy_n) * cth * sphi,
        -(weight_n - buoyancy_n) * cth * cphi,
        -(r_bg[1] * weight_n - r_bb[1] * buoyancy_n) * cth * cphi + (r_bg[2] * weight_n - r_bb[2] * buoyancy_n) * cth * sphi,
        (r_bg[2] * weight_n - r_bb[2] * buoyancy_n) * sth + (r_bg[0] * weight_n - r_bb[0] * buoyancy_n) * cth * cphi,
        -(r_bg[0] * weight_n - r_bb[0] * buoyancy_n) * cth * sphi - (r_bg[1] * weight_n - r_bb[1] * buoyancy_n) * sth,
    ])


def _rotation(phi, theta, psi) -> np.ndarray:
    cphi, sphi, cth, sth, cpsi, spsi = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    return np.array([
        [cpsi * cth, -spsi * cphi + cpsi * sth * sphi, spsi * sphi + cpsi * cphi * sth],
        [spsi * cth, cpsi * cphi + sphi * sth * spsi, -cpsi * sphi + sth * spsi * cphi],
        [-sth, cth * sphi, cth * cphi]])


def _euler_rates(phi, theta) -> np.ndarray:
    cphi, sphi, cth, sth = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta)
    return np.array([[1, sphi * sth / cth, cphi * sth / cth], [0, cphi, -sphi], [0, sphi / cth, cphi / cth]])


def attitude_euler(eta: np.ndarray, nu: np.ndarray, dt_s: float) -> np.ndarray:
    """η[k+1] by forward Euler through J(η) (in place, as gnc.attitudeEuler does)."""
    p_dot = np.matmul(_rotation(eta[3], eta[4], eta[5]), nu[0:3])
    v_dot = np.matmul(_euler_rates(eta[3], eta[4]), nu[3:6])
    eta[0:3] = eta[0:3] + dt_s * p_dot
    eta[3:6] = eta[3:6] + dt_s * v_dot
    return eta


class Remus100:
    """The REMUS 100 AUV (L 1.6 m, diameter 0.19 m): constants as in remus100.__init__."""

    def __init__(self, current_mps: float = 0.0, current_dir_deg: float = 0.0) -> None:
        self.v_c = current_mps
        self.beta_c = current_dir_deg * _D2R
        self.length_m, self.diam_m = 1.6, 0.19
        self.delta_max_r = self.delta_max_s = 15 * _D2R
        self.n_max_rpm = 1525
        self.t_delta_s, self.t_n_s = 0.1, 1.0
        self.area_m2 = 0.7 * self.length_m * self.diam_m
        a, b = self.length_m / 2, self.diam_m / 2
        self.r_bg = np.array([0, 0, 0.02], float)
        self.r_bb = np.array([0, 0, 0], float)
        self.cd_0 = 0.42 * math.pi * b**2 / self.area_m2  # Cd 0.42, Allen et al. (2000)
        m = 4 / 3 * math.pi * _RHO * a * b**2  # spheroid
        ix, iy = (2 / 5) * m * b**2, (1 / 5) * m * (a**2 + b**2)
        h_rg = _transform(self.r_bg)
        self.m_rb = h_rg.T @ np.diag([m, m, m, ix, iy, iy]) @ h_rg
        self.weight_n = self.buoyancy_n = m * _G
        e = math.sqrt(1 - (b / a) ** 2)  # Lamb's k-factors
        alpha_0 = (2 * (1 - e**2) / pow(e, 3)) * (0.5 * math.log((1 + e) / (1 - e)) - e)
        beta_0 = 1 / (e**2) - (1 - e**2) / (2 * pow(e, 3)) * math.log((1 + e) / (1 - e))
        k1, k2 = alpha_0 / (2 - alpha_0), beta_0 / (2 - beta_0)
        k_prime = pow(e, 4) * (beta_0 - alpha_0) / ((2 - e**2) * (2 * e**2 - (2 - e**2) * (beta_0 - alpha_0)))
        self.m_a = np.diag([m * k1, m * k2, m * k2, 0.3 * ix, k_prime * iy, k_prime * iy])
        self.m = self.m_rb + self.m_a
        self.m_inv = np.linalg.inv(self.m)
        self.w_roll = math.sqrt(self.weight_n * (self.r_bg[2] - self.r_bb[2]) / self.m[3][3])
        self.w_pitch = math.sqrt(self.weight_n * (self.r_bg[2] - self.r_bb[2]) / self.m[4][4])
        fin_m2 = 0.00665
        self.cl_delta_r, self.a_r, self.x_r = 0.5, 2 * fin_m2, -a
        self.cl_delta_s, self.a_s, self.x_s = 0.7, 2 * fin_m2, -a
        self.t_surge = self.t_sway = self.t_heave = 20
        self.zeta_roll, self.zeta_pitch = 0.3, 0.8
        self.t_yaw = 1

    def dynamics(self, eta: np.ndarray, nu: np.ndarray, u_actual: np.ndarray, u_control: np.ndarray,
                 dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """ν[k+1] and the actuators [k+1] (rudder, stern plane [rad], propeller [rpm]) by forward Euler."""
        u_c = self.v_c * math.cos(self.beta_c - eta[5])
        v_c = self.v_c * math.sin(self.beta_c - eta[5])
        nu_c = np.array([u_c, v_c, 0, 0, 0, 0], float)
        dnu_c = np.array([nu[5] * v_c, -nu[5] * u_c, 0, 0, 0, 0], float)
        nu_r = nu - nu_c
        alpha = math.atan2(nu_r[2], nu_r[0])
        speed = math.sqrt(nu[0] ** 2 + nu[1] ** 2 + nu[2] ** 2)
        speed_r = math.sqrt(nu_r[0] ** 2 + nu_r[1] ** 2 + nu_r[2] ** 2)

        delta_r_c, delta_s_c, n_c = u_control[0], u_control[1], u_control[2]
        delta_r, delta_s, n = u_actual[0], u_actual[1], u_actual[2]
        if abs(delta_r) >= self.delta_max_r:
            delta_r = np.sign(delta_r) * self.delta_max_r
        if abs(delta_s) >= self.delta_max_s:
            delta_s = np.sign(delta_s) * self.delta_max_s
        if abs(n) >= self.n_max_rpm:
            n = np.sign(n) * self.n_max_rpm

        # propeller: KT, KQ linear in the advance number (Wageningen B3-0.718 fits, Allen et al. 2000)
        d_prop, t_prop = 0.14, 0.1
        n_rps = n / 60
        va = 0.944 * speed
        ja_max = 0.6632
        kt_0, kq_0, kt_max, kq_max = 0.4566, 0.0700, 0.1798, 0.0312
        if n_rps > 0:
            x_prop = _RHO * pow(d_prop, 4) * (kt_0 * abs(n_rps) * n_rps + (kt_max - kt_0) / ja_max * (va / d_prop) * abs(n_rps))
            k_prop = _RHO * pow(d_prop, 5) * (kq_0 * abs(n_rps) * n_rps + (kq_max - kq_0) / ja_max * (va / d_prop) * abs(n_rps))
        else:
            x_prop = _RHO * pow(d_prop, 4) * kt_0 * abs(n_rps) * n_rps
            k_prop = _RHO * pow(d_prop, 5) * kq_0 * abs(n_rps) * n_rps

        c_rb = _coriolis(self.m_rb, nu_r)
        c_a = _coriolis(self.m_a, nu_r)
        # the pitch and yaw Munk terms are left out (no quadratic rotational damping to hold them)
        c_a[4][0] = 0
        c_a[0][4] = 0
        c_a[4][2] = 0
        c_a[2][4] = 0
        c_a[5][0] = 0
        c_a[0][5] = 0
        c_a[5][1] = 0
        c_a[1][5] = 0
        c = c_rb + c_a

        d = np.diag([
            self.m[0][0] / self.t_surge,
            self.m[1][1] / self.t_sway,
            self.m[2][2] / self.t_heave,
            self.m[3][3] * 2 * self.zeta_roll * self.w_roll,
            self.m[4][4] * 2 * self.zeta_pitch * self.w_pitch,
            self.m[5][5] / self.t_yaw,
        ])
        d[0][0] = d[0][0] * math.exp(-3 * speed_r)  # linear damping fades where drag and lift dominate
        d[1][1] = d[1][1] * math.exp(-3 * speed_r)

        tau_liftdrag = _lift_drag(self.diam_m, self.area_m2, self.cd_0, alpha, speed_r)
        tau_crossflow = _cross_flow_drag(self.length_m, self.diam_m, self.diam_m, nu_r)
        g = _restoring(self.weight_n, self.buoyancy_n, eta[4], eta[3], self.r_bg, self.r_bb)

        u_rh = math.sqrt(nu_r[0] ** 2 + nu_r[1] ** 2)
        u_rv = math.sqrt(nu_r[0] ** 2 + nu_r[2] ** 2)
        x_r = -0.5 * _RHO * u_rh**2 * self.a_r * self.cl_delta_r * delta_r**2
        x_s = -0.5 * _RHO * u_rv**2 * self.a_s * self.cl_delta_s * delta_s**2
        y_r = -0.5 * _RHO * u_rh**2 * self.a_r * self.cl_delta_r * delta_r
        z_s = -0.5 * _RHO * u_rv**2 * self.a_s * self.cl_delta_s * delta_s
        tau = np.array([(1 - t_prop) * x_prop + x_r + x_s, y_r, z_s, k_prop / 10, -1 * self.x_s * z_s, self.x_r * y_r],
                       float)

        tau_sum = tau + tau_liftdrag + tau_crossflow - np.matmul(c + d, nu_r) - g
        nu_dot = dnu_c + np.matmul(self.m_inv, tau_sum)
        delta_r_dot = (delta_r_c - delta_r) / self.t_delta_s
        delta_s_dot = (delta_s_c - delta_s) / self.t_delta_s
        n_dot = (n_c - n) / self.t_n_s
        nu += dt_s * nu_dot
        delta_r += dt_s * delta_r_dot
        delta_s += dt_s * delta_s_dot
        n += dt_s * n_dot
        return nu, np.array([delta_r, delta_s, n], float)

    def step(self, eta: np.ndarray, nu: np.ndarray, u_actual: np.ndarray, u_control: np.ndarray,
             dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """One step of the simulator's main loop: ``dynamics``, then ``attitude_euler``."""
        nu, u_actual = self.dynamics(eta, nu, u_actual, u_control, dt_s)
        return attitude_euler(eta, nu, dt_s), nu, u_actual
