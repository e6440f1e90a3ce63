"""The Santa Barbara cluster run (theory.md §8): ICs, the run to z = 0 in physical
coordinates with a vacuum boundary, snapshots at chosen redshifts, checkpoints.

Units: kpc, km/s, Msun (``disph.units.ASTRO_UNITS``); times are EdS cosmic times.
"""

from __future__ import annotations

import dataclasses
import json
import time as _time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__, cosmology, thermo
from .constants import DEFAULT_H
from .gravity.solver import TreeGravity
from .hydro.conductivity import ConductivityParams
from .hydro.engine import HydroConfig
from .hydro.viscosity import ViscosityParams
from .ics.santa_barbara import (
    SB_DEFAULTS,
    default_softening,
    make_santa_barbara_ics,
    validate_grid_size,
)
from .interrupts import RunInterrupted, SignalStop, StopRequest
from .io.checkpoint import load_checkpoint, save_checkpoint
from .io.snapshot import write_snapshot
from .neighbours import NeighbourSettings
from .particles import make_dark_matter, make_gas
from .progress import ProgressBar
from .simulation import Simulation, TimeSettings
from .units import ASTRO_UNITS, MYR_PER_TIME_UNIT

PAPER_REDSHIFTS = (3.0, 2.0, 1.0, 0.75, 0.70, 0.63, 0.52, 0.5)
"""Epochs of the seed paper's figures; every ~130 Myr from z = 0.12 to 0 is added by default."""


def default_output_redshifts(h: float = DEFAULT_H, late_spacing_myr: float = 130.0) -> list[float]:
    """The paper's epochs plus outputs every ``late_spacing_myr`` from z = 0.12 to z = 0."""
    t_from = float(cosmology.cosmic_time(0.12, h))
    t_to = float(cosmology.cosmic_time(0.0, h))
    late_times = np.arange(t_to, t_from - 1e-9, -late_spacing_myr / MYR_PER_TIME_UNIT)[::-1]
    late = [max(0.0, float(cosmology.redshift_of_time(t, h))) for t in late_times]
    return sorted(set(PAPER_REDSHIFTS) | {round(z, 6) for z in late} | {0.0}, reverse=True)


@dataclass
class SantaBarbaraConfig:
    """Everything that defines one Santa Barbara run (keys of the [santa_barbara] TOML table).

    ``grid_size``: particles per dimension of the IC lattice (2 x ~0.52 N^3 particles in
    the sphere); ``scheme``: ``"ssph"`` or ``"disph"``; ``conductivity_alpha_max``: switch on
    artificial conductivity with this alpha_AC,max (None = off); ``peak_overdensity_z0``:
    smoothed linear overdensity of the central peak at z = 0 (theory.md §8.1: 1.31, i.e.
    0.0204 at z = 63; 2.35 sigma of the box's modes), or ``peak_height`` in sigma of the box's
    modes instead (3.0: a true 3 sigma peak; give one of the two); ``softening_grid_size``: take
    the softenings of this lattice's resolution (None = ``grid_size``) for the seed's mixed runs:
    more particles than the softening's lattice is high mass / low spatial resolution, fewer is
    low mass / high spatial resolution (seed §3.1, Table 1); IC defaults come from
    :data:`disph.ics.santa_barbara.SB_DEFAULTS`; ``output_redshifts``: None = :func:`default_output_redshifts`;
    softenings in physical kpc (None = 20/10 kpc x 128/N), held fixed in physical units
    below ``softening_physical_below_z`` and fixed in comoving units above it (so that at
    z = 63 they stay below the particle spacing; set it to ``z_start`` for softenings
    physical throughout); ``max_step_fraction``: largest
    step as a fraction of cosmic time (theory.md §7.2); ``fast``: separate gravity and hydro
    steps for the gas (FAST, Saitoh & Makino 2010, as the seed's SB runs, §3.2; theory.md §7.5);
    ``checkpoint_minutes``: wall time between checkpoints (besides the one written at every
    snapshot).  ``ics``: an IC file (disph, GADGET binary or GADGET/SWIFT HDF5, see
    :mod:`disph.io.initial_conditions`) to run instead of generating the ICs, read with
    ``ics_options`` (the [initial_conditions] keys); ``z_start`` and ``grid_size`` then come
    from the file.
    """

    grid_size: int = SB_DEFAULTS.grid_size
    seed: int = SB_DEFAULTS.seed
    scheme: str = "disph"
    conductivity_alpha_max: float | None = None
    z_start: float = SB_DEFAULTS.z_start
    z_end: float = 0.0
    peak_overdensity_z0: float | None = SB_DEFAULTS.peak_overdensity_z0
    peak_height: float | None = SB_DEFAULTS.peak_height
    softening_grid_size: int | None = None
    output_redshifts: list | None = None
    softening_dm: float | None = None
    softening_gas: float | None = None
    theta: float = 0.5
    courant: float = 0.15
    acceleration_eta: float = 0.025
    max_step_fraction: float = 0.02
    limiter: bool = True
    fast: bool = True
    neighbours: float = 128.0
    neighbour_tolerance: float = 8.0
    softening_physical_below_z: float = 3.0
    checkpoint_minutes: float = 10.0
    output: str = "santa_barbara"
    ics: str | None = None
    ics_options: dict = field(default_factory=dict)

    def __post_init__(self):
        _check_config_values(self)
        if self.scheme not in ("ssph", "disph"):
            raise ValueError(f"scheme must be 'ssph' or 'disph', got {self.scheme!r}")
        if self.z_end < 0 or self.z_end >= self.z_start:
            raise ValueError(f"need 0 <= z_end < z_start, got z_end={self.z_end}, z_start={self.z_start}")
        if self.softening_grid_size is not None:
            validate_grid_size(self.softening_grid_size, "softening_grid_size")
        if self.peak_overdensity_z0 is not None and self.peak_height is not None:
            raise ValueError(f"give one of peak_overdensity_z0 ({self.peak_overdensity_z0}) and peak_height "
                             f"({self.peak_height}), not both")
        if self.output_redshifts is not None:
            z = [float(v) for v in self.output_redshifts]
            if any(b >= a for a, b in zip(z, z[1:])):
                raise ValueError(f"output_redshifts must be strictly decreasing, got {z}")
            if z and (z[0] > self.z_start or z[-1] < self.z_end):
                raise ValueError(f"output_redshifts must lie in [z_end, z_start] = [{self.z_end}, {self.z_start}]")

    @property
    def label(self) -> str:
        label = self.scheme
        if self.conductivity_alpha_max is not None:
            label = f"{label}_ac{self.conductivity_alpha_max:g}"
        if self.softening_grid_size is not None and self.softening_grid_size != self.grid_size:
            label = f"{label}_eps{self.softening_grid_size}"  # mixed resolution
        return label


