"""The one run driver: output schedule, snapshots, checkpoints, restarts, progress, signals, run.json.

A kind of run (a built-in test problem, :mod:`disph.runner`; the Santa Barbara job or an IC
file, :mod:`disph.cosmological_run`) builds its :class:`~disph.simulation.Simulation` and a
:class:`RunPlan`: when to stop, when to write snapshots, how a snapshot is written, and an
optional hook called at every synchronisation point (e.g. the softening schedule).
:func:`run` does the rest, for every kind alike:

* ``snapshot_NNNN.hdf5`` at the output times (written by the plan's writer, atomically);
* ``checkpoint.hdf5`` (atomically) after every snapshot, every ``checkpoint_minutes`` of wall
  time, at the end, and on SIGINT/SIGTERM, which then raise :class:`RunInterrupted`
  (exit status 128 + the signal number);
* ``run.json``: the parameters, a summary (steps, wall time, energy error, finished) and the
  step history.

A restart (:func:`resume`) reads the checkpoint, whose ``metadata`` holds the run's parameters,
so the kind can rebuild its plan, and continues to the same result, bit for bit.  A checkpoint
written by another code version is refused (nothing is overwritten).

Across MPI ranks (``sim`` a :class:`~disph.parallel.DistributedSimulation`) the same files are
written, by rank 0, from every rank's particles gathered in ID order
(:class:`~disph.parallel.io.RunRanks`): one snapshot file and one checkpoint whatever the number
of ranks, and a checkpoint restarts on any number of ranks.  Every rank reaches each output and
checkpoint at the same step (one timeline); a checkpoint due on one rank's clock, or a signal
received by one rank, is acted on by all at the end of the same step.
"""

from __future__ import annotations

import dataclasses
import json
import time as _time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .interrupts import RunInterrupted, SignalStop, StopRequest
from .io.checkpoint import load_checkpoint, load_metadata, save_checkpoint
from .memory import InsufficientMemory, memory_shortfall, ranks_on_this_machine
from .parallel.io import RunRanks
from .simulation import Simulation

CHECKPOINT_NAME = "checkpoint.hdf5"


@dataclass
class RunPlan:
    """What a kind of run supplies to :func:`run`.

    ``output``: the run's folder; ``t_end``: end time (run units); ``output_times``: snapshot
    times, increasing (run units; ``snapshot_k`` is written at ``output_times[k]``);
    ``write_snapshot(sim, path)``: writes one snapshot; ``metadata``: JSON-able parameters
    (kept in the checkpoint, from which a restart rebuilds the plan, and in run.json);
    ``sync_times``: further synchronisation points without a snapshot; ``on_sync(sim)``: called
    at every synchronisation point (snapshots included) before the snapshot is written;
    ``redshift_of_time``: cosmic time -> z for cosmological runs (None: not cosmological; it
    selects the progress bar); ``checkpoint_minutes``: wall time between checkpoints;
    ``summary``: extra entries of run.json's summary.
    """

    output: Path
    t_end: float
    output_times: Sequence[float]
    write_snapshot: Callable[[Simulation, Path], None]
    metadata: dict
    sync_times: Sequence[float] = ()
    on_sync: Callable[[Simulation], None] | None = None
    redshift_of_time: Callable[[float], float] | None = None
    checkpoint_minutes: float = 10.0
    summary: dict = field(default_factory=dict)

    @property
    def checkpoint(self) -> Path:
        return Path(self.output) / CHECKPOINT_NAME


def in_id_order(fields: dict) -> dict:
    """The snapshot fields of one species (``particle_ids`` among them) with every row sorted by ID.

    Snapshot writers pass their fields through this, so that a snapshot holds the same rows in
    the same order whatever the particle order in memory (the tree's, which changes) and
    whatever the number of MPI ranks that ran it."""
    order = np.argsort(fields["particle_ids"], kind="stable")
    if np.all(order == np.arange(order.size)):
        return fields
    return {name: np.asarray(values)[order] for name, values in fields.items()}


