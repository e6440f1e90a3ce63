"""1D spherical Lagrangian reference solution of the Evrard (1988) collapse.

Problem (theory.md §11.6; Evrard 1988): a gas sphere of mass :math:`M = 1`
and radius :math:`R = 1` with :math:`G = 1`, density
:math:`\\rho(r) = M/(2\\pi R^2 r)` (so :math:`M(<r) = M r^2/R^2`), specific
internal energy :math:`u_0 = 0.05\\,GM/R`, at rest, :math:`\\gamma = 5/3`,
surrounded by vacuum.  It collapses, bounces and forms an outward-moving
accretion shock.  All quantities are dimensionless (:math:`G = M = R = 1`;
time unit :math:`\\sqrt{R^3/(GM)}`).

Method: the classical staggered Lagrangian scheme of von Neumann & Richtmyer
(1950), as laid out e.g. by Richtmyer & Morton (1967) and Bowers & Wilson
(1991), here for :math:`N` equal-mass shells of mass :math:`\\Delta m = M/N`.

* Nodes :math:`i = 0..N` carry radius :math:`r_i` and velocity :math:`v_i`;
  node 0 stays at the centre (reflecting boundary); node :math:`N` is the free
  surface (zero outside pressure).
* Shell :math:`k` (between nodes :math:`k` and :math:`k+1`) carries the specific
  internal energy :math:`u_k`; :math:`V_k = \\tfrac{4\\pi}{3}(r_{k+1}^3-r_k^3)`,
  :math:`\\rho_k = \\Delta m/V_k`, :math:`P_k = (\\gamma-1)\\rho_k u_k`.
* Momentum: :math:`m_i \\dot v_i = 4\\pi r_i^2 (\\Pi_{i-1} - \\Pi_i) - G m_i M_i/r_i^2`
  with :math:`\\Pi = P + q`, node masses :math:`m_i = \\Delta m` (:math:`\\Delta m/2` at
  the two ends).  The pressure force is :math:`\\sum_k \\Pi_k\\,\\partial V_k/\\partial r_i`,
  so (in continuous time) its work equals the :math:`-\\sum_k \\Pi_k\\,dV_k` that heats the gas.
* Gravity: the masses are thin shells at the nodes, with potential energy
  :math:`W = -G\\sum_i m_i (M_{<i} + m_i/2)/r_i`; its gradient gives the force above with
  :math:`M_i = M_{<i} + m_i/2`, which is the exact enclosed mass :math:`i\\,\\Delta m` at every
  interior node (and :math:`(N - 1/4)\\Delta m` at the surface node).
* Artificial viscosity (von Neumann & Richtmyer 1950, with a linear Landshoff term):
  :math:`q_k = \\rho_k [C_2 (\\Delta v_k)^2 + C_1 c_k |\\Delta v_k|]` when the shell is
  compressed (:math:`\\Delta v_k = v_{k+1}-v_k < 0` and :math:`dV_k < 0`), else 0.
* Time stepping: kick–drift–kick leapfrog; :math:`q^{n+1/2}` is computed from the drift
  velocities and enters the second half-kick of this step and the first of the next.
* Energy: :math:`\\Delta u_k = -(\\bar P_k + \\bar q_k)\\,\\Delta V_k/\\Delta m` with the
  time-centred :math:`\\bar P = (P^n + P^{n+1})/2` (solved implicitly, linear for an ideal gas)
  and :math:`\\bar q = (q^{n-1/2} + q^{n+1/2})/2`, the mean of the viscous pressures the nodes felt
  during the step.  Heating then matches the work of the forces to second order in
  :math:`\\Delta t`: the total energy drifts by 3e-5 (1000 shells) to 1e-5 (3000) up to t = 3.
* Time step: Courant limit :math:`0.3\\,\\Delta r_k/(c_k(1 + C_1) + 2C_2|\\Delta v_k|)` and
  :math:`0.05\\sqrt{r_i^3/(G M_i)}` (free fall).

Energies reported: :math:`E_{kin} = \\sum_i m_i v_i^2/2`,
:math:`E_{th} = \\sum_k \\Delta m\\,u_k` and :math:`E_{pot} = W`.
With 1000–3000 shells this reproduces the reference numbers of theory.md §11.6 to
better than 1–2 % (see tests/exact/test_evrard1d.py).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numba as nb
import numpy as np

__all__ = ["EvrardProfile", "EvrardReference", "evrard_reference", "evrard_initial_state"]

FOUR_PI = 4.0 * np.pi


@dataclass(frozen=True)
class EvrardProfile:
    """Shell-centred profile at one time (arrays of length ``n_shells``, radius increasing).

    ``r`` is the mass-centred shell radius :math:`[(r_k^3 + r_{k+1}^3)/2]^{1/3}`; ``rho``,
    ``pressure`` (thermal only, no viscosity) and ``u`` are the shell values; ``v`` is the
    mean of the two node velocities.  ``node_r``/``node_v`` (length ``n_shells + 1``) are the
    raw Lagrangian node data.
    """

    time: float
    r: np.ndarray
    rho: np.ndarray
    v: np.ndarray
    pressure: np.ndarray
    u: np.ndarray
    node_r: np.ndarray
    node_v: np.ndarray

    def interpolate(self, radius: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rho, v, pressure) linearly interpolated in r at ``radius`` (clamped at the ends)."""
        radius = np.asarray(radius, dtype=np.float64)
        return (
            np.interp(radius, self.r, self.rho),
            np.interp(radius, self.r, self.v),
            np.interp(radius, self.r, self.pressure),
        )


