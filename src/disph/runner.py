"""Wiring of built-in problems, the run loop and snapshot output (used by the CLI)."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np

from . import __version__, thermo
from .config import RunParameters
from .hydro.engine import HydroConfig
from .ics.problems import PROBLEMS, Problem
from .interrupts import RunInterrupted, SignalStop, StopRequest
from .io.checkpoint import save_checkpoint
from .io.snapshot import write_snapshot
from .simulation import Simulation, TimeSettings
from .units import DIMENSIONLESS_UNITS


def make_problem(params: RunParameters) -> Problem:
    name = params.problem.name
    if name not in PROBLEMS:
        raise ValueError(f"unknown problem {name!r}; choose one of {sorted(PROBLEMS)}")
    if params.problem.resolution is None:
        return PROBLEMS[name](gamma=params.hydro.gamma)
    return PROBLEMS[name](params.problem.resolution, gamma=params.hydro.gamma)


def gas_snapshot_fields(sim: Simulation) -> dict:
    """Internal gas fields written to snapshots."""
    gas = sim.gas
    gamma = sim.hydro.gamma
    dim = sim.hydro.dim
    return {
        "positions": gas.positions[:, :dim],
        "velocities": gas.velocities[:, :dim],
        "masses": gas.masses,
        "particle_ids": gas.ids,
        "smoothing_length": gas.smoothing_length,
        "internal_energy": gas.internal_energy,
        "density": gas.density,
        "density_scheme": gas.density_scheme,
        "pressure": gas.pressure,
        "alpha_visc": gas.alpha_visc,
        "mean_molecular_weight": gas.mean_molecular_weight,
        # dimensionless runs: "temperature" is (gamma - 1) mu u (k_B / m_p = 1 units, theory.md §11.8)
        "temperature": thermo.temperature(gas.internal_energy, gas.mean_molecular_weight, gamma, units=None),
        "potential": gas.potential,
        "time_bin": gas.time_bin,
    }


def run_problem(params: RunParameters, progress: bool = True) -> Path:
    """Run a built-in problem with ``params``; write snapshots and a JSON log; return the output folder.

    SIGINT/SIGTERM end the run after the current step with a checkpoint and :class:`RunInterrupted`.
    """
    problem = make_problem(params)
    out = Path(params.output.directory)
    out.mkdir(parents=True, exist_ok=True)
    config = HydroConfig(
        scheme=params.hydro.scheme, kernel=params.hydro.kernel, dim=problem.dim, gamma=problem.gamma,
        periodic=problem.periodic, box_size=problem.box_size, neighbours=params.neighbour_settings(problem.dim),
        viscosity=params.viscosity_params(), conductivity=params.conductivity_params(),
    )
    t_end = params.time.t_end if params.time.t_end is not None else problem.t_end
    gravity = None
    if problem.gravitational_constant > 0:
        from .gravity.solver import TreeGravity

        gravity = TreeGravity(G=problem.gravitational_constant, theta=params.gravity.theta,
                              quadrupole=params.gravity.quadrupole)
    individual = params.time.individual if params.time.individual is not None else gravity is not None
    timestep = TimeSettings(courant=params.time.courant, energy_factor=params.time.energy_factor,
                            acceleration_eta=params.time.acceleration_eta, individual=individual,
                            limiter=params.time.limiter, fast=params.time.fast)
    sim = Simulation(problem.gas, config, gravity=gravity, timestep=timestep)
    n_out = max(params.output.snapshots, 1)
    times = np.linspace(0.0, t_end, n_out) if n_out > 1 else np.array([t_end])
    flat_parameters = {"problem": problem.name, "scheme": config.scheme, "resolution": str(params.problem.resolution),
                       "t_end": repr(t_end), "courant": repr(params.time.courant)}

    def on_output(s: Simulation, index: int) -> None:
        write_snapshot(
            out / f"snapshot_{index:04d}.hdf5", time=s.time, redshift=0.0, scale_factor=1.0,
            gas=gas_snapshot_fields(s), dm={}, units=DIMENSIONLESS_UNITS, cosmology=None,
            parameters=flat_parameters, scheme_name=config.scheme, kernel_name=config.kernel, gamma=config.gamma,
            box_size=problem.box_size + (0.0,) * (3 - len(problem.box_size)) if problem.periodic else None,
            dimension=problem.dim, self_gravity=gravity is not None,
        )

    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=t_end, unit="t",
                   bar_format="{l_bar}{bar}| t={n:.4g}/{total:.4g} [{elapsed}<{remaining}] {postfix}")

    def on_step(s: Simulation) -> None:
        if bar is not None:
            bar.n = s.time
            bar.set_postfix_str(f"step {s.step_count}")

    def on_step_or_stop(s: Simulation) -> None:
        on_step(s)
        if stop.requested:
            raise StopRequest

    wall = time.perf_counter()
    with SignalStop() as stop:
        try:
            sim.run(t_end, output_times=times, on_output=on_output, on_step=on_step_or_stop)
        except StopRequest:
            pass
        finally:
            if bar is not None:
                bar.close()
    history = [{"step": r.step, "time": r.time, "dt": r.dt, "kinetic": r.kinetic_energy, "thermal": r.thermal_energy,
                "potential": r.potential_energy, "wall_s": r.wall_seconds} for r in sim.history]
    e0, e1 = sim.history[0].total_energy, sim.history[-1].total_energy
    summary = {"problem": problem.name, "scheme": config.scheme, "particles": len(sim.gas), "steps": sim.step_count,
               "wall_seconds": time.perf_counter() - wall, "relative_energy_error": abs(e1 - e0) / abs(e0),
               "code_version": __version__}
    summary["finished"] = not stop.requested
    (out / "run.json").write_text(json.dumps({"summary": summary, "history": history}, indent=1))
    if stop.requested:
        checkpoint = save_checkpoint(out / "checkpoint.hdf5", sim, {"parameters": dataclasses.asdict(params)})
        raise RunInterrupted(stop.signum, checkpoint, hint="the state at the stop is kept there and in run.json")
    return out
