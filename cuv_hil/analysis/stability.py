"""The paper's stability analysis (§4.1-4.2), computed from the vehicle config.

Eq. (30): u̇ = f₁(u) + (C·F)₁, ṙ = f₂(r) + (C·F)₂ with f₁(u) = -(X_u·u + X_u|u|·|u|·u)/(m - X_u̇),
f₂ likewise (erratum 1). Linearised at rest (eq. 31): F = diag(-X_u/(m - X_u̇), -N_r/(I_z - N_ṙ)).
Lyapunov (Q = I): Fᵀ·P + P·F = -Q, solved here by Kronecker products (no scipy):
(I ⊗ Fᵀ + Fᵀ ⊗ I)·vec(P) = -vec(Q). Eq. (33): V̇ = -(u² + r²) - c_u·u³·sgn u - c_r·r³·sgn r with
c = 2·P_ii·(quadratic drag)/(inertia). Eq. (34): A = diag(F_11 - a_u·|u*|, F_22 - a_r·|r*|) with
a = 2·(quadratic drag)/(inertia), the slope of the quadratic drag at u*.
"""

from __future__ import annotations

import numpy as np

from cuv_hil.plant.params import VehicleParams


def linearised_at_rest(params: VehicleParams) -> np.ndarray:
    """F of eq. (31)."""
    h = params.hydrodynamics
    return np.diag([-h.surge.drag_linear_kg_s / h.surge.mass_kg, -h.yaw.drag_linear_nms / h.yaw.inertia_kgm2])


def solve_lyapunov(f: np.ndarray, q: np.ndarray) -> np.ndarray:
    """P with Fᵀ·P + P·F = -Q (continuous Lyapunov equation), by vectorisation."""
    n = f.shape[0]
    eye = np.eye(n)
    # vec(Fᵀ P) = (I ⊗ Fᵀ) vec(P), vec(P F) = (Fᵀ ⊗ I) vec(P)  (column-major vec)
    lhs = np.kron(eye, f.T) + np.kron(f.T, eye)
    vec_p = np.linalg.solve(lhs, -q.reshape(-1, order="F"))
    return vec_p.reshape(n, n, order="F")


def quadratic_slopes(params: VehicleParams) -> tuple[float, float]:
    """a_u, a_r of eq. (34): d/du of X_u|u|·|u|·u/(m - X_u̇) is 2·X_u|u|·|u|/(m - X_u̇)."""
    h = params.hydrodynamics
    return 2.0 * h.surge.drag_quadratic_kg_m / h.surge.mass_kg, 2.0 * h.yaw.drag_quadratic_nms2 / h.yaw.inertia_kgm2


def report(params: VehicleParams) -> dict:
    f = linearised_at_rest(params)
    p = solve_lyapunov(f, np.eye(2))
    h = params.hydrodynamics
    eq33 = (
        2.0 * p[0, 0] * h.surge.drag_quadratic_kg_m / h.surge.mass_kg,
        2.0 * p[1, 1] * h.yaw.drag_quadratic_nms2 / h.yaw.inertia_kgm2,
    )
    a_u, a_r = quadratic_slopes(params)
    residual = f.T @ p + p @ f + np.eye(2)
    return {
        "vehicle": params.name,
        "eq31_F": f.tolist(),
        "eq31_eigenvalues": sorted(np.linalg.eigvals(f).real.tolist()),
        "lyapunov_P": p.tolist(),
        "lyapunov_P_positive_definite": bool(np.linalg.eigvalsh(0.5 * (p + p.T)).min() > 0),
        "lyapunov_residual": float(np.abs(residual).max()),
        "eq33_coefficients": list(eq33),
        # A_ii = F_ii - c_i·|x*_i|: the paper's -0.399 - 2.308·|u*| and -0.410 - 3.816·|r*|
        "eq34_abs_state_coefficients": [a_u, a_r],
        "eq34_always_stable": bool(f[0, 0] < 0 and f[1, 1] < 0 and a_u >= 0 and a_r >= 0),
    }
