"""Time-step criteria (theory.md §7.2).  All times in the run's time unit.

The per-particle criteria (``courant_step``, ``energy_step``, ``acceleration_step``) are compiled
and inlined into :func:`wanted_bins`, which evaluates them only for the particles that start a new
step.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from .timeline import grown_bin, step_bin

NO_GRAVITY, GRAVITY, GRAVITY_PLUS_HYDRO = 0, 1, 2
"""Acceleration that :func:`wanted_bins` limits the step by: none, gravity, gravity + hydro."""


@nb.njit(inline="always", cache=True)
def _minimum(a, b):
    """min(a, b) that keeps a NaN (as numpy.minimum does), so a NaN step is caught, not hidden."""
    return a if (a <= b or a != a) else b


@nb.njit(inline="always", cache=True)
def courant_step(smoothing_length, signal_velocity, courant):
    """Delta t = C_CFL H / v_sig with H the support radius (theory.md §7.2)."""
    v = signal_velocity if (signal_velocity >= 1e-300 or signal_velocity != signal_velocity) else 1e-300
    return courant * smoothing_length / v


@nb.njit(inline="always", cache=True)
def energy_step(internal_energy, du_dt, factor):
    """Delta t <= factor u / |du/dt| keeps the predicted u positive (theory.md §7.1)."""
    return factor * internal_energy / abs(du_dt) if du_dt != 0 else np.inf


@nb.njit(inline="always", cache=True)
def acceleration_step(softening, ax, ay, az, eta):
    """Delta t = sqrt(2 eta eps / |a|) (GADGET-2 form; theory.md §7.2)."""
    a = math.sqrt(ax * ax + ay * ay + az * az)
    return math.sqrt(2.0 * eta * softening / max(a, 1e-300)) if a > 0 else np.inf


@nb.njit(inline="always", cache=True)
def _wanted_step(i, max_step, hydro, gravity, courant, energy_factor, eta, h, v_sig, u, du_dt, a_grav, a_hydro,
                 softening):
    dt = max_step
    if hydro:
        dt = _minimum(dt, courant_step(h[i], v_sig[i], courant))
        dt = _minimum(dt, energy_step(u[i], du_dt[i], energy_factor))
    if gravity != NO_GRAVITY:
        ax, ay, az = a_grav[i, 0], a_grav[i, 1], a_grav[i, 2]
        if gravity == GRAVITY_PLUS_HYDRO:
            ax, ay, az = ax + a_hydro[i, 0], ay + a_hydro[i, 1], az + a_hydro[i, 2]
        dt = _minimum(dt, acceleration_step(softening[i], ax, ay, az, eta))
    return dt


@nb.njit(cache=True)
def wanted_bins(index, max_step, hydro, gravity, courant, energy_factor, eta, h, v_sig, u, du_dt, a_grav, a_hydro,
                softening, tick, top_bin, individual, old_bin, ti_now, steps, out):
    """New bins of the particles ``index`` into ``out`` (one per index): the largest bin whose step
    fits every criterion of theory.md §7.2, at most ``top_bin``, the smallest of all when not
    ``individual``, then the growth rule against ``old_bin`` at tick ``ti_now``.  Returns the
    position in ``index`` of the first step below one tick (-1 if none); ``out`` is then invalid.
    ``steps``: the wanted steps (one per index, written).
    ``hydro``: the Courant and energy criteria (gas); ``gravity``: NO_GRAVITY, GRAVITY or
    GRAVITY_PLUS_HYDRO (the acceleration criterion on that acceleration)."""
    n = index.size
    for k in range(n):
        dt = _wanted_step(index[k], max_step, hydro, gravity, courant, energy_factor, eta, h, v_sig, u, du_dt,
                          a_grav, a_hydro, softening)
        steps[k] = dt
        out[k] = min(step_bin(dt, tick), top_bin)
    for k in range(n):
        if out[k] < 0:
            return k
    if not individual and n > 0:
        out[:] = out.min()
    if ti_now > 0:
        for k in range(n):
            out[k] = grown_bin(out[k], old_bin[index[k]], ti_now)
    return -1
