"""Built-in test problems as runs of :mod:`disph.driver`: the problem's ICs and physics settings
from :class:`~disph.config.RunParameters`, snapshots evenly spaced in time (dimensionless units)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from . import driver, thermo
from .config import RunParameters, parameters_from_dict
from .hydro.engine import HydroConfig
from .ics import problems
from .ics.problems import Problem
from .io.snapshot import write_snapshot
from .parallel.launch import distribute
from .simulation import Simulation, TimeSettings
from .units import DIMENSIONLESS_UNITS

RUN_KIND = "problem"


def make_problem(params: RunParameters) -> Problem:
    """The ICs of ``params.problem`` (name from the problem registry)."""
    build = problems.get(params.problem.name)
    if params.problem.resolution is None:
        return build(gamma=params.hydro.gamma)
    return build(params.problem.resolution, gamma=params.hydro.gamma)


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


def simulation_for_problem(problem: Problem, params: RunParameters) -> Simulation:
    """The :class:`Simulation` of a built-in problem: its ICs, box and gravity, the run's settings."""
    config = HydroConfig(
        scheme=params.hydro.scheme, kernel=params.hydro.kernel, dim=problem.dim, gamma=problem.gamma,
        periodic=problem.periodic, box_size=problem.box_size, neighbours=params.neighbour_settings(problem.dim),
        viscosity=params.viscosity_params(), conductivity=params.conductivity_params(),
    )
    gravity = None
    if problem.gravitational_constant > 0:
        from .gravity.solver import TreeGravity

        gravity = TreeGravity(G=problem.gravitational_constant, theta=params.gravity.theta,
                              quadrupole=params.gravity.quadrupole)
    individual = params.time.individual if params.time.individual is not None else gravity is not None
    timestep = TimeSettings(courant=params.time.courant, energy_factor=params.time.energy_factor,
                            acceleration_eta=params.time.acceleration_eta, individual=individual,
                            limiter=params.time.limiter, fast=params.time.fast)
    return Simulation(problem.gas, config, gravity=gravity, timestep=timestep)


def problem_plan(params: RunParameters, sim: Simulation) -> driver.RunPlan:
    """The output schedule and snapshot writer of a built-in problem (``params.time.t_end`` set)."""
    t_end = params.time.t_end
    n_out = max(params.output.snapshots, 1)
    times = np.linspace(0.0, t_end, n_out) if n_out > 1 else np.array([t_end])
    hydro = sim.hydro
    flat_parameters = {"problem": params.problem.name, "scheme": hydro.scheme,
                       "resolution": str(params.problem.resolution), "t_end": repr(t_end),
                       "courant": repr(params.time.courant)}
    box = hydro.box_size + (0.0,) * (3 - len(hydro.box_size)) if hydro.periodic else None

    def write(s: Simulation, path: Path) -> None:
        gas = driver.in_id_order(gas_snapshot_fields(s))
        write_snapshot(path, time=s.time, redshift=0.0, scale_factor=1.0, gas=gas, dm={},
                       units=DIMENSIONLESS_UNITS, cosmology=None, parameters=flat_parameters,
                       scheme_name=hydro.scheme, kernel_name=hydro.kernel, gamma=hydro.gamma, box_size=box,
                       dimension=hydro.dim, self_gravity=s.gravity is not None)

    return driver.RunPlan(
        output=Path(params.output.directory), t_end=t_end, output_times=[float(t) for t in times],
        write_snapshot=write, metadata={"kind": RUN_KIND, "parameters": dataclasses.asdict(params)},
        checkpoint_minutes=params.output.checkpoint_minutes,
        summary={"problem": params.problem.name, "scheme": hydro.scheme},
    )


def run_problem(params: RunParameters, progress: bool = True, restart: bool = False,
                max_steps: int | None = None, comm=None, expect_problem: str | None = None,
                check_memory: bool = True) -> Path:
    """Run a built-in problem with ``params`` (or continue it from its checkpoint with ``restart``:
    the parameters are the checkpoint's, the output folder ``params.output.directory``); write
    snapshots, checkpoints and run.json; return the output folder.

    ``comm``: the MPI communicator of a run over several ranks (:mod:`disph.parallel`), None for
    one process.  ``expect_problem``: with ``restart``, the problem the caller named; a checkpoint
    of another problem is then refused.  ``check_memory``: see :func:`disph.driver.run`.
    SIGINT/SIGTERM end the run after the current step with a checkpoint and :class:`RunInterrupted`.
    """
    if restart:
        directory = params.output.directory
        checkpoint = f"{directory}/{driver.CHECKPOINT_NAME}"
        saved = driver.load_run_metadata(directory)
        kind = driver.metadata_kind(saved)
        if kind != RUN_KIND:
            raise ValueError(f"--restart: {checkpoint} is not a checkpoint of a built-in problem (kind {kind!r}; an "
                             "IC-file run continues with --ics FILE --restart)")
        saved_problem = saved["parameters"]["problem"]["name"]
        if expect_problem is not None and expect_problem != saved_problem:
            raise ValueError(f"--restart: {checkpoint} is a checkpoint of problem {saved_problem!r}, not "
                             f"{expect_problem!r}; give another --output, or drop the problem to continue it")
        sim, metadata = driver.resume(directory, comm)
        params = parameters_from_dict(metadata["parameters"], source=checkpoint)
        params.output = dataclasses.replace(params.output, directory=directory)
    else:
        problem = make_problem(params)
        t_end = params.time.t_end if params.time.t_end is not None else problem.t_end
        params = dataclasses.replace(params, time=dataclasses.replace(params.time, t_end=t_end))
        sim = simulation_for_problem(problem, params)
        if comm is not None and comm.size > 1:
            sim = distribute(sim, comm)
    return driver.run(problem_plan(params, sim), sim, progress=progress, max_steps=max_steps,
                      check_memory=check_memory)
