"""The Santa Barbara cluster run (physics.md §8): ICs, the run to z = 0 in physical
coordinates with a vacuum boundary, snapshots at chosen redshifts, checkpoints.

Units: kpc, km/s, Msun (``disph.units.ASTRO_UNITS``); times are EdS cosmic times.
"""

from __future__ import annotations

import dataclasses
import json
import signal
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .gravity.solver import TreeGravity
from .hydro.conductivity import ConductivityParams
from .hydro.engine import HydroConfig
from .hydro.viscosity import ViscosityParams
from .ics import cosmology
from .ics.santa_barbara import make_santa_barbara_ics
from .io.checkpoint import load_checkpoint, save_checkpoint
from .io.snapshot import write_snapshot
from .neighbours import NeighbourSettings
from .particles import make_dark_matter, make_gas
from .simulation import Simulation, TimeSettings
from .units import ASTRO_UNITS

PAPER_REDSHIFTS = (3.0, 2.0, 1.0, 0.75, 0.70, 0.63, 0.52, 0.5)
"""Epochs of the seed paper's figures; every ~130 Myr from z = 0.12 to 0 is added by default."""


def default_output_redshifts(h: float = 0.5, late_spacing_myr: float = 130.0) -> list[float]:
    """The paper's epochs plus outputs every ``late_spacing_myr`` from z = 0.12 to z = 0."""
    t_from = float(cosmology.cosmic_time(0.12, h))
    t_to = float(cosmology.cosmic_time(0.0, h))
    myr = 1e6 * 3.15576e7 / ASTRO_UNITS.time_cgs  # internal time units per Myr
    late_times = np.arange(t_to, t_from - 1e-9, -late_spacing_myr * myr)[::-1]
    late = [max(0.0, float(cosmology.redshift_of_time(t, h))) for t in late_times]
    return sorted(set(PAPER_REDSHIFTS) | {round(z, 6) for z in late} | {0.0}, reverse=True)


@dataclass
class SantaBarbaraConfig:
    """Everything that defines one Santa Barbara run (keys of the [santa_barbara] TOML table).

    ``grid_size``: particles per dimension of the IC lattice (2 x ~0.52 N^3 particles in
    the sphere); ``scheme``: ``"ssph"`` or ``"disph"``; ``conductivity_alpha_max``: switch on
    artificial conductivity with this alpha_AC,max (None = off); ``peak_overdensity_z0``:
    smoothed linear overdensity of the central peak at z = 0 (physics.md §8.1: 1.31, i.e.
    0.0204 at z = 63); ``output_redshifts``: None = :func:`default_output_redshifts`;
    softenings in physical kpc (None = 20/10 kpc x 128/N), held fixed in physical units
    below ``softening_physical_below_z`` and fixed in comoving units above it (so that at
    z = 63 they stay below the particle spacing; set it to ``z_start`` for softenings
    physical throughout); ``max_step_fraction``: largest
    step as a fraction of cosmic time (physics.md §7.2); ``checkpoint_minutes``: wall time
    between checkpoints.
    """

    grid_size: int = 16
    seed: int = 2016
    scheme: str = "disph"
    conductivity_alpha_max: float | None = None
    z_start: float = 63.0
    z_end: float = 0.0
    peak_overdensity_z0: float | None = 1.31
    output_redshifts: list | None = None
    softening_dm: float | None = None
    softening_gas: float | None = None
    theta: float = 0.5
    courant: float = 0.15
    acceleration_eta: float = 0.025
    max_step_fraction: float = 0.02
    limiter: bool = True
    neighbours: float = 128.0
    neighbour_tolerance: float = 8.0
    softening_physical_below_z: float = 3.0
    checkpoint_minutes: float = 30.0
    output: str = "santa_barbara"

    def __post_init__(self):
        if self.scheme not in ("ssph", "disph"):
            raise ValueError(f"scheme must be 'ssph' or 'disph', got {self.scheme!r}")
        if self.z_end < 0 or self.z_end >= self.z_start:
            raise ValueError(f"need 0 <= z_end < z_start, got z_end={self.z_end}, z_start={self.z_start}")
        if self.output_redshifts is not None:
            z = [float(v) for v in self.output_redshifts]
            if any(b >= a for a, b in zip(z, z[1:])):
                raise ValueError(f"output_redshifts must be strictly decreasing, got {z}")
            if z and (z[0] > self.z_start or z[-1] < self.z_end):
                raise ValueError(f"output_redshifts must lie in [z_end, z_start] = [{self.z_end}, {self.z_start}]")

    @property
    def label(self) -> str:
        if self.conductivity_alpha_max is not None:
            return f"{self.scheme}_ac{self.conductivity_alpha_max:g}"
        return self.scheme


