"""The run loop: hydro (+ optional gravity) + the Appendix B integrator on an integer
timeline of hierarchical block steps, with the time-step limiter (theory.md §7).

This layer knows nothing about files; :mod:`disph.io` and :mod:`disph.cli` hand
it an output callback.

Time is advanced in *segments* between consecutive output times.  Each segment
has its own integer timeline (:mod:`disph.timestepping.timeline`); every particle
is synchronised at a segment's end, so outputs see corrected, not predicted, state.
"""

from __future__ import annotations

import time as _time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple, Protocol

import numba as nb
import numpy as np

from .hydro.engine import HydroConfig, HydroSolver
from .hydro.viscosity import update_alpha
from .particles import ParticleSet
from .timestepping.criteria import GRAVITY, GRAVITY_PLUS_HYDRO, NO_GRAVITY, wanted_bins
from .timestepping.integrator import drift, finish_steps, gravity_kicks, shift_by_gravity_offset, start_steps
from .timestepping.timeline import MAX_BIN, active_particles, aligned_bin, next_sync, raise_step_underflow, step_ticks


class GravitySolver(Protocol):
    """What the run loop needs from gravity: fill ``acceleration_gravity`` and
    ``potential`` of the active particles of both species (None = all)."""

    def compute(self, gas: ParticleSet | None, dm: ParticleSet | None,
                gas_active: np.ndarray | None = None, dm_active: np.ndarray | None = None) -> None: ...


@dataclass
class TimeSettings:
    """Time-step control (theory.md §7.2–7.4).

    ``courant``: C_CFL on the support radius; ``energy_factor``: Delta t <= f u/|du/dt|;
    ``acceleration_eta``: Delta t <= sqrt(2 eta eps/|a|) (with gravity); ``max_step``:
    largest step (run time units); ``max_step_fraction``: largest step as a fraction of
    the time at the start of each output segment (cosmic time in cosmological runs,
    theory.md §7.2); ``individual``: hierarchical block steps (else one
    global step, the smallest); ``limiter``: Saitoh & Makino (2009) limiter, neighbours
    at most ``limiter_bins`` bins (factor 2**bins) apart, with immediate wake-up;
    ``fast``: the FAST scheme (Saitoh & Makino 2010; theory.md §7.5): gas takes separate
    gravity steps (acceleration criterion) and hydro steps (Courant, energy, limiter),
    gravity entering as half kicks at the ends of each gravity step.
    """

    courant: float = 0.15
    energy_factor: float = 0.3
    acceleration_eta: float = 0.025
    max_step: float = np.inf
    max_step_fraction: float = np.inf
    individual: bool = False
    limiter: bool = True
    limiter_bins: int = 2
    fast: bool = False

    def __post_init__(self):
        if not (0 < self.courant <= 1):
            raise ValueError(f"courant must be in (0, 1], got {self.courant}")
        if not (self.energy_factor > 0):
            raise ValueError(f"energy_factor must be > 0, got {self.energy_factor}")
        if not (self.acceleration_eta > 0):
            raise ValueError(f"acceleration_eta must be > 0, got {self.acceleration_eta}")
        if not (self.max_step > 0):
            raise ValueError(f"max_step must be > 0, got {self.max_step}")
        if not (self.max_step_fraction > 0):
            raise ValueError(f"max_step_fraction must be > 0, got {self.max_step_fraction}")
        if self.limiter_bins < 1:
            raise ValueError(f"limiter_bins must be >= 1, got {self.limiter_bins}")


@dataclass
class StepRecord:
    """Diagnostics at one sync point (run units)."""

    step: int
    time: float
    dt: float
    kinetic_energy: float
    thermal_energy: float
    potential_energy: float
    wall_seconds: float
    active_gas: int = 0
    active_dm: int = 0

    @property
    def total_energy(self) -> float:
        return self.kinetic_energy + self.thermal_energy + self.potential_energy