def resume(output, comm=None) -> tuple[Simulation, dict]:
    """The Simulation stored in ``output``/checkpoint.hdf5 and the run's metadata; with ``comm`` (MPI,
    several ranks) this rank's share of it as a DistributedSimulation (collective), whatever the
    number of ranks that wrote it.  Raises ValueError for a checkpoint of another code version."""
    path = Path(output) / CHECKPOINT_NAME
    if not path.exists():
        raise ValueError(f"--restart: no checkpoint {path} (nothing to continue)")
    written_by = load_run_metadata(output).get("code_version")
    if written_by is not None and written_by != __version__:
        raise ValueError(f"--restart: {path} was written by disph {written_by}, this is disph {__version__}; "
                         f"continue it with disph {written_by} (a run continues bit for bit only on the code "
                         "that started it)")
    sim, metadata = load_checkpoint(path)
    if comm is not None and comm.size > 1:
        from .parallel.launch import distribute

        sim = distribute(sim, comm)
    return sim, metadata


def load_run_metadata(output) -> dict:
    """The run's metadata (parameters, kind, code version) in ``output``/checkpoint.hdf5, its particles not read."""
    path = Path(output) / CHECKPOINT_NAME
    if not path.exists():
        raise ValueError(f"--restart: no checkpoint {path} (nothing to continue)")
    return load_metadata(path)


def checkpoint_kind(output) -> str | None:
    """The kind of run (the ``kind`` of its metadata) whose checkpoint is in ``output``."""
    return metadata_kind(load_run_metadata(output))


def metadata_kind(metadata: dict) -> str | None:
    """The kind of run of checkpoint ``metadata`` (a checkpoint written before the one driver has
    ``config`` and no ``kind``: a cosmological run)."""
    return metadata.get("kind", "cosmological" if "config" in metadata else None)


def _check_memory(sim: Simulation, ranks: RunRanks) -> None:
    """Raise on every rank if any rank's projected memory exceeds its machine's share (collective)."""
    local = len(sim.gas) + (len(sim.dm) if sim.dm is not None else 0)
    total = int(ranks.comm.allreduce(np.array([local], dtype=np.int64))[0])
    reason = memory_shortfall(local, total, gathers=ranks.writes_files and not ranks.serial,
                              ranks_here=ranks_on_this_machine() if not ranks.serial else 1)
    (short,) = ranks.largest(int(reason is not None))
    if short:
        raise InsufficientMemory(reason or "another rank's projected memory exceeds what its machine has "
                                 "available (its message names the figures)")


class _TimeBar:
    """A terminal bar over run time (non-cosmological runs), with the step count."""

    def __init__(self, t_start: float, t_end: float):
        from tqdm import tqdm

        self._bar = tqdm(total=t_end, initial=t_start, unit="t",
                         bar_format="{l_bar}{bar}| t={n:.4g}/{total:.4g} [{elapsed}<{remaining}] {postfix}")

    def update(self, sim: Simulation) -> None:
        self._bar.n = sim.time
        self._bar.set_postfix_str(f"step {sim.step_count}")

    def close(self) -> None:
        self._bar.close()


class _CosmicBar:
    """:class:`disph.progress.ProgressBar` (expected steps, z, ETA) fed from the run."""

    def __init__(self, sim: Simulation, t_end: float, redshift_of_time):
        from .progress import ProgressBar

        t_first = sim.history[0].time if sim.history else sim.time
        self._bar = ProgressBar(t_first, t_end, redshift_of_time, sim.history)

    def update(self, sim: Simulation) -> None:
        self._bar.update(sim.time, sim.history[-1].wall_seconds)

    def close(self) -> None:
        self._bar.close()


def _progress_bar(plan: RunPlan, sim: Simulation):
    if plan.redshift_of_time is not None:
        return _CosmicBar(sim, plan.t_end, plan.redshift_of_time)
    return _TimeBar(sim.time, plan.t_end)


