"""The Santa Barbara cluster run (theory.md §8): ICs, the run to z = 0 in physical
coordinates with a vacuum boundary, snapshots at chosen redshifts, checkpoints.

Units: kpc, km/s, Msun (``disph.units.ASTRO_UNITS``); times are EdS cosmic times.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import field
from pathlib import Path

import numpy as np

from . import cosmology, thermo
from .config import PARAMETER_SPECS, check_table, schema_dataclass
from .constants import DEFAULT_H
from .driver import RunPlan, in_id_order, resume, run
from .gravity.solver import TreeGravity
from .hydro.conductivity import ConductivityParams
from .hydro.engine import HydroConfig
from .hydro.schemes import disph as disph_scheme
from .hydro.schemes import ssph as ssph_scheme
from .hydro.viscosity import ViscosityParams
from .ics.santa_barbara import (
    SB_DEFAULTS,
    default_softening,
    make_santa_barbara_ics,
    validate_grid_size,
)
from .io.snapshot import write_snapshot
from .neighbours import DEFAULT_NEIGHBOURS, NeighbourSettings
from .parallel.launch import distribute
from .particles import make_dark_matter, make_gas
from .simulation import Simulation, TimeSettings
from .units import ASTRO_UNITS, MYR_PER_TIME_UNIT

RUN_KIND = "cosmological"

MAIN_JOB_SCHEMES = (ssph_scheme.NAME, disph_scheme.NAME)
"""The schemes of ``disph santa-barbara`` by default: the paper's comparison."""

PAPER_REDSHIFTS = (3.0, 2.0, 1.0, 0.75, 0.70, 0.63, 0.52, 0.5)
"""Epochs of the seed paper's figures; every ~130 Myr from z = 0.12 to 0 is added by default."""


def default_output_redshifts(h: float = DEFAULT_H, late_spacing_myr: float = 130.0) -> list[float]:
    """The paper's epochs plus outputs every ``late_spacing_myr`` from z = 0.12 to z = 0."""
    t_from = float(cosmology.cosmic_time(0.12, h))
    t_to = float(cosmology.cosmic_time(0.0, h))
    late_times = np.arange(t_to, t_from - 1e-9, -late_spacing_myr / MYR_PER_TIME_UNIT)[::-1]
    late = [max(0.0, float(cosmology.redshift_of_time(t, h))) for t in late_times]
    return sorted(set(PAPER_REDSHIFTS) | {round(z, 6) for z in late} | {0.0}, reverse=True)


@schema_dataclass("santa_barbara")
class SantaBarbaraConfig:
    """Everything that defines one Santa Barbara run: the keys of the [santa_barbara] TOML table
    (fields, defaults, units and ranges: :data:`disph.config.PARAMETER_SPECS`, listed in
    docs/parameters.md), then ``ics_options``, the [initial_conditions] keys that read ``ics``.

    Softenings are in physical kpc, held fixed in physical units below
    ``softening_physical_below_z`` and fixed in comoving units above it (so that at z = 63 they
    stay below the particle spacing); ``softening_grid_size`` takes the softenings of that
    lattice's resolution for the seed's mixed runs (seed §3.1, Table 1).  With ``ics``,
    ``z_start`` and ``grid_size`` come from the file.
    """

    ics_options: dict = field(default_factory=dict)

    def __post_init__(self):
        _check_config_values(self)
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


def _output_schedule(config: SantaBarbaraConfig, h: float) -> tuple[list[float], list[float], float]:
    """Snapshot times, further synchronisation points and the end time (cosmic time, run units)."""
    redshifts = config.output_redshifts if config.output_redshifts is not None else default_output_redshifts(h)
    redshifts = [z for z in redshifts if config.z_end <= z <= config.z_start]
    output_times = [float(cosmology.cosmic_time(z, h)) for z in redshifts]
    t_end = float(cosmology.cosmic_time(config.z_end, h))
    t_start = float(cosmology.cosmic_time(config.z_start, h))
    grid = np.exp(np.arange(np.log(t_start), np.log(t_end), segment_log_length(config.max_step_fraction)))[1:]
    return output_times, [float(t) for t in grid], t_end