def _gas_fields(sim: Simulation, h: float, redshift: float) -> dict:
    gas = sim.gas
    temperature = ASTRO_UNITS.temperature_per_specific_energy(1.0, sim.hydro.gamma) * gas.mean_molecular_weight \
        * gas.internal_energy
    rho_mpc = gas.density * 1e9  # Msun/kpc^3 -> Msun/Mpc^3
    return {
        "positions": gas.positions, "velocities": gas.velocities, "masses": gas.masses, "particle_ids": gas.ids,
        "smoothing_length": gas.smoothing_length, "internal_energy": gas.internal_energy, "density": gas.density,
        "density_scheme": gas.density_scheme, "pressure": gas.pressure, "temperature": temperature,
        "entropy": np.log(temperature) - (2.0 / 3.0) * np.log(rho_mpc),  # seed Eq. 7
        "alpha_visc": gas.alpha_visc, "time_bin": gas.time_bin, "mean_molecular_weight": gas.mean_molecular_weight,
        "potential": gas.potential, "softening": gas.softening,
    }


def _dm_fields(sim: Simulation) -> dict:
    dm = sim.dm
    return {"positions": dm.positions, "velocities": dm.velocities, "masses": dm.masses, "particle_ids": dm.ids,
            "potential": dm.potential, "time_bin": dm.time_bin, "softening": dm.softening}


def softening_factor(redshift: float, physical_below_z: float) -> float:
    """Physical softening / its low-redshift value: (1 + z_p)/(1 + z) above z_p, 1 below."""
    return min(1.0, (1.0 + physical_below_z) / (1.0 + redshift))


def apply_softening(sim: Simulation, config: SantaBarbaraConfig, redshift: float) -> None:
    """Set every particle's softening for ``redshift`` (constant within a species)."""
    from .ics.santa_barbara import default_softening

    eps_dm, eps_gas = default_softening(config.grid_size) if (config.softening_dm is None or
                                                              config.softening_gas is None) else (None, None)
    eps_dm = config.softening_dm if config.softening_dm is not None else eps_dm
    eps_gas = config.softening_gas if config.softening_gas is not None else eps_gas
    factor = softening_factor(redshift, config.softening_physical_below_z)
    sim.gas.softening[:] = eps_gas * factor
    sim.dm.softening[:] = eps_dm * factor


def build_simulation(config: SantaBarbaraConfig) -> Simulation:
    """Make the ICs and the :class:`Simulation` of a Santa Barbara run."""
    ics = make_santa_barbara_ics(
        grid_size=config.grid_size, seed=config.seed, z_start=config.z_start, softening_dm=config.softening_dm,
        softening_gas=config.softening_gas, peak_overdensity_z0=config.peak_overdensity_z0,
    )
    gas = make_gas(ics.gas_positions, ics.gas_velocities, ics.gas_masses, ics.gas_internal_energy, ids=ics.gas_ids,
                   mean_molecular_weight=ics.gas_mean_molecular_weight, softening=ics.gas_softening,
                   alpha_visc=ViscosityParams().alpha_min)
    dm = make_dark_matter(ics.dm_positions, ics.dm_velocities, ics.dm_masses, ics.dm_softening, ids=ics.dm_ids)
    hydro = HydroConfig(
        scheme=config.scheme, dim=3, periodic=False,
        neighbours=NeighbourSettings(target=config.neighbours, tolerance=config.neighbour_tolerance),
        conductivity=ConductivityParams(enabled=config.conductivity_alpha_max is not None,
                                        alpha_max=config.conductivity_alpha_max or 1.0),
    )
    timestep = TimeSettings(courant=config.courant, acceleration_eta=config.acceleration_eta,
                            max_step_fraction=config.max_step_fraction, individual=True, limiter=config.limiter)
    gravity = TreeGravity(G=ASTRO_UNITS.gravitational_constant, theta=config.theta)
    sim = Simulation(gas, hydro, time=float(ics.time), dm=dm, gravity=gravity, timestep=timestep)
    apply_softening(sim, config, config.z_start)
    return sim