def _write_text_atomically(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


class _Outputs:
    """The output schedule of one run: snapshots and synchronisation points, and the checkpoint cadence."""

    def __init__(self, plan: RunPlan, ranks: RunRanks):
        self.plan = plan
        self.ranks = ranks
        self.times = sorted(set(float(t) for t in plan.output_times) | set(float(t) for t in plan.sync_times))
        self.snapshot_index = {float(t): k for k, t in enumerate(plan.output_times)}
        self.metadata = {**plan.metadata, "code_version": __version__}
        self.last_checkpoint = _time.perf_counter()

    def on_writer(self, write: Callable[[], None]) -> None:
        """``write()`` on the rank that writes files; a failure there raises on every rank (collective)."""
        error = None
        if self.ranks.writes_files:
            try:
                write()
            except Exception as exc:  # raised again, on every rank, just below
                error = exc
        self.ranks.agree(error)

    def save_checkpoint(self, sim: Simulation, gathered: tuple[Simulation | None] | None = None) -> Simulation | None:
        """The checkpoint (collective).  ``gathered``: ``(whole,)``, the result of
        ``ranks.gathered(sim)`` at this step (else it is gathered here).  Returns the gathered run
        (``sim`` itself in one process, None on the ranks that do not write)."""
        (whole,) = (self.ranks.gathered(sim),) if gathered is None else gathered
        self.on_writer(lambda: save_checkpoint(self.plan.checkpoint, whole, self.metadata))
        self.last_checkpoint = _time.perf_counter()
        return whole

    def checkpoint_due(self) -> bool:
        """True when the wall time since the last checkpoint passed ``checkpoint_minutes`` (this rank's clock)."""
        return _time.perf_counter() - self.last_checkpoint > 60.0 * self.plan.checkpoint_minutes

    def on_output(self, sim: Simulation, index: int) -> None:
        """Called by :meth:`Simulation.run` at every synchronisation point (on every rank at the same step)."""
        if self.plan.on_sync is not None:
            self.plan.on_sync(sim)
        k = self.snapshot_index.get(self.times[index])
        if k is None:
            return
        whole = self.ranks.gathered(sim)  # every rank's particles, on the rank that writes
        self.on_writer(lambda: self.plan.write_snapshot(whole, Path(self.plan.output) / f"snapshot_{k:04d}.hdf5"))
        self.save_checkpoint(sim, (whole,))


def _write_run_json(plan: RunPlan, sim: Simulation, finished: bool) -> None:
    history = [dataclasses.asdict(r) for r in sim.history]
    e0, e1 = sim.history[0].total_energy, sim.history[-1].total_energy
    summary = {
        **plan.summary, "particles": len(sim.gas) + (len(sim.dm) if sim.dm is not None else 0),
        "steps": sim.step_count, "wall_seconds": sum(r["wall_seconds"] for r in history),
        "relative_energy_error": abs(e1 - e0) / abs(e0) if e0 != 0 else abs(e1 - e0),
        "wakeups": sim.wakeups, "finished": bool(finished), "code_version": __version__,
        "snapshots": sorted(p.name for p in Path(plan.output).glob("snapshot_*.hdf5")),
    }
    text = json.dumps({"summary": summary, "parameters": plan.metadata, "history": history}, indent=1)
    _write_text_atomically(Path(plan.output) / "run.json", text)


def run(plan: RunPlan, sim: Simulation, progress: bool = True, max_steps: int | None = None,
        check_memory: bool = True) -> Path:
    """Run ``sim`` (fresh, or restored by :func:`resume`) to ``plan.t_end``; returns the output folder.

    ``max_steps``: stop (with a checkpoint) once the run has taken this many steps in all.
    A signal raises :class:`RunInterrupted` once the checkpoint and run.json are written.
    ``check_memory``: first raise :class:`~disph.memory.InsufficientMemory` (on every rank) if the
    run's projected resident memory (:mod:`disph.memory`) exceeds what the machine has available.
    """
    ranks = RunRanks(getattr(sim, "comm", None))
    if check_memory:
        _check_memory(sim, ranks)
    # one timeline: every rank must stop at the same outputs (else the ranks' collectives part ways)
    ranks.check_same("run parameters (end time, output times, output folder, parameters)",
                     (plan.metadata, plan.t_end, list(plan.output_times), list(plan.sync_times), max_steps))
    out = Path(plan.output)
    out.mkdir(parents=True, exist_ok=True)
    outputs = _Outputs(plan, ranks)
    bar = _progress_bar(plan, sim) if progress and ranks.writes_files else None

    def on_step(s: Simulation) -> None:
        if bar is not None:
            bar.update(s)
        # one decision for all ranks, at this step: a checkpoint due on any rank's clock, a signal to any rank
        signum, due = ranks.largest(stop.signum or 0, outputs.checkpoint_due())
        if due or signum:
            outputs.save_checkpoint(s)
        if signum:
            raise StopRequest

    with SignalStop() as stop:
        try:
            finished = sim.run(plan.t_end, outputs.times, on_output=outputs.on_output, on_step=on_step,
                               max_steps=max_steps)
        except StopRequest:
            finished = False
        finally:
            if bar is not None:
                bar.close()
        # still under the handler: a signal now waits for these files (a finished run then exits 0)
        whole = outputs.save_checkpoint(sim)
        outputs.on_writer(lambda: _write_run_json(plan, whole, finished))
        (signum,) = ranks.largest(stop.signum or 0)
    if signum and not finished:
        raise RunInterrupted(signum, plan.checkpoint)
    return out