# Longest synchronisation segment, Delta ln t: short segments keep the step ceiling f t current
# (it is evaluated at each segment's start) and the softening schedule close to continuous.
_LONGEST_SEGMENT = 0.04


def segment_log_length(max_step_fraction: float) -> float:
    """Delta ln t of the synchronisation grid for the step ceiling Delta t <= f t (theory.md §7.2).

    Steps are power-of-two fractions of a segment (theory.md §7.3), so a segment of Delta ln t =
    0.04 (Delta t = 0.0408 t) allowed at most a quarter segment, 0.0102 t: half the ceiling of
    f = 0.02.  A segment of two ceilings, t_stop = t_start (1 + 2 f (1 - 1e-6)), makes the largest
    bin (half a segment) the ceiling itself; it is used while it is no longer than 0.04, about 25
    segments per e-fold (f <= 0.0204), else 0.04 (the largest bin is then below the ceiling).
    """
    return min(float(np.log1p(2.0 * max_step_fraction * (1.0 - 1e-6))), _LONGEST_SEGMENT)


def santa_barbara_plan(config: SantaBarbaraConfig) -> RunPlan:
    """The driver's plan of a Santa Barbara run (``config`` made consistent with its ICs): comoving
    outputs at the output redshifts, the softening schedule at every synchronisation point."""
    h = SB_DEFAULTS.h
    output_times, sync_times, t_end = _output_schedule(config, h)
    cosmo = {"h": h, "Omega_m": 1.0, "Omega_b": 0.1, "Omega_lambda": 0.0}
    flat_parameters = {k: str(v) for k, v in dataclasses.asdict(config).items()}

    def redshift(t: float) -> float:
        return max(0.0, float(cosmology.redshift_of_time(t, h)))

    def write(s: Simulation, path: Path) -> None:
        z = redshift(s.time)
        gas, dm = in_id_order(_gas_fields(s, h, z)), in_id_order(_dm_fields(s))
        write_snapshot(path, time=s.time, redshift=z, scale_factor=1.0 / (1.0 + z), gas=gas, dm=dm,
                       units=ASTRO_UNITS, cosmology=cosmo, parameters=flat_parameters,
                       scheme_name=config.label)

    return RunPlan(
        output=Path(config.output), t_end=t_end, output_times=output_times, sync_times=sync_times,
        write_snapshot=write, metadata={"kind": RUN_KIND, "parameters": dataclasses.asdict(config)},
        on_sync=lambda s: apply_softening(s, config, redshift(s.time)),  # piecewise constant over each segment
        redshift_of_time=lambda t: cosmology.redshift_of_time(t, h), checkpoint_minutes=config.checkpoint_minutes,
        summary={"label": config.label, "scheme": config.scheme},
    )


def restored_run(output, comm=None) -> tuple[Simulation, SantaBarbaraConfig]:
    """The Simulation and the config stored in the checkpoint of the Santa Barbara run in ``output``
    (with ``comm``, several MPI ranks: this rank's share, see :func:`disph.driver.resume`)."""
    sim, metadata = resume(output, comm)
    if "kind" not in metadata and "config" in metadata:  # a checkpoint written before the one driver
        metadata = {"kind": RUN_KIND, "parameters": metadata["config"]}
    if metadata.get("kind") != RUN_KIND:
        raise ValueError(f"--restart: the checkpoint in {output} is not one of a cosmological run "
                         f"(kind {metadata.get('kind')!r})")
    return sim, SantaBarbaraConfig(**{**metadata["parameters"], "output": str(output)})


