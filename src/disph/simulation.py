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
from typing import Protocol

import numpy as np

from .hydro.engine import HydroConfig, HydroSolver
from .hydro.viscosity import update_alpha
from .particles import ParticleSet
from .timestepping.criteria import acceleration_timestep, courant_timestep, energy_timestep
from .timestepping.integrator import drift, finish_step, gravity_kick, start_step, total_acceleration
from .timestepping.timeline import MAX_BIN, aligned_bin, allowed_bin, bin_for_step, step_ticks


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
    def _wanted_steps(self, species: ParticleSet, is_gas: bool, part: str = "all") -> np.ndarray:
        """Steps wanted by the criteria of theory.md §7.2; ``part``: "all", "hydro" or "gravity"."""
        ts = self.timestep
        dt = np.full(len(species), ts.max_step)
        if is_gas and part in ("all", "hydro"):
            dt = np.minimum(dt, courant_timestep(species.smoothing_length, species.signal_velocity, ts.courant))
            dt = np.minimum(dt, energy_timestep(species.internal_energy, species.du_dt, ts.energy_factor))
        if self.gravity is not None and part in ("all", "gravity"):
            acc = species.acceleration_gravity if part == "gravity" else total_acceleration(species)
            dt = np.minimum(dt, acceleration_timestep(species.softening, acc, ts.acceleration_eta))
        return dt

    def _new_bins(self, species, mask, is_gas, part, tick, top_bin, ti_now, old_bins):
        dt = self._wanted_steps(species, is_gas, part)[mask]
        what = ("gas " if is_gas else "dark-matter ") + ("gravity time step" if part == "gravity" else "time step")
        b = np.minimum(bin_for_step(dt, tick, what).astype(np.int64), top_bin)
        if b.size and not self.timestep.individual:
            b[:] = b.min()
        return allowed_bin(b, old_bins[mask], ti_now) if ti_now > 0 else aligned_bin(b, ti_now)

    @property
    def _fast(self) -> bool:
        return self.timestep.fast and self.gravity is not None

    def _choose_bins(self, ti_now: int, tick: float, top_bin: int, gas_mask: np.ndarray,
                     dm_mask: np.ndarray | None, gas_grav_mask: np.ndarray | None = None) -> np.ndarray:
        """New bins for the particles in the masks; returns the gas particles woken by the limiter."""
        gas, dm = self.gas, self.dm
        if self._fast:
            gm = gas_mask if gas_grav_mask is None else gas_grav_mask
            gas.grav_bin[gm] = self._new_bins(gas, gm, True, "gravity", tick, top_bin, ti_now, gas.grav_bin)
            hydro = self._new_bins(gas, gas_mask, True, "hydro", tick, top_bin, ti_now, gas.time_bin)
            gas.time_bin[gas_mask] = np.minimum(hydro, gas.grav_bin[gas_mask])  # theory.md §7.5: hydro <= gravity
        else:
            gas.time_bin[gas_mask] = self._new_bins(gas, gas_mask, True, "all", tick, top_bin, ti_now, gas.time_bin)
        if dm is not None and dm_mask is not None:
            dm.time_bin[dm_mask] = self._new_bins(dm, dm_mask, False, "all", tick, top_bin, ti_now, dm.time_bin)
        if not self.timestep.individual and dm is not None and dm_mask is not None and gas_mask.any() \
                and dm_mask.any() and not self._fast:
            common = min(int(gas.time_bin[gas_mask].min()), int(dm.time_bin[dm_mask].min()))
            gas.time_bin[gas_mask] = common
            dm.time_bin[dm_mask] = common
        woken = np.zeros(len(gas), dtype=np.bool_)
        if self.timestep.limiter and self.timestep.individual:
            # theory.md §7.4: (a) no active particle more than limiter_bins above a neighbour;
            # (b) inactive neighbours far above an active particle are woken now.
            limit = self.timestep.limiter_bins
            limited = self.solver.limited_bins(gas, gas.time_bin, limit, gas_mask)
            gas.time_bin[gas_mask] = limited[gas_mask]
            candidates = self.solver.wake_candidates(gas, gas.time_bin, limit) & ~gas_mask
            if candidates.any():
                limited = self.solver.limited_bins(gas, gas.time_bin, limit, candidates)
                woken = candidates & (limited < gas.time_bin)
                gas.time_bin[woken] = aligned_bin(limited[woken], ti_now)
                self.wakeups += int(woken.sum())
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

    def _fast_velocity_offset(self, t0: float, tick: float, t_now: float) -> np.ndarray:
        gas = self.gas
        t_grav = t0 + gas.ti_begin_grav * tick
        dt_grav = step_ticks(gas.grav_bin) * tick
        return gas.acceleration_gravity * (t_now - t_grav - 0.5 * dt_grav)[:, None]

    def _begin_segment(self, t_stop: float) -> None:
        """Lay a fresh timeline from self.time to t_stop and start everyone's first step."""
        t0 = self.time
        tick = (t_stop - t0) / 2.0**MAX_BIN
        max_step = min(self.timestep.max_step, self.timestep.max_step_fraction * abs(t0)) if t0 != 0 else \
            self.timestep.max_step
        top_bin = MAX_BIN if not np.isfinite(max_step) else int(np.clip(np.floor(np.log2(max_step / tick)), 0, MAX_BIN))
        self.segment = {"t_begin": t0, "t_stop": t_stop, "tick": tick, "top_bin": top_bin, "ti_now": 0}
        gas, dm = self.gas, self.dm
        everyone_dm = np.ones(len(dm), dtype=np.bool_) if dm is not None else None
        everyone_gas = np.ones(len(gas), dtype=np.bool_)
        self._choose_bins(0, tick, top_bin, everyone_gas, everyone_dm)
        if self._fast:
            gas.ti_begin_grav[:] = 0
            gravity_kick(gas, everyone_gas, step_ticks(gas.grav_bin) * tick)
        for s in (gas, dm):
            if s is not None:
                s.ti_begin[:] = 0
                a = s.acceleration_hydro if (self._fast and s is gas) else None
                start_step(s, self.time, step_ticks(s.time_bin) * tick, np.ones(len(s), dtype=np.bool_), a)

    def _run_segment(self, t_stop: float, on_step, max_steps) -> bool:
        """Integrate to t_stop on one timeline (resuming a restored one); False if stopped by max_steps."""
        if self.segment is None or self.segment["t_stop"] != t_stop:
            self._begin_segment(t_stop)
        seg = self.segment
        t0, tick, top_bin = seg["t_begin"], seg["tick"], seg["top_bin"]
        ti_end = 1 << MAX_BIN
        gas, dm = self.gas, self.dm
        species = [s for s in (gas, dm) if s is not None]
        while seg["ti_now"] < ti_end:
            if max_steps is not None and self.step_count >= max_steps:
                return False
            wall = _time.perf_counter()
            ti_next = int(min((s.ti_begin + step_ticks(s.time_bin)).min() for s in species))
            t_new = t0 + ti_next * tick if ti_next < ti_end else t_stop
            for s in species:
                drift(s, t_new - self.time, t_new)
            if self.hydro.periodic:
                box = np.asarray(self.hydro.box_size)[: self.hydro.dim]
                gas.positions[:, : self.hydro.dim] %= box
            fast = self._fast
            gas_active = gas.ti_begin + step_ticks(gas.time_bin) == ti_next
            dm_active = dm.ti_begin + step_ticks(dm.time_bin) == ti_next if dm is not None else None
            gas_grav = gas.ti_begin_grav + step_ticks(gas.grav_bin) == ti_next if fast else gas_active
            if self.gravity is not None:
                self.gravity.compute(gas, dm, gas_grav, dm_active)
            # the hydro solver reorders the gas (all fields together): recompute its masks after
            if fast:
                # theory.md §7.5 [choice]: hydro sees v + a_grav (t - t_grav - dt_grav/2), the velocity
                # without the impulse offset of the gravity kicks.
                offset = self._fast_velocity_offset(t0, tick, t_new)
                gas.velocities += offset
                self.solver.compute(gas, gas_active, validate=False, time=t_new)
                gas.velocities -= self._fast_velocity_offset(t0, tick, t_new)
            else:
                self.solver.compute(gas, gas_active, validate=False, time=t_new)
            gas_active = gas.ti_begin + step_ticks(gas.time_bin) == ti_next
            if fast:
                gas_grav = gas.ti_begin_grav + step_ticks(gas.grav_bin) == ti_next
                finish_step(gas, gas_active, gas.acceleration_hydro)
                gravity_kick(gas, gas_grav, step_ticks(gas.grav_bin) * tick)  # closing kick, theory.md §7.5
            else:
                gas_grav = gas_active
                finish_step(gas, gas_active)
            if dm is not None:
                finish_step(dm, dm_active)
            update_alpha(gas.alpha_visc, gas.div_v, gas.soundspeed, gas.smoothing_length, gas.time_step,
                         self.hydro.viscosity, gas_active)
            dt = t_new - self.time
            self.time = t_new
            seg["ti_now"] = ti_next
            self.step_count += 1
            n_active_gas = int(gas_active.sum())
            n_active_dm = int(dm_active.sum()) if dm is not None else 0
            if ti_next < ti_end:
                woken = self._choose_bins(ti_next, tick, top_bin, gas_active, dm_active, gas_grav)
                gas_start = gas_active | woken
                gas.ti_begin[gas_start] = ti_next
                if fast:
                    gas.ti_begin_grav[gas_grav] = ti_next
                    gravity_kick(gas, gas_grav, step_ticks(gas.grav_bin) * tick)  # opening kick
                start_step(gas, t_new, step_ticks(gas.time_bin) * tick, gas_start,
                           gas.acceleration_hydro if fast else None)
                if dm is not None:
                    dm.ti_begin[dm_active] = ti_next
                    start_step(dm, t_new, step_ticks(dm.time_bin) * tick, dm_active)
            self.history.append(self._record(dt, _time.perf_counter() - wall, n_active_gas, n_active_dm))
            if ti_next >= ti_end:
                self.time = t_stop
                self.segment = None
            if on_step:
                on_step(self)
        self.segment = None
        return True

    # -- diagnostics ----------------------------------------------------------
    def energies(self) -> tuple[float, float, float]:
        """(kinetic, thermal, potential) energy in run units (predicted state for inactive particles)."""
        kin = 0.0
        pot = 0.0
        for s in (self.gas, self.dm):
            if s is None:
                continue
            kin += 0.5 * float(np.sum(s.masses * np.einsum("ij,ij->i", s.velocities, s.velocities)))
            pot += 0.5 * float(np.sum(s.masses * s.potential))
        therm = float(np.sum(self.gas.masses * self.gas.internal_energy))
        return kin, therm, pot

    def _record(self, dt: float, wall: float, n_gas: int, n_dm: int) -> StepRecord:
        kin, therm, pot = self.energies()
        return StepRecord(self.step_count, self.time, dt, kin, therm, pot, wall, n_gas, n_dm)