def _check_config_values(config: SantaBarbaraConfig) -> None:
    """Type and range of every field that has a spec in :data:`disph.config.PARAMETER_SPECS`."""
    from .config import PARAMETER_SPECS, check_table

    values = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    checked = check_table("santa_barbara", values, PARAMETER_SPECS["santa_barbara"], known_only=True)
    for name, value in checked.items():
        object.__setattr__(config, name, value)
    options = dict(config.ics_options or {})
    check_table("initial_conditions", options, PARAMETER_SPECS["initial_conditions"])


def _gas_fields(sim: Simulation, h: float, redshift: float) -> dict:
    gas = sim.gas
    temperature = thermo.temperature(gas.internal_energy, gas.mean_molecular_weight, sim.hydro.gamma)
    return {
        "positions": gas.positions, "velocities": gas.velocities, "masses": gas.masses, "particle_ids": gas.ids,
        "smoothing_length": gas.smoothing_length, "internal_energy": gas.internal_energy, "density": gas.density,
        "density_scheme": gas.density_scheme, "pressure": gas.pressure, "temperature": temperature,
        "entropy": thermo.entropy(temperature, gas.density),  # seed Eq. 7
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
    eps_dm, eps_gas = None, None
    if config.softening_dm is None or config.softening_gas is None:
        eps_dm, eps_gas = default_softening(config.softening_grid_size or config.grid_size)
    eps_dm = config.softening_dm if config.softening_dm is not None else eps_dm
    eps_gas = config.softening_gas if config.softening_gas is not None else eps_gas
    factor = softening_factor(redshift, config.softening_physical_below_z)
    sim.gas.softening[:] = eps_gas * factor
    sim.dm.softening[:] = eps_dm * factor


def initial_conditions_for(config: SantaBarbaraConfig):
    """The ICs of a run and its config made consistent with them: generated, or read from ``config.ics``.

    For a file, ``z_start`` becomes the file's redshift, ``grid_size`` the file's lattice (if
    it records an allowed one) and unset softenings the file's (largest per species); EdS with h = 0.5
    is required (the run's cosmic time assumes it).
    """
    if config.ics is None:
        ics = make_santa_barbara_ics(
            grid_size=config.grid_size, seed=config.seed, z_start=config.z_start, softening_dm=config.softening_dm,
            softening_gas=config.softening_gas, peak_overdensity_z0=config.peak_overdensity_z0,
            peak_height=config.peak_height,
        )
        return ics, config
    from .io.initial_conditions import load_initial_conditions

    options = {k: v for k, v in config.ics_options.items() if k not in ("file", "z_end", "output_redshifts")}
    ics = load_initial_conditions(config.ics, **options)
    if abs(ics.h - 0.5) > 1e-12 or abs(ics.Omega_m - 1.0) > 1e-6:
        raise ValueError(f"initial conditions {config.ics}: h = {ics.h}, Omega_m = {ics.Omega_m}; the run assumes "
                         "the Santa Barbara cosmology (Einstein-de Sitter, h = 0.5)")
    if ics.n_gas == 0:
        raise ValueError(f"initial conditions {config.ics}: no gas particles")
    if not config.z_end < ics.redshift:
        raise ValueError(f"initial conditions {config.ics} are at z = {ics.redshift:g}, not above z_end = "
                         f"{config.z_end:g}")
    eps_dm = config.softening_dm if config.softening_dm is not None else (
        float(ics.dm_softening.max()) if ics.n_dm else None)
    eps_gas = config.softening_gas if config.softening_gas is not None else float(ics.gas_softening.max())
    redshifts = config.output_redshifts
    if redshifts is not None:
        redshifts = [z for z in redshifts if z <= ics.redshift]
    from .config import PARAMETER_SPECS

    # the lattice only names the run here (softenings are set): keep the config's if the file's is no SB size
    lattice = ics.grid_size if PARAMETER_SPECS["santa_barbara"]["grid_size"].accepts(ics.grid_size) else None
    config = dataclasses.replace(config, z_start=float(ics.redshift), grid_size=lattice or config.grid_size,
                                 softening_dm=eps_dm, softening_gas=eps_gas, output_redshifts=redshifts)
    return ics, config


def build_simulation(config: SantaBarbaraConfig) -> Simulation:
    """Make (or read) the ICs and the :class:`Simulation` of a Santa Barbara run."""
    ics, config = initial_conditions_for(config)
    return simulation_from_ics(ics, config)


def simulation_from_ics(ics, config: SantaBarbaraConfig) -> Simulation:
    """The :class:`Simulation` of a Santa Barbara run from its InitialConditions."""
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
                            max_step_fraction=config.max_step_fraction, individual=True, limiter=config.limiter,
                            fast=config.fast)
    gravity = TreeGravity(G=ASTRO_UNITS.gravitational_constant, theta=config.theta)
    sim = Simulation(gas, hydro, time=float(ics.time), dm=dm, gravity=gravity, timestep=timestep)
    apply_softening(sim, config, config.z_start)
    return sim


