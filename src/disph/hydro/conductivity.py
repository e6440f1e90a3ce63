"""Artificial conductivity (paper Eq. 8–9; theory.md §5), a hook any scheme can switch on.

(du_i/dt)_AC = sum_j m_j [prefactor alpha_i alpha_j / (alpha_i + alpha_j)] v_sig,u / rho_ij
               (u_i - u_j) r_hat . grad_bar W_ij,   v_sig,u = sqrt(|P_i - P_j| / rho_ij),
with alpha_i = H_i |grad u|_i / (3 |u_i|) clipped to [1e-5, alpha_max].
The coefficient is symmetric in i, j, so the term is antisymmetric and conserves energy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

ALPHA_FLOOR = 1.0e-5


@dataclass(frozen=True)
class ConductivityParams:
    """``enabled``: switch AC on; ``alpha_max``: the paper's alpha_AC,max (0.01 ... 5);
    ``prefactor``: the literal 4 of Eq. 8 (theory.md §5)."""

    enabled: bool = False
    alpha_max: float = 1.0
    prefactor: float = 4.0

    def __post_init__(self):
        if not (np.isfinite(self.alpha_max) and self.alpha_max > 0):
            raise ValueError(f"conductivity alpha_max must be finite and > 0, got {self.alpha_max!r}")
        if not (np.isfinite(self.prefactor) and self.prefactor > 0):
            raise ValueError(f"conductivity prefactor must be finite and > 0, got {self.prefactor!r}")


@nb.njit(inline="always", cache=True)
def conductivity_switch(h, grad_u_norm, u, alpha_max):
    """alpha_AC,i of paper Eq. 9 with H the support radius."""
    a = h * grad_u_norm / (3.0 * abs(u)) if u != 0.0 else alpha_max
    return min(max(a, ALPHA_FLOOR), alpha_max)


@nb.njit(inline="always", cache=True)
def conductivity_pair(alpha_i, alpha_j, p_i, p_j, rho_i, rho_j, u_i, u_j, prefactor):
    """Coefficient times (u_i - u_j): multiply by m_j r_hat . grad_bar W_ij to get du_i/dt."""
    rho_bar = 0.5 * (rho_i + rho_j)
    v_sig = math.sqrt(abs(p_i - p_j) / rho_bar)
    return prefactor * alpha_i * alpha_j / (alpha_i + alpha_j) * v_sig / rho_bar * (u_i - u_j)
