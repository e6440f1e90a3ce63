"""SPH across domains: :class:`~disph.hydro.engine.HydroSolver` run on a rank's particles
plus ghosts.

One :meth:`DistributedHydroSolver.compute` (all ranks together):

1. **neighbour ghosts**: the particles j of other ranks within margin x max(H_i, H_j) of a
   local active particle i (the pairs of the force pass, r < max(H_i, H_j)), periodic
   images included; H is the larger of a particle's current and reference supports (the
   engine drifts H from the reference) and the margin covers the smoothing-length solve;
2. **their neighbours**: for the ghosts that are active on their own rank, every particle
   of other ranks within margin x H_j of them (their density pass), not sent already;
3. the engine on local + both layers, with the local active particles **and the active
   ghosts** active: the ghosts' density-pass results (density, pressure, force state,
   Balsara factor, alpha, H) are computed here from the same neighbours, with the same
   state, as on their own rank, so they are current when the force pass reads them;
4. if a local active particle or an active ghost solved an H beyond the reach its ghosts
   were chosen for, every rank repeats from its particles as given (the engine ran on a
   copy) with a margin 1.5 x larger, until settled (all ranks agree by a reduction).

The active ghosts' density is thus computed twice (here and at home) and their forces
here are discarded: a hook between the engine's two passes, where the ghosts' density
results could be received from their owners instead, would save layer 2 and that work.

Time-step limiter: :meth:`limited_bins` reads the ghosts' current bins; inactive particles
of other ranks that a local active particle may have to wake are flagged here and sent
back to their owner (:meth:`wake_candidates`), which limits them against all their
neighbours, imported for that purpose.
"""

from __future__ import annotations

import sys

import numpy as np

from ..hydro.engine import HydroConfig, HydroSolver
from ..particles import ParticleSet
from .comm import SerialCommunicator
from .ghosts import GhostExchange, positions_of
from .rows import concatenate, subset

GHOST_MARGIN = 1.5
"""First reach of the ghosts in units of a particle's support: the drift between
evaluations changes H by at most e^(0.7/3) = 1.26 in 3D (the clamp of the engine's
prediction) and a solve moves it little more; a larger change costs one repeat."""

_MAX_ATTEMPTS = 8
_LIMITER_FIELDS = ("ids", "positions", "smoothing_length", "time_bin")
_OUTER_FIELDS = ("ids", "positions", "velocities", "masses", "internal_energy", "smoothing_length")
"""What the second ghost layer carries: the inputs of the active ghosts' density sums and
smoothing-length solve (its other fields stay zero: the engine neither predicts nor reads
them for results that are kept)."""


def agree_on_failure(comm: SerialCommunicator, error: Exception | None) -> None:
    """Collective: raise on every rank if any rank failed (its own error where it has one), so
    that no rank waits forever for one that stopped."""
    if error is not None:  # said before the reduction, so an abort by another rank cannot swallow it
        print(f"rank {comm.rank}: {type(error).__name__}: {error}", file=sys.stderr, flush=True)
    failed = np.zeros(comm.size)
    failed[comm.rank] = error is not None
    failed = comm.allreduce(failed)
    if error is not None:
        raise error
    if failed.any():
        ranks = ", ".join(str(r) for r in np.flatnonzero(failed))
        raise RuntimeError(f"rank(s) {ranks} failed (their message is in their output); stopping this rank too")


def _concatenate_arrays(first: dict, second: dict) -> dict:
    return {k: np.concatenate([v, second[k]]) for k, v in first.items()}


def _start_support(h: np.ndarray, h_reference: np.ndarray) -> np.ndarray:
    return np.maximum(h, h_reference)


