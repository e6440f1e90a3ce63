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


@nb.njit(cache=True)
def _update_alpha(index, alpha, div_v, c, h, dt, alpha_min, alpha_max, decay_constant, rosswog):
    for k in range(index.size):
        i = index[k]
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
    """Advance the viscosity alpha of active particles over their step ``dt`` (one per particle, or
    one for all) in place.  ``active``: a boolean mask or an array of particle indices (None = all)."""
    if active is None:
        index = np.arange(alpha.size)
    else:
        active = np.asarray(active)
        index = np.flatnonzero(active) if active.dtype == np.bool_ else active.astype(np.int64, copy=False)
    if not params.time_dependent:
        alpha[index] = params.alpha_max
        return
    dt = np.asarray(dt, dtype=np.float64)
    if dt.shape != alpha.shape:
        dt = np.broadcast_to(dt, alpha.shape).copy()
    _update_alpha(index, alpha, div_v, soundspeed, smoothing_length, dt, params.alpha_min, params.alpha_max,
                  params.decay_constant, params.rosswog)