def _write_text_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def run_santa_barbara(config: SantaBarbaraConfig, progress: bool = True, restart: bool = False,
                      max_steps: int | None = None) -> Path:
    """Run (or continue, with ``restart``) one Santa Barbara simulation; returns its output folder.

    Writes ``snapshot_NNNN.hdf5`` at the output redshifts, ``checkpoint.hdf5`` (atomically)
    after every snapshot, every ``checkpoint_minutes`` of wall time and on SIGINT/SIGTERM, and
    ``run.json`` with the energy budget and timings per step.  A signal raises
    :class:`RunInterrupted` once the checkpoint and run.json are written.
    """
    out = Path(config.output)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint = out / "checkpoint.hdf5"
    h = SB_DEFAULTS.h
    if restart:
        sim, metadata = load_checkpoint(checkpoint)
        saved = metadata.get("config", {})
        config = SantaBarbaraConfig(**{**saved, "output": str(out)})
    else:
        ics, config = initial_conditions_for(config)
        sim = simulation_from_ics(ics, config)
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
        write_checkpoint(s)

    bar = None
    if progress:
        t_first = sim.history[0].time if sim.history else sim.time
        bar = ProgressBar(t_first, t_end, lambda t: cosmology.redshift_of_time(t, h), sim.history)
    last_checkpoint = _time.perf_counter()

    def write_checkpoint(s: Simulation) -> None:
        nonlocal last_checkpoint
        save_checkpoint(checkpoint, s, metadata)
        last_checkpoint = _time.perf_counter()

    def on_step(s: Simulation) -> None:
        if bar is not None:
            bar.update(s.time, s.history[-1].wall_seconds)
        due = _time.perf_counter() - last_checkpoint > 60.0 * config.checkpoint_minutes
        if due or stop.requested:
            write_checkpoint(s)
        if stop.requested:
            raise StopRequest

    with SignalStop() as stop:
        try:
            finished = sim.run(t_end, segment_times, on_output=on_output, on_step=on_step, max_steps=max_steps)
        except StopRequest:
            finished = False
        finally:
            if bar is not None:
                bar.close()
    save_checkpoint(checkpoint, sim, metadata)
    history = [dataclasses.asdict(r) for r in sim.history]
    _write_text_atomically(out / "run.json", json.dumps({
        "config": dataclasses.asdict(config), "finished": bool(finished), "steps": sim.step_count,
        "wall_seconds": sum(r["wall_seconds"] for r in history), "wakeups": sim.wakeups,
        "snapshots": sorted(str(p.name) for p in out.glob("snapshot_*.hdf5")), "history": history,
    }, indent=1))
    if stop.requested and not finished:
        raise RunInterrupted(stop.signum, checkpoint)
    return out