@dataclass
class Simulation:
    """A gas (and optionally collisionless) system.

    ``gas`` is modified in place (and reordered into Morton order by the hydro
    solver).  ``gravity``: an object with ``compute(gas, dm, gas_active, dm_active)`` or None.
    """

    gas: ParticleSet
    hydro: HydroConfig
    time: float = 0.0
    dm: ParticleSet | None = None
    gravity: GravitySolver | None = None
    timestep: TimeSettings = field(default_factory=TimeSettings)
    history: list = field(default_factory=list)
    step_count: int = 0
    wakeups: int = 0
    output_index: int = 0
    segment: dict | None = None

    def __post_init__(self):
        self.solver = HydroSolver(self.hydro)
        self._initialised = False

    # -- forces ---------------------------------------------------------------
    def _compute_forces(self, gas_active: np.ndarray | None, dm_active: np.ndarray | None) -> None:
        if self.gravity is not None:
            self.gravity.compute(self.gas, self.dm, gas_active, dm_active)
        self.solver.compute(self.gas, gas_active, validate=False, time=self.time)

    def initialise(self) -> None:
        """Forces and densities at the start time."""
        if len(self.gas) == 0:
            raise ValueError("the run has no gas particles")
        self.solver.validate(self.gas)
        self._compute_forces(None, None)
        self._initialised = True
        self.history.append(self._record(0.0, 0.0, len(self.gas), len(self.dm) if self.dm is not None else 0))

    # -- step selection -------------------------------------------------------
    def _new_bins(self, species: ParticleSet, index: np.ndarray, is_gas: bool, part: str, tick: float, top_bin: int,
                  ti_now: int, old_bins: np.ndarray) -> np.ndarray:
        """Bins of the particles ``index`` from the criteria of theory.md §7.2 (``part``: "all",
        "hydro" or "gravity"), capped at ``top_bin``, under the growth rule of theory.md §7.3."""
        ts = self.timestep
        hydro = is_gas and part in ("all", "hydro")
        gravity = NO_GRAVITY
        if self.gravity is not None and part in ("all", "gravity"):
            gravity = GRAVITY_PLUS_HYDRO if (is_gas and part == "all") else GRAVITY
        s = species
        if is_gas:
            h, v_sig, u, du_dt, a_hydro = (s.smoothing_length, s.signal_velocity, s.internal_energy, s.du_dt,
                                           s.acceleration_hydro)
        else:  # placeholders of the right types, never read
            h = v_sig = u = du_dt = s.time_step
            a_hydro = s.acceleration_gravity
        steps = np.empty(len(index))
        bins = np.empty(len(index), dtype=np.int64)
        bad = wanted_bins(index, float(ts.max_step), hydro, gravity, float(ts.courant), float(ts.energy_factor),
                          float(ts.acceleration_eta), h, v_sig, u, du_dt, s.acceleration_gravity, a_hydro,
                          s.softening, float(tick), int(top_bin), bool(ts.individual), old_bins, int(ti_now), steps,
                          bins)
        if bad >= 0:
            what = ("gas " if is_gas else "dark-matter ") + ("gravity time step" if part == "gravity" else "time step")
            i = int(index[bad])
            raise_step_underflow(i, f"{what} (id {int(s.ids[i])})", float(steps[bad]), tick)
        return bins

    @property
    def _fast(self) -> bool:
        return self.timestep.fast and self.gravity is not None

    def _choose_bins(self, ti_now: int, tick: float, top_bin: int, active: ActiveSet) -> np.ndarray:
        """New bins for the active particles; returns the indices of the gas particles woken by the limiter."""
        gas, dm = self.gas, self.dm
        index = active.gas_index
        if self._fast:
            grav = active.gas_grav_index
            gas.grav_bin[grav] = self._new_bins(gas, grav, True, "gravity", tick, top_bin, ti_now, gas.grav_bin)
            hydro = self._new_bins(gas, index, True, "hydro", tick, top_bin, ti_now, gas.time_bin)
            gas.time_bin[index] = np.minimum(hydro, gas.grav_bin[index])  # theory.md §7.5: hydro <= gravity
        else:
            gas.time_bin[index] = self._new_bins(gas, index, True, "all", tick, top_bin, ti_now, gas.time_bin)
        if dm is not None:
            dm.time_bin[active.dm_index] = self._new_bins(dm, active.dm_index, False, "all", tick, top_bin, ti_now,
                                                          dm.time_bin)
        if not self.timestep.individual and dm is not None and index.size and active.dm_index.size \
                and not self._fast:
            common = min(int(gas.time_bin[index].min()), int(dm.time_bin[active.dm_index].min()))
            gas.time_bin[index] = common
            dm.time_bin[active.dm_index] = common
        if self.timestep.limiter and self.timestep.individual:
            return self._limit_bins(ti_now, active)
        return np.zeros(0, dtype=np.int64)

    def _limit_bins(self, ti_now: int, active: ActiveSet) -> np.ndarray:
        """theory.md §7.4: (a) no active particle more than limiter_bins above a neighbour;
        (b) inactive neighbours far above an active particle are woken now (their indices returned)."""
        gas = self.gas
        limit = self.timestep.limiter_bins
        limited = self.solver.limited_bins(gas, gas.time_bin, limit, active.gas)
        gas.time_bin[active.gas_index] = limited[active.gas_index]
        candidates = self.solver.wake_candidates(gas, gas.time_bin, limit) & ~active.gas
        if not candidates.any():
            return np.zeros(0, dtype=np.int64)
        limited = self.solver.limited_bins(gas, gas.time_bin, limit, candidates)
        woken = np.flatnonzero(candidates & (limited < gas.time_bin))
        gas.time_bin[woken] = aligned_bin(limited[woken], ti_now)
        self.wakeups += woken.size
        return woken

    # -- stepping -------------------------------------------------------------
    def run(self, t_end: float, output_times=(), on_output: Callable[[Simulation, int], None] | None = None,
            on_step: Callable[[Simulation], None] | None = None, max_steps: int | None = None) -> bool:
        """Advance to ``t_end``, calling ``on_output(sim, index)`` exactly at each of ``output_times``
        (numbered in time order; a restored run continues the numbering).  Returns False if
        ``max_steps`` stopped it first."""
        if not self._initialised:
            self.initialise()
        tol = 1e-12 * max(1.0, abs(t_end))
        all_outputs = sorted(float(t) for t in output_times)
        pending = [(k, t) for k, t in enumerate(all_outputs) if k >= self.output_index]
        while pending and pending[0][1] <= self.time + tol:
            k, t = pending.pop(0)
            if abs(t - self.time) <= tol and on_output:
                on_output(self, k)
            self.output_index = k + 1
        targets = [t for _, t in pending if t < t_end - tol] + [t_end]
        if self.segment is not None and self.segment["t_stop"] < t_end - tol \
                and min(abs(t - self.segment["t_stop"]) for t in targets) > tol:
            # a restored run ends the segment it is in first, even if the new schedule lacks that time
            targets = sorted([*targets, self.segment["t_stop"]])
        for target in targets:
            if target <= self.time + tol:
                continue
            finished = self._run_segment(target, on_step, max_steps)
            if not finished:
                return False
            if pending and abs(self.time - pending[0][1]) <= tol:
                k, _t = pending.pop(0)
                if on_output:
                    on_output(self, k)
                self.output_index = k + 1
        return True

    def _begin_segment(self, t_stop: float) -> None:
        """Lay a fresh timeline from self.time to t_stop and start everyone's first step."""
        t0 = self.time
        tick = (t_stop - t0) / 2.0**MAX_BIN
        max_step = min(self.timestep.max_step, self.timestep.max_step_fraction * abs(t0)) if t0 != 0 else \
            self.timestep.max_step
        top_bin = MAX_BIN if not np.isfinite(max_step) else int(np.clip(np.floor(np.log2(max_step / tick)), 0, MAX_BIN))
        self.segment = {"t_begin": t0, "t_stop": t_stop, "tick": tick, "top_bin": top_bin, "ti_now": 0}
        gas, dm = self.gas, self.dm
        everyone = ActiveSet.everyone(len(gas), len(dm) if dm is not None else 0)
        self._choose_bins(0, tick, top_bin, everyone)
        if self._fast:
            gas.ti_begin_grav[:] = 0
            gravity_kicks(gas, everyone.gas_index, step_ticks(gas.grav_bin) * tick)
        for s, index in ((gas, everyone.gas_index), (dm, everyone.dm_index)):
            if s is not None:
                s.ti_begin[:] = 0
                a = s.acceleration_hydro if (self._fast and s is gas) else None
                start_steps(s, index, self.time, step_ticks(s.time_bin) * tick, a)

    def _run_segment(self, t_stop: float, on_step, max_steps) -> bool:
        """Integrate to t_stop on one timeline (resuming a restored one); False if stopped by max_steps."""
        if self.segment is None or self.segment["t_stop"] != t_stop:
            self._begin_segment(t_stop)
        seg = self.segment
        ti_end = 1 << MAX_BIN
        while seg["ti_now"] < ti_end:
            if max_steps is not None and self.step_count >= max_steps:
                return False
            wall = _time.perf_counter()
            ti_next = self._next_tick()
            t_new = seg["t_begin"] + ti_next * seg["tick"] if ti_next < ti_end else t_stop
            self._drift_to(t_new)
            active = select_active(self.gas, self.dm, ti_next, self._fast)
            self._step_forces(active, t_new)
            # the hydro solver reordered the gas: select its active particles again
            active = select_active(self.gas, None, ti_next, self._fast)._replace(dm=active.dm, dm_index=active.dm_index)
            self._close_steps(active)
            dt = t_new - self.time
            self.time = t_new
            seg["ti_now"] = ti_next
            self.step_count += 1
            if ti_next < ti_end:
                self._open_steps(active, ti_next, t_new)
            self.history.append(self._record(dt, _time.perf_counter() - wall, active.gas_index.size,
                                             active.dm_index.size))
            if ti_next >= ti_end:
                self.time = t_stop
                self.segment = None
            if on_step:
                on_step(self)
        self.segment = None
        return True

    def _next_tick(self) -> int:
        """The next sync point: the earliest step end of any particle (theory.md §7.3)."""
        return min(next_sync(s.ti_begin, s.time_bin) for s in (self.gas, self.dm) if s is not None)

    def _drift_to(self, t_new: float) -> None:
        """Drift everyone to ``t_new`` (theory.md §7.1), wrapping periodic gas positions into the box."""
        box = np.asarray(self.hydro.box_size, dtype=np.float64)[: self.hydro.dim] if self.hydro.periodic else None
        drift(self.gas, t_new - self.time, t_new, box)
        if self.dm is not None:
            drift(self.dm, t_new - self.time, t_new)

    def _step_forces(self, active: ActiveSet, t_new: float) -> None:
        """Gravity of the particles ending a gravity step, hydro of those ending a hydro step."""
        gas, seg = self.gas, self.segment
        if self.gravity is not None:
            self.gravity.compute(gas, self.dm, active.gas_grav, active.dm)
        if self._fast:
            # theory.md §7.5 [choice]: hydro sees v + a_grav (t - t_grav - dt_grav/2), the velocity
            # without the impulse offset of the gravity kicks.
            shift_by_gravity_offset(gas, +1, seg["t_begin"], seg["tick"], t_new)
            self.solver.compute(gas, active.gas, validate=False, time=t_new)
            shift_by_gravity_offset(gas, -1, seg["t_begin"], seg["tick"], t_new)
        else:
            self.solver.compute(gas, active.gas, validate=False, time=t_new)

    def _close_steps(self, active: ActiveSet) -> None:
        """Correct the active particles with their new forces (B5, B6); FAST: the closing gravity kick."""
        gas = self.gas
        if self._fast:
            finish_steps(gas, active.gas_index, gas.acceleration_hydro)
            grav = active.gas_grav_index
            gravity_kicks(gas, grav, step_ticks(gas.grav_bin[grav]) * self.segment["tick"])  # theory.md §7.5
        else:
            finish_steps(gas, active.gas_index)
        if self.dm is not None:
            finish_steps(self.dm, active.dm_index)
        update_alpha(gas.alpha_visc, gas.div_v, gas.soundspeed, gas.smoothing_length, gas.time_step,
                     self.hydro.viscosity, active.gas_index)

    def _open_steps(self, active: ActiveSet, ti_now: int, t_now: float) -> None:
        """New bins for the active particles (and those the limiter wakes), and their first half kicks."""
        gas, dm, seg = self.gas, self.dm, self.segment
        tick = seg["tick"]
        woken = self._choose_bins(ti_now, tick, seg["top_bin"], active)
        start = np.concatenate((active.gas_index, woken)) if woken.size else active.gas_index
        gas.ti_begin[start] = ti_now
        if self._fast:
            grav = active.gas_grav_index
            gas.ti_begin_grav[grav] = ti_now
            gravity_kicks(gas, grav, step_ticks(gas.grav_bin[grav]) * tick)  # opening kick
        start_steps(gas, start, t_now, step_ticks(gas.time_bin[start]) * tick,
                    gas.acceleration_hydro if self._fast else None)
        if dm is not None:
            dm.ti_begin[active.dm_index] = ti_now
            start_steps(dm, active.dm_index, t_now, step_ticks(dm.time_bin[active.dm_index]) * tick)

    # -- diagnostics ----------------------------------------------------------
    def energies(self) -> tuple[float, float, float]:
        """(kinetic, thermal, potential) energy in run units (predicted state for inactive particles).

        One compiled pass per species, summing in particle order (round-off ~1e-14 relative at
        10^4-10^5 particles; recorded every step in ``history``)."""
        kin, therm, pot = species_energies(self.gas.masses, self.gas.velocities, self.gas.potential,
                                           self.gas.internal_energy)
        if self.dm is not None:
            kin_dm, _, pot_dm = species_energies(self.dm.masses, self.dm.velocities, self.dm.potential, None)
            kin, pot = kin + kin_dm, pot + pot_dm
        return kin, therm, pot

    def _record(self, dt: float, wall: float, n_gas: int, n_dm: int) -> StepRecord:
        kin, therm, pot = self.energies()
        return StepRecord(self.step_count, self.time, dt, kin, therm, pot, wall, n_gas, n_dm)


