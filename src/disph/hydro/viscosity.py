"""Artificial viscosity (theory.md §4): Monaghan (1997) signal-velocity form,
Morris & Monaghan (1997) time-dependent alpha with the Rosswog et al. (2000)
source modification, Balsara (1995) shear limiter.

Each switch is a run parameter; the pair term is inlined into the engine's force
loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np


@dataclass(frozen=True)
class ViscosityParams:
    """Artificial-viscosity settings.

    ``alpha_min``/``alpha_max``: bounds of the Morris–Monaghan alpha (theory.md §4.2);
    ``beta``: signal-velocity coefficient, v_sig = c_i + c_j - beta w_ij (§4.1);
    ``decay_constant`` C_tau in tau = H / (2 C_tau c) (§4.2);
    ``time_dependent``: evolve alpha (else alpha stays ``alpha_max``);
    ``rosswog``: source (alpha_max - alpha) max(-div v, 0) instead of max(-div v, 0);
    ``balsara``: multiply Pi_ij by the mean Balsara factor (§4.3).
    """

    alpha_min: float = 0.1
    alpha_max: float = 1.0
    beta: float = 3.0
    decay_constant: float = 0.2
    time_dependent: bool = True
    rosswog: bool = True
    balsara: bool = True

    def __post_init__(self):
        for name in ("alpha_min", "alpha_max", "beta", "decay_constant"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise ValueError(f"viscosity parameter {name} must be finite and >= 0, got {value!r}")
        if self.alpha_min > self.alpha_max:
            raise ValueError(f"viscosity alpha_min ({self.alpha_min}) exceeds alpha_max ({self.alpha_max})")
        if self.decay_constant == 0 and self.time_dependent:
            raise ValueError("viscosity decay_constant must be > 0 when alpha is time dependent")


@nb.njit(inline="always", cache=True)
def viscosity_pair(w_ij, c_i, c_j, rho_i, rho_j, alpha_i, alpha_j, balsara_i, balsara_j, beta):
    """Pi_ij of theory.md §4.1 (>= 0; zero for receding pairs).  ``w_ij = v_ij . r_ij / r_ij``."""
    w = min(w_ij, 0.0)  # branch-free: approaching pairs only (about half, so a branch mispredicts)
    v_sig = c_i + c_j - beta * w
    return -0.25 * (alpha_i + alpha_j) * v_sig * w / (0.5 * (rho_i + rho_j)) * 0.5 * (balsara_i + balsara_j)


@nb.njit(inline="always", cache=True)
def balsara_factor(div_v, curl_v, c, h):
    """F_i = |div v| / (|div v| + |curl v| + 1e-4 c / H) (theory.md §4.3)."""
    a = abs(div_v)
    return a / (a + abs(curl_v) + 1.0e-4 * c / h)


@nb.njit(cache=True, parallel=True)
def _update_alpha(alpha, div_v, c, h, dt, alpha_min, alpha_max, decay_constant, rosswog, active):
    for i in nb.prange(alpha.size):
        if not active[i]:
            continue
        tau = h[i] / (2.0 * decay_constant * c[i]) if c[i] > 0 else np.inf
        source = max(-div_v[i], 0.0)
        # Implicit update of d alpha/dt = -(alpha - alpha_min)/tau + S (theory.md §4.2).
        if rosswog:
            a = (alpha[i] + dt[i] * (alpha_min / tau + source * alpha_max)) / (1.0 + dt[i] * (1.0 / tau + source))
        else:
            a = (alpha[i] + dt[i] * (alpha_min / tau + source)) / (1.0 + dt[i] / tau)
        alpha[i] = min(max(a, alpha_min), alpha_max)


def update_alpha(alpha: np.ndarray, div_v: np.ndarray, soundspeed: np.ndarray, smoothing_length: np.ndarray,
                 dt: np.ndarray, params: ViscosityParams, active: np.ndarray | None = None) -> None:
    """Advance the viscosity alpha of active particles over their step ``dt`` in place."""
    if not params.time_dependent:
        alpha[:] = params.alpha_max if active is None else np.where(active, params.alpha_max, alpha)
        return
    act = np.ones(alpha.size, dtype=np.bool_) if active is None else active
    dt = np.broadcast_to(np.asarray(dt, dtype=np.float64), alpha.shape).copy()
    _update_alpha(alpha, div_v, soundspeed, smoothing_length, dt, params.alpha_min, params.alpha_max,
                  params.decay_constant, params.rosswog, act)