class DistributedHydroSolver:
    """The interface of :class:`~disph.hydro.engine.HydroSolver` for one rank's share of the gas.

    ``attempts`` / ``ghost_counts``: exchanges per compute; per compute, the ghosts of the two
    layers and the active ghosts among them."""

    def __init__(self, config: HydroConfig, comm: SerialCommunicator):
        self.config = config
        self.comm = comm
        self.engine = HydroSolver(config)
        self._limiter_engine = HydroSolver(config)
        # each compute sees a new local + ghost set: a new tree every step (no kept tree yet)
        self.engine.keep_tree = self._limiter_engine.keep_tree = False
        args = (comm, config.dim, config.periodic, config.box_size, config.leaf_size)
        self._near = GhostExchange(*args)
        self._outer = GhostExchange(*args)
        self._limiter_ghosts = GhostExchange(*args)
        self.attempts: list[int] = []
        self.ghost_counts: list[tuple[int, int]] = []
        self._combined = None
        self._wake = None

    def validate(self, gas: ParticleSet) -> None:
        """The engine's input checks on this rank's particles; raises on every rank if any fails."""
        error = None
        try:
            if len(gas):
                self.engine.validate(gas)
        except ValueError as exc:
            error = exc
        agree_on_failure(self.comm, error)

    def _first_guess(self, gas: ParticleSet, active: np.ndarray, start_h: np.ndarray) -> np.ndarray:
        """Supports solved on this rank's particles alone, for particles that have none yet: an
        overestimate near domain edges (missing neighbours), so a safe first reach and guess.
        (One rank thus starts the solve where one process does not: runs from initial
        conditions without H agree across rank counts to the solver's tolerance only.)"""
        probe = gas.copy()
        if len(probe):
            HydroSolver(self.config).compute(probe, active, validate=False)
        guess = probe.smoothing_length[positions_of(probe.ids, gas.ids)] if len(probe) else start_h
        return np.where(start_h > 0, start_h, guess)

    def _exchange(self, gas: ParticleSet, active: np.ndarray, margin: float):
        """Steps 1-2: both ghost layers (all fields), the active flags of the whole set and the
        reach each active ghost's neighbours were chosen for."""
        reach = margin * self._base
        near = self._near.gather(gas, active, np.where(active, reach, 0.0), reach)
        near_active = self._near.refresh(gas.ids, active.astype(np.int8)) > 0
        near_reach = margin * self._near.refresh(gas.ids, self._base)  # their owner's starting support
        outer = self._outer.gather(gas, near_active, near_reach, None, _OUTER_FIELDS, around=near["positions"],
                                   exclude=self._near)
        ghosts = _concatenate_arrays(near, outer)
        # ghosts never evaluated yet (first step) get a placeholder support: the engine's solver
        # wants every H positive, and an inactive ghost's H enters no density sum
        unset = ~(ghosts["smoothing_length"] > 0)
        ghosts["smoothing_length"][unset] = float(reach.max()) if reach.size else 1.0
        flags = np.concatenate([active, near_active, np.zeros(len(outer["ids"]), dtype=np.bool_)])
        return ghosts, flags, near_reach[near_active], near["ids"][near_active]

    def _run_engine(self, gas: ParticleSet, ghosts: dict, flags: np.ndarray, time) -> ParticleSet:
        """The engine on gas + ghosts with ``flags`` active; returns the combined set (in the
        engine's order) and stores where gas's particles went.  The active ghosts' forces are
        discarded, so only a non-finite force on a local particle is an error."""
        combined = concatenate(gas, ghosts)
        error = None
        try:
            if len(combined):
                self.engine.compute(combined, flags, validate=False, time=time)
        except FloatingPointError as exc:
            error = exc
        except ValueError as exc:
            error = exc
            combined = None
        if combined is not None:
            self._local_index = np.flatnonzero(np.isin(combined.ids, gas.ids))
            if isinstance(error, FloatingPointError):
                error = self._local_force_error(combined, gas, flags)
        agree_on_failure(self.comm, error)
        return combined

    def _local_force_error(self, combined: ParticleSet, gas: ParticleSet, flags: np.ndarray):
        local = combined.ids[self._local_index]
        active_ids = gas.ids[flags[: len(gas)]]
        index = self._local_index[np.isin(local, active_ids)]
        bad = ~(np.isfinite(combined.du_dt[index]) & np.isfinite(combined.acceleration_hydro[index]).all(axis=1))
        if not bad.any():
            return None
        i = int(index[np.flatnonzero(bad)[0]])
        return FloatingPointError(f"non-finite hydro force on gas particle id {combined.ids[i]} (rank "
                                  f"{self.comm.rank}): h={combined.smoothing_length[i]:g}, "
                                  f"rho={combined.density[i]:g}, u={combined.internal_energy[i]:g}")

    def compute(self, gas: ParticleSet, active: np.ndarray | None = None, validate: bool = True,
                time: float | None = None) -> None:
        """As :meth:`HydroSolver.compute` for this rank's particles (collective); ``gas`` is
        replaced in place by its particles in the engine's order."""
        active = np.ones(len(gas), dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        if validate:
            self.validate(gas)
        unset = active & ~(gas.smoothing_length > 0)
        if unset.any():  # the same first guess for a particle at home and as a ghost elsewhere
            gas.smoothing_length[unset] = self._first_guess(gas, active, gas.smoothing_length)[unset]
        self._base = _start_support(gas.smoothing_length, gas.smoothing_length_reference)
        margin = GHOST_MARGIN
        for attempt in range(1, _MAX_ATTEMPTS + 1):  # noqa: B007 (recorded after the loop)
            reach = margin * self._base
            ghosts, flags, ghost_reach, ghost_ids = self._exchange(gas, active, margin)
            combined = self._run_engine(gas, ghosts, flags, time)
            local = self._local_index
            before = positions_of(gas.ids, combined.ids[local])  # the engine works on a copy: gas is as given
            covered = np.all((combined.smoothing_length[local] <= reach[before]) | ~active[before])
            at = positions_of(combined.ids, ghost_ids)
            covered &= bool(np.all(combined.smoothing_length[at] <= ghost_reach))
            if bool(self.comm.allreduce(np.array([covered], dtype=np.int64), "min")[0]):
                break
            margin *= 1.5
        else:
            raise RuntimeError(f"the smoothing lengths did not settle within {_MAX_ATTEMPTS} ghost exchanges "
                               f"(reach {margin:g} x H); check the initial conditions")
        self.attempts.append(attempt)
        self.ghost_counts.append((len(self._near.received_ids), len(self._outer.received_ids), len(ghost_ids)))
        self._combined = combined
        self._near_index = positions_of(combined.ids, self._near.received_ids)
        self._outer_index = positions_of(combined.ids, self._outer.received_ids)
        active_ids = gas.ids[active]
        gas.arrays = subset(combined, local).arrays
        self._active = np.isin(gas.ids, active_ids)
        self._wake = None

    def restore_lists(self, gas: ParticleSet) -> None:
        """As :meth:`HydroSolver.restore_lists` (collective): the ghosts of a compute with every
        particle active, at the current positions and supports, and the engine's tree and lists
        over local + ghosts, computing nothing.  A run restored from a checkpoint between two
        timeline segments calls the limiter (:meth:`limited_bins`) before its first compute;
        the limiter takes minima over neighbours, so any ghost set that holds them all gives the
        bins of the uninterrupted run."""
        active = np.ones(len(gas), dtype=np.bool_)
        self._base = _start_support(gas.smoothing_length, gas.smoothing_length_reference)
        ghosts, _flags, _reach, _ids = self._exchange(gas, active, GHOST_MARGIN)
        combined = concatenate(gas, ghosts)
        if len(combined):
            self.engine.restore_lists(combined)
        self._local_index = np.flatnonzero(np.isin(combined.ids, gas.ids))
        self._combined = combined
        self._near_index = positions_of(combined.ids, self._near.received_ids)
        self._outer_index = positions_of(combined.ids, self._outer.received_ids)
        gas.arrays = subset(combined, self._local_index).arrays
        self._active = np.ones(len(gas), dtype=np.bool_)
        self._wake = None

    def _combined_bins(self, gas: ParticleSet, time_bin: np.ndarray) -> np.ndarray:
        """Bins of local + ghosts in the combined order, the ghosts' read from their owners."""
        bins = np.empty(len(self._combined), dtype=np.int64)
        time_bin = np.asarray(time_bin, dtype=np.int64)
        bins[self._local_index] = time_bin
        bins[self._near_index] = self._near.refresh(gas.ids, time_bin)
        bins[self._outer_index] = self._outer.refresh(gas.ids, time_bin)
        return bins

    def limited_bins(self, gas: ParticleSet, time_bin: np.ndarray, limit: int,
                     flag: np.ndarray | None = None) -> np.ndarray:
        """As :meth:`HydroSolver.limited_bins`.  Collective for flags within the last compute's
        active particles; the limits of the wake candidates were found by :meth:`wake_candidates`."""
        flag = np.ones(len(gas), dtype=np.bool_) if flag is None else np.asarray(flag, dtype=np.bool_)
        if (flag & ~self._active).any():
            if self._wake is None or not (np.array_equal(flag, self._wake[0])
                                          and np.array_equal(time_bin, self._wake[1])):
                raise RuntimeError("limited_bins of inactive particles needs the wake_candidates call just before")
            return self._wake[2]
        bins = self._combined_bins(gas, time_bin)
        if not len(self._combined):
            return np.asarray(time_bin, dtype=np.int64).copy()
        flags = np.zeros(len(self._combined), dtype=np.bool_)
        flags[self._local_index] = flag
        return self.engine.limited_bins(self._combined, bins, limit, flags)[self._local_index]

    def wake_candidates(self, gas: ParticleSet, time_bin: np.ndarray, limit: int) -> np.ndarray:
        """As :meth:`HydroSolver.wake_candidates`, counting other ranks' active particles (collective);
        also limits the candidates against all their neighbours, for :meth:`limited_bins`."""
        bins = self._combined_bins(gas, time_bin)
        flag = self.engine.wake_candidates(self._combined, bins, limit) if len(self._combined) \
            else np.zeros(0, dtype=np.bool_)
        candidates = flag[self._local_index].copy()
        for exchange, index in ((self._near, self._near_index), (self._outer, self._outer_index)):
            ids, remote = exchange.return_to_owners(flag[index].astype(np.int8))
            candidates[positions_of(gas.ids, ids[remote > 0])] = True
        candidates &= ~self._active
        h = gas.smoothing_length
        ghosts = self._limiter_ghosts.gather(gas, candidates, np.where(candidates, h, 0.0), h, _LIMITER_FIELDS)
        limited = np.asarray(time_bin, dtype=np.int64).copy()
        if candidates.any():
            combined = concatenate(subset(gas, np.arange(len(gas))), ghosts)
            combined.time_bin[:] = np.concatenate([time_bin, ghosts["time_bin"]])
            self._limiter_engine.restore_lists(combined)
            local = positions_of(combined.ids, gas.ids)
            flags = np.zeros(len(combined), dtype=np.bool_)
            flags[local] = candidates
            limited = self._limiter_engine.limited_bins(combined, combined.time_bin, limit, flags)[local]
        self._wake = (candidates, np.asarray(time_bin).copy(), limited)
        return candidates