def run_santa_barbara(config: SantaBarbaraConfig, progress: bool = True, restart: bool = False,
                      max_steps: int | None = None, comm=None, check_memory: bool = True,
                      z_end: float | None = None) -> Path:
    """Run (or continue, with ``restart``) one Santa Barbara simulation; returns its output folder.

    :func:`disph.driver.run` writes ``snapshot_NNNN.hdf5`` at the output redshifts,
    ``checkpoint.hdf5`` (atomically) after every snapshot, every ``checkpoint_minutes`` of wall
    time and on SIGINT/SIGTERM, and ``run.json`` with the energy budget and timings per step.
    A signal raises :class:`RunInterrupted` once the checkpoint and run.json are written.
    ``comm``: the MPI communicator of a run over several ranks (every rank makes or reads the same
    ICs and keeps its share; :func:`disph.parallel.launch.distribute`), None for one process.
    ``check_memory``: see :func:`disph.driver.run`.
    ``z_end``: with ``restart``, a new final redshift below the checkpoint's (the other parameters
    stay the checkpoint's).  A finished run is extended, as if it had been started with this
    ``z_end``: the synchronisation grid runs from ``z_start`` and the snapshots keep their numbers.
    """
    if restart:
        sim, config = restored_run(config.output, comm)
        if z_end is not None and z_end != config.z_end:
            config = extended_config(config, sim, z_end)
        plan = santa_barbara_plan(config)
        if _finished(sim, plan):
            if comm is None or comm.rank == 0:
                print(f"{config.output}: the run is finished (z = {config.z_end:g}, {sim.step_count} steps): "
                      "nothing to continue, nothing rewritten")
            return Path(config.output)
    else:
        ics, config = initial_conditions_for(config)
        sim = simulation_from_ics(ics, config)
        if comm is not None and comm.size > 1:
            sim = distribute(sim, comm)
        plan = santa_barbara_plan(config)
    return run(plan, sim, progress=progress, max_steps=max_steps, check_memory=check_memory)


def extended_config(config: SantaBarbaraConfig, sim: Simulation, z_end: float) -> SantaBarbaraConfig:
    """``config`` (a restored run's) with the final redshift ``z_end``, which must lie below the
    redshift the checkpoint ``sim`` is at (a run cannot be shortened to an epoch it has passed)."""
    z_now = max(0.0, float(cosmology.redshift_of_time(sim.time, SB_DEFAULTS.h)))
    if not z_end < z_now - 1e-9 * max(1.0, z_now):
        raise ValueError(f"--restart --z-end {z_end:g}: the checkpoint in {config.output} is at z = {z_now:.6g}; "
                         "a new z_end must lie below it (start a new run in another --output for an earlier end)")
    return dataclasses.replace(config, z_end=float(z_end))


def _finished(sim: Simulation, plan: RunPlan) -> bool:
    """True when a restored run reached its end time and its run.json says it finished (a run
    stopped by a signal after its last step has not written that yet: it is continued, which
    writes it)."""
    if sim.segment is not None or sim.time < plan.t_end - 1e-12 * max(1.0, abs(plan.t_end)):
        return False
    try:
        return bool(json.loads((Path(plan.output) / "run.json").read_text())["summary"]["finished"])
    except (OSError, ValueError, KeyError):
        return False


def config_from_run_parameters(params) -> SantaBarbaraConfig:
    """The run of an IC file (``disph run --ics``) from :class:`disph.config.RunParameters`: the file's
    particles from its redshift to ``z_end``, vacuum boundary, tree gravity."""
    ic = params.initial_conditions
    conductivity = params.conductivity_params()
    neighbours = params.neighbours
    return SantaBarbaraConfig(
        scheme=params.hydro.scheme, courant=params.time.courant, acceleration_eta=params.time.acceleration_eta,
        limiter=params.time.limiter, theta=params.gravity.theta, output=params.output.directory,
        conductivity_alpha_max=conductivity.alpha_max if conductivity.enabled else None,
        neighbours=float(neighbours.get("target", DEFAULT_NEIGHBOURS[3][0])),
        neighbour_tolerance=float(neighbours.get("tolerance", DEFAULT_NEIGHBOURS[3][1])),
        checkpoint_minutes=params.output.checkpoint_minutes, z_end=ic.z_end, output_redshifts=ic.output_redshifts,
        ics=ic.file, ics_options=ic.reader_options(),
    )