class ActiveSet(NamedTuple):
    """The particles ending a step at one sync time, as masks and as index arrays: gas ending a
    (hydro) step, gas ending a gravity step (FAST; else the same as the first), dark matter."""

    gas: np.ndarray
    gas_index: np.ndarray
    gas_grav: np.ndarray
    gas_grav_index: np.ndarray
    dm: np.ndarray
    dm_index: np.ndarray

    @classmethod
    def everyone(cls, n_gas: int, n_dm: int) -> ActiveSet:
        gas, dm = np.ones(n_gas, dtype=np.bool_), np.ones(n_dm, dtype=np.bool_)
        return cls(gas, np.arange(n_gas), gas, np.arange(n_gas), dm, np.arange(n_dm))


def select_active(gas: ParticleSet, dm: ParticleSet | None, ti_now: int, fast: bool) -> ActiveSet:
    """The particles whose step ends at tick ``ti_now`` (theory.md §7.3)."""
    mask, index = active_particles(gas.ti_begin, gas.time_bin, ti_now)
    grav, grav_index = active_particles(gas.ti_begin_grav, gas.grav_bin, ti_now) if fast else (mask, index)
    dm_mask, dm_index = active_particles(dm.ti_begin, dm.time_bin, ti_now) if dm is not None else \
        (np.zeros(0, dtype=np.bool_), np.zeros(0, dtype=np.int64))
    return ActiveSet(mask, index, grav, grav_index, dm_mask, dm_index)


@nb.njit(cache=True)
def _energies(masses, velocities, potential, internal_energy, has_u):
    kin = 0.0
    pot = 0.0
    therm = 0.0
    for i in range(masses.size):
        v2 = velocities[i, 0] * velocities[i, 0] + velocities[i, 1] * velocities[i, 1] \
            + velocities[i, 2] * velocities[i, 2]
        kin += masses[i] * v2
        pot += masses[i] * potential[i]
        if has_u:
            therm += masses[i] * internal_energy[i]
    return 0.5 * kin, therm, 0.5 * pot


def species_energies(masses: np.ndarray, velocities: np.ndarray, potential: np.ndarray,
                     internal_energy: np.ndarray | None) -> tuple[float, float, float]:
    """(kinetic, thermal, potential) energy of one species in one pass (thermal 0 without u)."""
    has_u = internal_energy is not None
    kin, therm, pot = _energies(masses, velocities, potential, internal_energy if has_u else masses, has_u)
    return float(kin), float(therm), float(pot)