@dataclass(frozen=True)
class EvrardReference:
    """Result of :func:`evrard_reference`.

    ``times`` are the energy sample times; ``kinetic_energy``, ``thermal_energy`` and
    ``potential_energy`` the totals there.  ``profiles`` maps each requested output time
    to an :class:`EvrardProfile`.
    """

    n_shells: int
    gamma: float
    times: np.ndarray
    kinetic_energy: np.ndarray
    thermal_energy: np.ndarray
    potential_energy: np.ndarray
    profiles: dict[float, EvrardProfile] = field(default_factory=dict)
    n_steps: int = 0
    wall_time_s: float = 0.0

    @property
    def total_energy(self) -> np.ndarray:
        return self.kinetic_energy + self.thermal_energy + self.potential_energy

    @property
    def relative_energy_error(self) -> np.ndarray:
        """:math:`(E(t) - E(0))/|E(0)|`."""
        total = self.total_energy
        return (total - total[0]) / abs(total[0])

    def energies_at(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(E_kin, E_th, E_pot) linearly interpolated at times ``t``."""
        t = np.asarray(t, dtype=np.float64)
        return (
            np.interp(t, self.times, self.kinetic_energy),
            np.interp(t, self.times, self.thermal_energy),
            np.interp(t, self.times, self.potential_energy),
        )

    def extremum(self, which: str) -> tuple[float, float]:
        """(time, value) of the maximum of ``"kinetic"``/``"thermal"`` or the minimum of
        ``"potential"``, refined by a parabola through the three samples around it."""
        series = {
            "kinetic": self.kinetic_energy,
            "thermal": self.thermal_energy,
            "potential": -self.potential_energy,
        }.get(which)
        if series is None:
            raise ValueError(f"which = {which!r}; use 'kinetic', 'thermal' or 'potential'")
        k = int(np.argmax(series))
        t_peak, value = float(self.times[k]), float(series[k])
        if 0 < k < len(series) - 1:
            t0, t1, t2 = self.times[k - 1 : k + 2]
            y0, y1, y2 = series[k - 1 : k + 2]
            coeffs = np.polyfit([t0 - t1, 0.0, t2 - t1], [y0, y1, y2], 2)
            if coeffs[0] < 0.0:
                dt = -coeffs[1] / (2.0 * coeffs[0])
                t_peak, value = float(t1 + dt), float(np.polyval(coeffs, dt))
        return t_peak, (value if which != "potential" else -value)


def evrard_initial_state(n_shells: int, u0: float = 0.05) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node radii, node velocities and shell energies of the Evrard sphere.

    Equal-mass shells: node ``i`` encloses mass ``i/n_shells``, so ``r_i = sqrt(i/n_shells)``
    (from :math:`M(<r) = r^2`).
    """
    node_r = np.sqrt(np.arange(n_shells + 1, dtype=np.float64) / n_shells)
    return node_r, np.zeros(n_shells + 1), np.full(n_shells, float(u0))


@nb.njit(cache=True)
def _shell_volumes(node_r: np.ndarray, volume: np.ndarray) -> None:
    for k in range(volume.size):
        volume[k] = FOUR_PI / 3.0 * (node_r[k + 1] ** 3 - node_r[k] ** 3)


@nb.njit(cache=True)
def _accelerations(
    node_r: np.ndarray,
    total_pressure: np.ndarray,
    node_mass: np.ndarray,
    gravity_mass: np.ndarray,
    accel: np.ndarray,
) -> None:
    n_shells = total_pressure.size
    accel[0] = 0.0
    for i in range(1, n_shells + 1):
        outer = total_pressure[i] if i < n_shells else 0.0  # vacuum outside the surface
        force = FOUR_PI * node_r[i] ** 2 * (total_pressure[i - 1] - outer)
        accel[i] = force / node_mass[i] - gravity_mass[i] / node_r[i] ** 2


@nb.njit(cache=True)
def _energies(
    node_r: np.ndarray, node_v: np.ndarray, u: np.ndarray, node_mass: np.ndarray, gravity_mass: np.ndarray, dm: float
) -> tuple[float, float, float]:
    kinetic = 0.0
    potential = 0.0
    for i in range(node_r.size):
        kinetic += 0.5 * node_mass[i] * node_v[i] ** 2
        if i > 0:
            potential -= node_mass[i] * gravity_mass[i] / node_r[i]
    thermal = dm * np.sum(u)
    return kinetic, thermal, potential


# The helpers of _run are inlined into it: as separate kernels they add ~1.5 s CPU to a cold-cache compile.
@nb.njit(cache=True, inline="always")
def _time_step(node_r, node_v, rho, pressure, gravity_mass, gamma, c_quadratic, c_linear, courant) -> float:
    """Courant limit (sound + viscous signal) and free-fall limit, the smaller of the two."""
    n_shells = rho.size
    dt = 1e30
    for k in range(n_shells):
        width = node_r[k + 1] - node_r[k]
        sound = np.sqrt(gamma * pressure[k] / rho[k])
        dv = node_v[k + 1] - node_v[k]
        signal = sound * (1.0 + c_linear)
        if dv < 0.0:
            signal += 2.0 * c_quadratic * (-dv)
        dt = min(dt, courant * width / signal)
    for i in range(1, n_shells + 1):
        dt = min(dt, 0.05 * np.sqrt(node_r[i] ** 3 / gravity_mass[i]))
    return dt


@nb.njit(cache=True, inline="always")
def _heat_shells(v_half, volume, new_volume, u, rho, pressure, q_visc, total_pressure, dm, gamma, c_quadratic,
                 c_linear) -> None:
    """Viscous pressure q^{n+1/2} and the implicit, time-centred energy update of every shell (module docstring)."""
    for k in range(u.size):
        d_volume = new_volume[k] - volume[k]
        new_rho = dm / new_volume[k]
        dv = v_half[k + 1] - v_half[k]
        q = 0.0
        if dv < 0.0 and d_volume < 0.0:
            sound = np.sqrt(gamma * pressure[k] / rho[k])
            q = new_rho * (c_quadratic * dv * dv - c_linear * sound * dv)
        # The nodes felt q_old in the first half-kick and feel q in the second one, so the
        # heating uses their mean: the viscous work then matches the kinetic energy it
        # removes to second order in dt (a lagged q alone leaves a first-order error).
        q_mean = 0.5 * (q_visc[k] + q)
        q_visc[k] = q
        work = d_volume / dm
        u[k] = (u[k] - (0.5 * pressure[k] + q_mean) * work) / (1.0 + 0.5 * (gamma - 1.0) * new_rho * work)
        rho[k] = new_rho
        pressure[k] = (gamma - 1.0) * new_rho * u[k]
        total_pressure[k] = pressure[k] + q
        volume[k] = new_volume[k]


@nb.njit(cache=True, inline="always")
def _record(row, profile_row, profile_flags, energies, saved_r, saved_v, saved_u, node_r, node_v, u, node_mass,
            gravity_mass, dm) -> int:
    """Store the energies of stop ``row`` (and its profile if flagged); returns the next profile row."""
    energies[row, 0], energies[row, 1], energies[row, 2] = _energies(node_r, node_v, u, node_mass, gravity_mass, dm)
    if profile_flags[row]:
        saved_r[profile_row, :] = node_r
        saved_v[profile_row, :] = node_v
        saved_u[profile_row, :] = u
        return profile_row + 1
    return profile_row


@nb.njit(cache=True)
def _run(
    node_r: np.ndarray,
    node_v: np.ndarray,
    u: np.ndarray,
    gamma: float,
    stop_times: np.ndarray,
    profile_flags: np.ndarray,
    c_quadratic: float,
    c_linear: float,
    courant: float,
    max_steps: int,
):
    n_shells = u.size
    dm = 1.0 / n_shells
    node_mass = np.full(n_shells + 1, dm)
    node_mass[0] = 0.5 * dm
    node_mass[n_shells] = 0.5 * dm
    gravity_mass = np.arange(n_shells + 1) * dm  # exact enclosed mass at interior nodes
    gravity_mass[n_shells] = (n_shells - 0.25) * dm  # M_<N + m_N/2 for the half-mass surface node

    energies = np.zeros((stop_times.size, 3))
    n_profiles = np.count_nonzero(profile_flags)
    saved_r = np.zeros((n_profiles, n_shells + 1))
    saved_v = np.zeros((n_profiles, n_shells + 1))
    saved_u = np.zeros((n_profiles, n_shells))
    volume = np.empty(n_shells)
    new_volume = np.empty(n_shells)
    q_visc = np.zeros(n_shells)
    accel = np.empty(n_shells + 1)
    v_half = np.empty(n_shells + 1)

    _shell_volumes(node_r, volume)
    rho = dm / volume
    pressure = (gamma - 1.0) * rho * u
    total_pressure = pressure.copy()
    _accelerations(node_r, total_pressure, node_mass, gravity_mass, accel)

    t = 0.0
    n_steps = 0
    i_stop = 0
    i_profile = 0
    while i_stop < stop_times.size and stop_times[i_stop] <= 0.0:  # anything requested at t = 0
        i_profile = _record(i_stop, i_profile, profile_flags, energies, saved_r, saved_v, saved_u, node_r, node_v,
                            u, node_mass, gravity_mass, dm)
        i_stop += 1

    while i_stop < stop_times.size:
        if n_steps >= max_steps:
            return energies, saved_r, saved_v, saved_u, n_steps, False
        dt = _time_step(node_r, node_v, rho, pressure, gravity_mass, gamma, c_quadratic, c_linear, courant)
        target = stop_times[i_stop]
        hit_stop = False
        if t + dt >= target - 1e-12 * dt:
            dt = target - t
            hit_stop = True
        elif t + 2.0 * dt > target:
            dt = 0.5 * (target - t)  # avoid a sliver step before the stop

        # Kick, drift; viscosity and energy; kick.
        for i in range(n_shells + 1):
            v_half[i] = node_v[i] + 0.5 * dt * accel[i]
        v_half[0] = 0.0
        for i in range(1, n_shells + 1):
            node_r[i] += dt * v_half[i]
        _shell_volumes(node_r, new_volume)
        _heat_shells(v_half, volume, new_volume, u, rho, pressure, q_visc, total_pressure, dm, gamma, c_quadratic,
                     c_linear)
        _accelerations(node_r, total_pressure, node_mass, gravity_mass, accel)
        for i in range(n_shells + 1):
            node_v[i] = v_half[i] + 0.5 * dt * accel[i]
        node_v[0] = 0.0
        n_steps += 1
        t = target if hit_stop else t + dt

        if hit_stop:
            i_profile = _record(i_stop, i_profile, profile_flags, energies, saved_r, saved_v, saved_u, node_r,
                                node_v, u, node_mass, gravity_mass, dm)
            i_stop += 1
    return energies, saved_r, saved_v, saved_u, n_steps, True


def _profile(t: float, node_r: np.ndarray, node_v: np.ndarray, u: np.ndarray, gamma: float) -> EvrardProfile:
    n_shells = u.size
    volume = FOUR_PI / 3.0 * np.diff(node_r**3)
    rho = (1.0 / n_shells) / volume
    return EvrardProfile(
        time=t,
        r=np.cbrt(0.5 * (node_r[1:] ** 3 + node_r[:-1] ** 3)),
        rho=rho,
        v=0.5 * (node_v[1:] + node_v[:-1]),
        pressure=(gamma - 1.0) * rho * u,
        u=u.copy(),
        node_r=node_r.copy(),
        node_v=node_v.copy(),
    )


def evrard_reference(
    n_shells: int = 1000,
    t_end: float = 3.0,
    output_times: tuple[float, ...] | np.ndarray = (0.8,),
    energy_dt: float = 0.005,
    gamma: float = 5.0 / 3.0,
    u0: float = 0.05,
    c_quadratic: float = 2.0,
    c_linear: float = 0.1,
    courant: float = 0.3,
    max_steps: int = 50_000_000,
) -> EvrardReference:
    """Run the 1D Lagrangian Evrard collapse and return energies and profiles.

    Parameters
    ----------
    n_shells : number of equal-mass shells (>= 50; 1000–3000 for reference quality).
    t_end : final time (time unit sqrt(R^3/GM)).
    output_times : times in [0, t_end] at which to keep full profiles.
    energy_dt : spacing of the energy samples (the integrator lands on each one exactly).
    gamma, u0 : adiabatic index and initial specific internal energy.
    c_quadratic, c_linear : von Neumann–Richtmyer and linear viscosity coefficients.
    courant : Courant factor.
    max_steps : safety cap; exceeding it raises RuntimeError.
    """
    if int(n_shells) != n_shells or n_shells < 50:
        raise ValueError(f"n_shells = {n_shells!r} must be an integer >= 50")
    n_shells = int(n_shells)
    for name, value in (("t_end", t_end), ("energy_dt", energy_dt), ("u0", u0), ("courant", courant)):
        if not (np.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} = {value!r} must be finite and > 0")
    if not (np.isfinite(gamma) and gamma > 1.0):
        raise ValueError(f"gamma = {gamma!r} must be finite and > 1")
    for name, value in (("c_quadratic", c_quadratic), ("c_linear", c_linear)):
        if not (np.isfinite(value) and value >= 0.0):
            raise ValueError(f"{name} = {value!r} must be finite and >= 0")
    outputs = np.atleast_1d(np.asarray(output_times, dtype=np.float64))
    if np.any(outputs < 0.0) or np.any(outputs > t_end) or not np.all(np.isfinite(outputs)):
        raise ValueError(f"output_times = {outputs.tolist()} must lie in [0, t_end = {t_end}]")
    n_samples = int(np.ceil(t_end / energy_dt - 1e-9))
    energy_times = np.linspace(0.0, t_end, n_samples + 1)
    stop_times = np.unique(np.concatenate([energy_times, outputs]))
    profile_flags = np.isin(stop_times, outputs)

    node_r, node_v, u = evrard_initial_state(n_shells, u0)
    start = time.perf_counter()
    energies, saved_r, saved_v, saved_u, n_steps, finished = _run(
        node_r,
        node_v,
        u,
        float(gamma),
        stop_times,
        profile_flags,
        float(c_quadratic),
        float(c_linear),
        float(courant),
        int(max_steps),
    )
    wall = time.perf_counter() - start
    if not finished:
        raise RuntimeError(f"evrard_reference stopped after max_steps = {max_steps} steps; raise max_steps")
    profile_times = stop_times[profile_flags]
    profiles = {
        float(t): _profile(float(t), saved_r[j], saved_v[j], saved_u[j], float(gamma))
        for j, t in enumerate(profile_times)
    }
    # Map each requested time (as given) to its profile.
    requested = {float(t): profiles[float(stop_times[np.argmin(np.abs(stop_times - t))])] for t in outputs}
    return EvrardReference(
        n_shells=n_shells,
        gamma=float(gamma),
        times=stop_times,
        kinetic_energy=energies[:, 0].copy(),
        thermal_energy=energies[:, 1].copy(),
        potential_energy=energies[:, 2].copy(),
        profiles=requested,
        n_steps=int(n_steps),
        wall_time_s=wall,
    )
