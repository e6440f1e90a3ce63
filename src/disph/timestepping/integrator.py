"""The paper's second-order scheme (Appendix B; theory.md §7.1) in predict–correct form.

For a particle with step Delta t starting at t^n:

* start: v_half = v^n + a^n Delta t / 2 (B1); remember u^n and (du/dt)^n;
* drift: x += v_half dt (B2); predicted v_p = v_half + a^n (t - t^n - Delta t/2) (B3),
  u_p = u^n + (du/dt)^n (t - t^n) (B4);
* end: forces from (x, v_p, u_p); v^(n+1) = v_half + a^(n+1) Delta t / 2 (B5),
  u^(n+1) = u^n + [(du/dt)^n + (du/dt)^(n+1)] Delta t / 2 (B6).

The particle fields ``velocities`` and ``internal_energy`` always hold the current
(predicted or corrected) values that force loops read; the integrator keeps its
step-start state in ``velocities_half``, ``internal_energy_start``,
``du_dt_start``, ``acceleration_start`` and ``time_start``.

Each operation is one compiled pass: the drift over every particle, the kicks over an
index array of the particles concerned (``start_steps``, ``finish_steps``, ``gravity_kicks``);
``start_step``/``finish_step``/``gravity_kick`` are the same operations on boolean masks.
The arithmetic is written in the order of the equations above, so results do not depend
on which form is called.  The passes are serial on purpose: each is a memory-bound sweep of a
few nanoseconds per particle, and starting a parallel region costs more than it saves on two
cores (on a loaded machine, many times more: measured, BENCHMARKS.md "Whole runs").
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..particles import ParticleSet

_GRAVITY, _GRAVITY_PLUS_OTHER, _OTHER = 0, 1, 2  # which acceleration a step integrates (see _acceleration)


def total_acceleration(particles: ParticleSet) -> np.ndarray:
    """Hydro plus gravity acceleration of gas, gravity of collisionless particles."""
    a = particles.acceleration_gravity.copy()
    if "acceleration_hydro" in particles.arrays:
        a += particles.acceleration_hydro
    return a


def _acceleration(particles: ParticleSet, acceleration: np.ndarray | None):
    """(a_grav, a_other, mode) for the kernels: the total acceleration, or the one given."""
    a_grav = particles.acceleration_gravity
    if acceleration is not None:
        return a_grav, np.ascontiguousarray(acceleration, dtype=np.float64), _OTHER
    if "acceleration_hydro" in particles.arrays:
        return a_grav, particles.acceleration_hydro, _GRAVITY_PLUS_OTHER
    return a_grav, a_grav, _GRAVITY


@nb.njit(inline="always", cache=True)
def _component(mode, a_grav, a_other, i, c):
    if mode == _GRAVITY:
        return a_grav[i, c]
    if mode == _OTHER:
        return a_other[i, c]
    return a_grav[i, c] + a_other[i, c]


@nb.njit(inline="always", cache=True)
def not_below(value, floor):
    """max(value, floor) that keeps a NaN value (as numpy.maximum does)."""
    return value if (value >= floor or value != value) else floor


@nb.njit(cache=True)
def _start(index, dt, time, mode, a_grav, a_other, v, v_half, a_start, time_start, time_step, has_u, u, du_dt,
           u_start, du_dt_start):
    for k in range(index.size):
        i = index[k]
        for c in range(3):
            a = _component(mode, a_grav, a_other, i, c)
            v_half[i, c] = v[i, c] + 0.5 * a * dt[k]  # B1
            a_start[i, c] = a
        time_start[i] = time
        time_step[i] = dt[k]
        if has_u:
            u_start[i] = u[i]
            du_dt_start[i] = du_dt[i]


def start_steps(particles: ParticleSet, index: np.ndarray, time: float, dt: np.ndarray,
                acceleration: np.ndarray | None = None) -> None:
    """Kick the particles ``index`` by half their new step ``dt`` (one per index) and store their
    step-start state.  ``acceleration``: the acceleration this step integrates (default: hydro +
    gravity; FAST passes the hydro part alone, gravity being applied as separate kicks)."""
    p = particles
    a_grav, a_other, mode = _acceleration(p, acceleration)
    has_u = "internal_energy" in p.arrays
    u_fields = (p.internal_energy, p.du_dt, p.internal_energy_start, p.du_dt_start) if has_u else (p.time_step,) * 4
    _start(np.asarray(index, dtype=np.int64), np.ascontiguousarray(dt, dtype=np.float64), float(time), mode, a_grav,
           a_other, p.velocities, p.velocities_half, p.acceleration_start, p.time_start, p.time_step, has_u, *u_fields)


def start_step(particles: ParticleSet, time: float, dt: np.ndarray, active: np.ndarray,
               acceleration: np.ndarray | None = None) -> None:
    """:func:`start_steps` of the particles in the mask ``active``; ``dt`` per particle or one for all."""
    index = np.flatnonzero(active)
    start_steps(particles, index, time, np.broadcast_to(dt, (len(particles),))[index], acceleration)


@nb.njit(cache=True, parallel=True)
def _drift(dt, time_new, x, v, v_half, a_start, time_start, time_step, box, has_u, u, u_start, du_dt_start):
    for i in nb.prange(x.shape[0]):
        tau = time_new - time_start[i]
        for c in range(3):
            xc = x[i, c] + v_half[i, c] * dt  # B2
            if c < box.size:
                xc = xc % box[c]  # periodic wrap
            x[i, c] = xc
            v[i, c] = v_half[i, c] + a_start[i, c] * (tau - 0.5 * time_step[i])  # B3
        if has_u:
            # B4; theory.md §7.1 [choice]: never let the predicted u fall below half the start value.
            u[i] = not_below(u_start[i] + du_dt_start[i] * tau, 0.5 * u_start[i])


def drift(particles: ParticleSet, dt: float, time_new: float, box: np.ndarray | None = None) -> None:
    """Move every particle by ``dt`` with its half-step velocity; predict v and u at ``time_new``.

    ``box``: periodic box lengths of the first ``len(box)`` coordinates, which are wrapped into it."""
    p = particles
    has_u = "internal_energy" in p.arrays
    u_fields = (p.internal_energy, p.internal_energy_start, p.du_dt_start) if has_u else (p.time_step,) * 3
    box = np.zeros(0) if box is None else np.ascontiguousarray(box, dtype=np.float64)
    _drift(float(dt), float(time_new), p.positions, p.velocities, p.velocities_half, p.acceleration_start,
           p.time_start, p.time_step, box, has_u, *u_fields)


@nb.njit(cache=True)
def _finish(index, mode, a_grav, a_other, v, v_half, time_step, has_u, u, du_dt, u_start, du_dt_start):
    for k in range(index.size):
        i = index[k]
        dt = time_step[i]
        for c in range(3):
            v[i, c] = v_half[i, c] + 0.5 * _component(mode, a_grav, a_other, i, c) * dt  # B5
        if has_u:
            u_new = u_start[i] + 0.5 * (du_dt_start[i] + du_dt[i]) * dt  # B6
            u[i] = not_below(u_new, 0.5 * u_start[i])


def finish_steps(particles: ParticleSet, index: np.ndarray, acceleration: np.ndarray | None = None) -> None:
    """Correct v and u of the particles ``index`` with the new forces (B5, B6)."""
    p = particles
    a_grav, a_other, mode = _acceleration(p, acceleration)
    has_u = "internal_energy" in p.arrays
    u_fields = (p.internal_energy, p.du_dt, p.internal_energy_start, p.du_dt_start) if has_u else (p.time_step,) * 4
    _finish(np.asarray(index, dtype=np.int64), mode, a_grav, a_other, p.velocities, p.velocities_half, p.time_step,
            has_u, *u_fields)


def finish_step(particles: ParticleSet, active: np.ndarray, acceleration: np.ndarray | None = None) -> None:
    """:func:`finish_steps` of the particles in the mask ``active``."""
    finish_steps(particles, np.flatnonzero(active), acceleration)


@nb.njit(cache=True)
def _gravity_kicks(index, dt_grav, v, a_grav):
    for k in range(index.size):
        i = index[k]
        for c in range(3):
            v[i, c] += 0.5 * a_grav[i, c] * dt_grav[k]


def gravity_kicks(particles: ParticleSet, index: np.ndarray, dt_grav: np.ndarray) -> None:
    """Half kicks v += a_grav dt_grav / 2 of the FAST scheme (theory.md §7.5 steps 1 and 3) of the
    particles ``index``, ``dt_grav`` one gravity step per index."""
    _gravity_kicks(np.asarray(index, dtype=np.int64), np.ascontiguousarray(dt_grav, dtype=np.float64),
                   particles.velocities, particles.acceleration_gravity)


def gravity_kick(particles: ParticleSet, active: np.ndarray, dt_grav: np.ndarray) -> None:
    """:func:`gravity_kicks` of the particles in the mask ``active`` (``dt_grav`` per particle)."""
    index = np.flatnonzero(active)
    gravity_kicks(particles, index, np.broadcast_to(dt_grav, (len(particles),))[index])


@nb.njit(cache=True, parallel=True)
def _shift_by_gravity_offset(sign, t_begin, tick, time, v, a_grav, ti_begin_grav, grav_bin):
    for i in nb.prange(v.shape[0]):
        t_grav = t_begin + ti_begin_grav[i] * tick
        dt_grav = (np.int64(1) << np.int64(grav_bin[i])) * tick
        lag = time - t_grav - 0.5 * dt_grav
        for c in range(3):
            if sign > 0:
                v[i, c] = v[i, c] + a_grav[i, c] * lag
            else:
                v[i, c] = v[i, c] - a_grav[i, c] * lag


def shift_by_gravity_offset(gas: ParticleSet, sign: int, t_begin: float, tick: float, time: float) -> None:
    """v += sign a_grav (t - t_grav - dt_grav/2) for every gas particle (theory.md §7.5 [choice]):
    with sign +1 the velocity without the impulse offset of the FAST gravity kicks, which the hydro
    forces see; sign -1 undoes it.  Gravity steps on the timeline from ``t_begin`` in ``tick``."""
    _shift_by_gravity_offset(1 if sign > 0 else -1, float(t_begin), float(tick), float(time), gas.velocities,
                             gas.acceleration_gravity, gas.ti_begin_grav, gas.grav_bin)
