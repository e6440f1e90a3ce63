"""Checkpoints: the complete state of a :class:`~disph.simulation.Simulation`, written atomically.

A checkpoint holds every particle field of every species, the run loop's scalars
(time, step count, the current timeline segment), the step history, the hydro,
time-step and gravity settings, and a free ``metadata`` dict (JSON) that drivers
use for what they need to continue (output times, end time, output folder...).
Restoring and continuing reproduces an uninterrupted run bit for bit.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..gravity.solver import TreeGravity
from ..hydro.conductivity import ConductivityParams
from ..hydro.engine import HydroConfig
from ..hydro.viscosity import ViscosityParams
from ..neighbours import NeighbourSettings
from ..particles import DM_FIELDS, GAS_FIELDS, ParticleSet
from ..simulation import Simulation, StepRecord, TimeSettings

FORMAT_VERSION = 1


def _jsonable(obj):
    if isinstance(obj, float) and not np.isfinite(obj):
        return {"__float__": repr(obj)}
    if isinstance(obj, dict):
        return {k: _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def _unjson(obj):
    if isinstance(obj, dict):
        if set(obj) == {"__float__"}:
            return float(obj["__float__"])
        return {k: _unjson(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_unjson(v) for v in obj]
    return obj


def save_checkpoint(path, sim: Simulation, metadata: dict | None = None) -> Path:
    """Write ``sim`` to ``path`` (temporary file, then rename); return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    state = {
        "time": sim.time, "step_count": sim.step_count, "wakeups": sim.wakeups, "output_index": sim.output_index,
        "segment": sim.segment, "initialised": sim._initialised,
    }
    config = {
        "hydro": dataclasses.asdict(sim.hydro),
        "timestep": dataclasses.asdict(sim.timestep),
        "gravity": dataclasses.asdict(sim.gravity) if sim.gravity is not None else None,
    }
    try:
        with h5py.File(tmp, "w") as f:
            f.attrs["format_version"] = FORMAT_VERSION
            f.attrs["code_version"] = __version__
            f.attrs["state"] = json.dumps(_jsonable(state))
            f.attrs["config"] = json.dumps(_jsonable(config))
            f.attrs["metadata"] = json.dumps(_jsonable(metadata or {}))
            for name, species in (("gas", sim.gas), ("dm", sim.dm)):
                if species is None:
                    continue
                group = f.create_group(name)
                for field, array in species.arrays.items():
                    group.create_dataset(field, data=array)
            if sim.gravity is not None and hasattr(sim.gravity, "tree_state"):
                tree_group = f.create_group("gravity_tree")  # the kept tree, so a restart walks the same one
                for name, array in sim.gravity.tree_state(sim.gas, sim.dm).items():
                    tree_group.create_dataset(name, data=array)
            tree = sim.solver.tree_state()
            if tree is not None:  # the kept hydro tree: the run continues on it as the saved one would
                group = f.create_group("hydro_tree")
                for field, array in tree.items():
                    group.create_dataset(field, data=array)
            history = f.create_group("history")
            for field in dataclasses.fields(StepRecord):
                history.create_dataset(field.name, data=np.array([getattr(r, field.name) for r in sim.history]))
            f.flush()
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _particles(group, schema, path) -> ParticleSet:
    missing = sorted(set(schema) - set(group))
    if missing:
        raise ValueError(f"checkpoint {path}: group {group.name} lacks field(s) {missing}")
    return ParticleSet(schema=schema, arrays={k: np.array(group[k]) for k in schema})


def load_metadata(path) -> dict:
    """The driver metadata stored in the checkpoint ``path`` (its particles are not read)."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"checkpoint {path} does not exist")
    with h5py.File(path, "r") as f:
        return _unjson(json.loads(f.attrs["metadata"]))


def load_checkpoint(path) -> tuple[Simulation, dict]:
    """Rebuild the :class:`Simulation` stored in ``path``; returns it and the driver metadata."""
    path = Path(path)
    if not path.exists():
        raise ValueError(f"checkpoint {path} does not exist")
    with h5py.File(path, "r") as f:
        if int(f.attrs.get("format_version", -1)) != FORMAT_VERSION:
            raise ValueError(f"checkpoint {path}: unsupported format version {f.attrs.get('format_version')}")
        state = _unjson(json.loads(f.attrs["state"]))
        config = _unjson(json.loads(f.attrs["config"]))
        metadata = _unjson(json.loads(f.attrs["metadata"]))
        gas = _particles(f["gas"], GAS_FIELDS, path)
        dm = _particles(f["dm"], DM_FIELDS, path) if "dm" in f else None
        tree_state = {k: np.array(v) for k, v in f["gravity_tree"].items()} if "gravity_tree" in f else {}
        tree = {k: np.array(v) for k, v in f["hydro_tree"].items()} if "hydro_tree" in f else None
        history_group = f["history"]
        columns = {k: np.array(history_group[k]) for k in history_group}
    hydro = dict(config["hydro"])
    hydro["neighbours"] = NeighbourSettings(**hydro["neighbours"])
    hydro["viscosity"] = ViscosityParams(**hydro["viscosity"])
    hydro["conductivity"] = ConductivityParams(**hydro["conductivity"])
    hydro["box_size"] = tuple(hydro["box_size"])
    gravity = TreeGravity(**config["gravity"]) if config["gravity"] is not None else None
    sim = Simulation(gas, HydroConfig(**hydro), time=state["time"], dm=dm, gravity=gravity,
                     timestep=TimeSettings(**config["timestep"]))
    if gravity is not None and tree_state:
        gravity.restore_tree_state(tree_state, gas, dm)
    sim.step_count = state["step_count"]
    sim.wakeups = state["wakeups"]
    sim.output_index = state["output_index"]
    sim.segment = state["segment"]
    sim._initialised = state["initialised"]
    if tree is not None:
        sim.solver.restore_tree_state(sim.gas, tree)
    if sim._initialised and sim.segment is None:
        # saved between segments: the next segment starts with the limiter, which reuses the
        # neighbour lists of the last (all-particle) force computation
        sim.solver.restore_lists(sim.gas)
    n = len(next(iter(columns.values()))) if columns else 0
    sim.history = [StepRecord(**{k: v[i].item() for k, v in columns.items()}) for i in range(n)]
    return sim, metadata
