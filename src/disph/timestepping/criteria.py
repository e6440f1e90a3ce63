"""Time-step criteria (theory.md §7.2).  All times in the run's time unit."""

from __future__ import annotations

import numpy as np


def courant_timestep(smoothing_length: np.ndarray, signal_velocity: np.ndarray, courant: float) -> np.ndarray:
    """Delta t = C_CFL H / v_sig with H the support radius (theory.md §7.2)."""
    return courant * smoothing_length / np.maximum(signal_velocity, 1e-300)


def energy_timestep(internal_energy: np.ndarray, du_dt: np.ndarray, factor: float = 0.3) -> np.ndarray:
    """Delta t <= factor u / |du/dt| keeps the predicted u positive (theory.md §7.1)."""
    with np.errstate(divide="ignore"):
        return np.where(du_dt != 0, factor * internal_energy / np.abs(du_dt), np.inf)


def acceleration_timestep(softening: np.ndarray, acceleration: np.ndarray, eta: float = 0.025) -> np.ndarray:
    """Delta t = sqrt(2 eta eps / |a|) (GADGET-2 form; theory.md §7.2)."""
    a = np.linalg.norm(acceleration, axis=1)
    with np.errstate(divide="ignore"):
        return np.where(a > 0, np.sqrt(2.0 * eta * softening / np.maximum(a, 1e-300)), np.inf)
