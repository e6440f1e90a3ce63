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
"""

from __future__ import annotations

import numpy as np

from ..particles import ParticleSet


def total_acceleration(particles: ParticleSet) -> np.ndarray:
    """Hydro plus gravity acceleration of gas, gravity of collisionless particles."""
    a = particles.acceleration_gravity.copy()
    if "acceleration_hydro" in particles.arrays:
        a += particles.acceleration_hydro
    return a


def start_step(particles: ParticleSet, time: float, dt: np.ndarray, active: np.ndarray,
               acceleration: np.ndarray | None = None) -> None:
    """Kick the active particles by half their new step and store their step-start state.

    ``acceleration``: the acceleration this step integrates (default: hydro + gravity;
    FAST passes the hydro part alone, gravity being applied as separate kicks)."""
    a = total_acceleration(particles) if acceleration is None else acceleration
    dt = np.broadcast_to(dt, (len(particles),))
    particles.velocities_half[active] = particles.velocities[active] + 0.5 * a[active] * dt[active, None]
    particles.acceleration_start[active] = a[active]
    particles.time_start[active] = time
    particles.time_step[active] = dt[active]
    if "internal_energy" in particles.arrays:
        particles.internal_energy_start[active] = particles.internal_energy[active]
        particles.du_dt_start[active] = particles.du_dt[active]


def drift(particles: ParticleSet, dt: float, time_new: float) -> None:
    """Move every particle by ``dt`` with its half-step velocity; predict v and u at ``time_new``."""
    particles.positions += particles.velocities_half * dt
    tau = time_new - particles.time_start
    particles.velocities[:] = particles.velocities_half + particles.acceleration_start * (
        tau - 0.5 * particles.time_step
    )[:, None]
    if "internal_energy" in particles.arrays:
        u0 = particles.internal_energy_start
        u_pred = u0 + particles.du_dt_start * tau
        # theory.md §7.1 [choice]: never let the predicted u fall below half the start value.
        particles.internal_energy[:] = np.maximum(u_pred, 0.5 * u0)


def finish_step(particles: ParticleSet, active: np.ndarray, acceleration: np.ndarray | None = None) -> None:
    """Correct v and u of the active particles with the new forces (B5, B6)."""
    a = total_acceleration(particles) if acceleration is None else acceleration
    dt = particles.time_step[active]
    particles.velocities[active] = particles.velocities_half[active] + 0.5 * a[active] * dt[:, None]
    if "internal_energy" in particles.arrays:
        u_new = particles.internal_energy_start[active] + 0.5 * (
            particles.du_dt_start[active] + particles.du_dt[active]
        ) * dt
        u_floor = 0.5 * particles.internal_energy_start[active]
        particles.internal_energy[active] = np.maximum(u_new, u_floor)


def gravity_kick(particles: ParticleSet, active: np.ndarray, dt_grav: np.ndarray) -> None:
    """Half kick v += a_grav dt_grav / 2 of the FAST scheme (theory.md §7.5 steps 1 and 3)."""
    particles.velocities[active] += 0.5 * particles.acceleration_gravity[active] * dt_grav[active, None]