def run_santa_barbara(config: SantaBarbaraConfig, progress: bool = True, restart: bool = False,
                      max_steps: int | None = None) -> Path:
    """Run (or continue, with ``restart``) one Santa Barbara simulation; returns its output folder.

    Writes ``snapshot_NNNN.hdf5`` at the output redshifts, ``checkpoint.hdf5`` every
    ``checkpoint_minutes`` and on SIGINT/SIGTERM, and ``run.json`` with the energy budget
    and timings per step.
    """
    out = Path(config.output)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = out / "checkpoint.hdf5"
    h = 0.5
    if restart:
        sim, metadata = load_checkpoint(checkpoint)
        saved = metadata.get("config", {})
        config = SantaBarbaraConfig(**{**saved, "output": str(out)})
    else:
        sim = build_simulation(config)
    redshifts = config.output_redshifts if config.output_redshifts is not None else default_output_redshifts(h)
    redshifts = [z for z in redshifts if config.z_end <= z <= config.z_start]
    output_times = [float(cosmology.cosmic_time(z, h)) for z in redshifts]
    t_end = float(cosmology.cosmic_time(config.z_end, h))
    # Short segments keep the step ceiling (a fraction of cosmic time) current: about 25 per e-fold.
    t_start = float(cosmology.cosmic_time(config.z_start, h))
    grid = np.exp(np.arange(np.log(t_start), np.log(t_end), 0.04))[1:]
    segment_times = sorted(set(output_times) | set(float(t) for t in grid))
    output_index = {t: k for k, t in enumerate(output_times)}
    metadata = {"config": dataclasses.asdict(config), "code_version": __version__}
    cosmo = {"h": h, "Omega_m": 1.0, "Omega_b": 0.1, "Omega_lambda": 0.0}
    written = []

    def on_output(s: Simulation, index: int) -> None:
        t = segment_times[index]
        z = max(0.0, float(cosmology.redshift_of_time(s.time, h)))
        apply_softening(s, config, z)  # piecewise constant over each short segment
        if t not in output_index:
            return
        a = 1.0 / (1.0 + z)
        path = out / f"snapshot_{output_index[t]:04d}.hdf5"
        write_snapshot(path, time=s.time, redshift=z, scale_factor=a, gas=_gas_fields(s, h, z), dm=_dm_fields(s),
                       units=ASTRO_UNITS, cosmology=cosmo,
                       parameters={k: str(v) for k, v in dataclasses.asdict(config).items()},
                       scheme_name=config.label)
        written.append(path)

    stop = {"signal": None}

    def handler(signum, _frame):
        stop["signal"] = signum

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    bar = None
    if progress:
        from tqdm import tqdm

        z0 = float(cosmology.redshift_of_time(sim.time, h))
        bar = tqdm(total=round(z0 - config.z_end, 4), unit="dz", bar_format="{l_bar}{bar}| {postfix} [{elapsed}<{remaining}]")
    last_checkpoint = _time.perf_counter()
    wall_start = _time.perf_counter()

    class Interrupted(Exception):
        pass

    def on_step(s: Simulation) -> None:
        nonlocal last_checkpoint
        z = float(cosmology.redshift_of_time(s.time, h))
        if bar is not None:
            bar.n = round(bar.total - (z - config.z_end), 4)
            rate = s.step_count / max(_time.perf_counter() - wall_start, 1e-9)
            bar.set_postfix_str(f"z={z:.3f} step {s.step_count} ({rate:.1f}/s)")
        due = _time.perf_counter() - last_checkpoint > 60.0 * config.checkpoint_minutes
        if due or stop["signal"] is not None:
            save_checkpoint(checkpoint, s, metadata)
            last_checkpoint = _time.perf_counter()
        if stop["signal"] is not None:
            raise Interrupted

    try:
        finished = sim.run(t_end, segment_times, on_output=on_output, on_step=on_step, max_steps=max_steps)
    except Interrupted:
        finished = False
        print(f"stopped by signal {stop['signal']}; continue with --restart (checkpoint {checkpoint})")
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)
        if bar is not None:
            bar.close()
    save_checkpoint(checkpoint, sim, metadata)
    history = [dataclasses.asdict(r) for r in sim.history]
    (out / "run.json").write_text(json.dumps({
        "config": dataclasses.asdict(config), "finished": bool(finished), "steps": sim.step_count,
        "wall_seconds": sum(r["wall_seconds"] for r in history), "wakeups": sim.wakeups,
        "snapshots": sorted(str(p.name) for p in out.glob("snapshot_*.hdf5")), "history": history,
    }, indent=1))
    return out
