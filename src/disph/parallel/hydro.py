"""SPH across domains: :class:`~disph.hydro.engine.HydroSolver` run on a rank's particles
plus ghosts, with ``active`` = the rank's own active particles.

One :meth:`DistributedHydroSolver.compute` (all ranks together):

1. **density ghosts**: every particle of another rank within ``margin`` x H of a local
   active particle (H the larger of its current and reference supports, the drift's
   starting point), periodic images included;
2. the engine on local + ghosts: smoothing lengths, density pass (a force pass too, whose
   result is discarded);  if any local active particle's solved H outgrew the reach its
   ghosts were chosen for, every rank restores its particles and repeats with a margin
   1.5 x larger, until settled (all ranks agree by a reduction);
3. **force ghosts**: the particles j of other ranks with r < max(H_i, H_j) of a local
   active i, with their density-pass results just computed on their own rank (density,
   pressure, force state, sound speed, Balsara factor, alpha, supports ...);
4. the engine again on local + force ghosts (the density pass gives the same sums again;
   the force pass now sees every neighbour's current state).

The second engine call stands in for a hook between the engine's two passes, where the
ghosts' density results could be refreshed in place and step 4's density pass saved.

Time-step limiter: :meth:`limited_bins` reads the ghosts' current bins; inactive
particles of other ranks that a local active particle may have to wake are flagged here
and sent back to their owner (:meth:`wake_candidates`), which limits them against all
their neighbours, imported for that purpose.
"""

from __future__ import annotations

import numpy as np

from ..hydro.engine import HydroConfig, HydroSolver
from ..particles import ParticleSet
from .comm import SerialCommunicator
from .ghosts import GhostExchange, positions_of
from .rows import concatenate, subset

GHOST_MARGIN = 1.5
"""First reach of the density ghosts in units of a particle's support: the drift between
evaluations changes H by at most e^(0.7/3) = 1.26 in 3D (the clamp of the engine's
prediction) and a solve moves it little more; a larger change costs one repeat."""

_MAX_ATTEMPTS = 8
_LIMITER_FIELDS = ("ids", "positions", "smoothing_length", "time_bin")


def agree_on_failure(comm: SerialCommunicator, error: Exception | None) -> None:
    """Collective: raise on every rank if any rank failed (its own error where it has one), so
    that no rank waits forever for one that stopped."""
    failed = np.zeros(comm.size)
    failed[comm.rank] = error is not None
    failed = comm.allreduce(failed)
    if error is not None:
        raise error
    if failed.any():
        ranks = ", ".join(str(r) for r in np.flatnonzero(failed))
        raise RuntimeError(f"rank(s) {ranks} failed (their message is in their output); stopping this rank too")


class DistributedHydroSolver:
    """The interface of :class:`~disph.hydro.engine.HydroSolver` for one rank's share of the gas.

    ``bytes_sent`` / ``ghost_counts`` / ``attempts``: what the last steps exchanged."""

    def __init__(self, config: HydroConfig, comm: SerialCommunicator):
        self.config = config
        self.comm = comm
        self.engine = HydroSolver(config)
        self._limiter_engine = HydroSolver(config)
        box = config.box_size
        self._density_ghosts = GhostExchange(comm, config.dim, config.periodic, box, config.leaf_size)
        self._force_ghosts = GhostExchange(comm, config.dim, config.periodic, box, config.leaf_size)
        self._limiter_ghosts = GhostExchange(comm, config.dim, config.periodic, box, config.leaf_size)
        self.attempts: list[int] = []
        self.ghost_counts: list[tuple[int, int]] = []
        self._combined = None
        self._wake = None

    # -- helpers --------------------------------------------------------------
    def validate(self, gas: ParticleSet) -> None:
        """The engine's input checks on this rank's particles; raises on every rank if any fails."""
        error = None
        try:
            if len(gas):
                self.engine.validate(gas)
        except ValueError as exc:
            error = exc
        agree_on_failure(self.comm, error)

    def _run_engine(self, gas: ParticleSet, ghosts: dict, active: np.ndarray, time,
                    forces_wanted: bool = True) -> ParticleSet:
        """The engine on gas + ghosts with only ``active`` (of gas) active; returns the combined
        set (in the engine's order) and stores where gas's particles went.  ``forces_wanted``
        False: the force pass is discarded, so a non-finite force there (ghosts whose state is
        not refreshed yet, e.g. never evaluated at the first step) is no error."""
        combined = concatenate(gas, ghosts)
        flags = np.concatenate([active, np.zeros(len(combined) - len(gas), dtype=np.bool_)])
        error = None
        try:
            if len(combined):
                self.engine.compute(combined, flags, validate=False, time=time)
        except FloatingPointError as exc:
            if forces_wanted:
                error = exc
        except ValueError as exc:
            error = exc
        agree_on_failure(self.comm, error)
        local_ids = np.sort(gas.ids)
        position = np.searchsorted(local_ids, combined.ids)
        position = np.minimum(position, max(len(local_ids) - 1, 0))
        is_local = (local_ids[position] == combined.ids) if len(local_ids) else np.zeros(len(combined), bool)
        self._local_index = np.flatnonzero(is_local)
        return combined

    def _density_pass(self, gas: ParticleSet, active: np.ndarray, time) -> None:
        """Steps 1-2 of the module docstring: gas ends with its density-pass results."""
        saved = gas.copy()
        start_h = np.maximum(gas.smoothing_length, gas.smoothing_length_reference)
        if (active & ~(start_h > 0)).any():
            start_h = self._first_guess(gas, active, start_h)
        margin = GHOST_MARGIN
        for attempt in range(1, _MAX_ATTEMPTS + 1):
            reach = margin * start_h
            ghosts = self._density_ghosts.gather(gas, active, reach, None)
            # ghosts never evaluated yet (first step) get a placeholder support: the engine's
            # solver wants every H positive, and a ghost's H does not enter the density sums
            unset = ~(ghosts["smoothing_length"] > 0)
            ghosts["smoothing_length"][unset] = float(reach.max()) if reach.size else 1.0
            combined = self._run_engine(gas, ghosts, active, time, forces_wanted=False)
            index = self._local_index
            before = positions_of(saved.ids, combined.ids[index])
            covered = np.all((combined.smoothing_length[index] <= reach[before]) | ~active[before])
            settled = bool(self.comm.allreduce(np.array([covered], dtype=np.int64), "min")[0])
            if settled:
                gas.arrays = subset(combined, index).arrays
                self.attempts.append(attempt)
                return
            gas.arrays = saved.copy().arrays
            margin *= 1.5
        raise RuntimeError(f"the smoothing lengths did not settle within {_MAX_ATTEMPTS} ghost exchanges "
                           f"(reach {margin:g} x H); check the initial conditions")

    def _first_guess(self, gas: ParticleSet, active: np.ndarray, start_h: np.ndarray) -> np.ndarray:
        """Supports solved on this rank's particles alone, for particles that have none yet: an
        overestimate near domain edges (missing neighbours), so a safe first reach."""
        probe = gas.copy()
        if len(probe):
            HydroSolver(self.config).compute(probe, active, validate=False)
        guess = probe.smoothing_length[positions_of(probe.ids, gas.ids)] if len(probe) else start_h
        return np.where(start_h > 0, start_h, guess)

    @staticmethod
    def _flags_of(gas: ParticleSet, ids: np.ndarray) -> np.ndarray:
        flags = np.zeros(len(gas), dtype=np.bool_)
        flags[positions_of(gas.ids, ids)] = True
        return flags

    # -- the engine's interface -----------------------------------------------
    def compute(self, gas: ParticleSet, active: np.ndarray | None = None, validate: bool = True,
                time: float | None = None) -> None:
        """As :meth:`HydroSolver.compute` for this rank's particles (collective); ``gas`` is
        replaced in place by its particles in the engine's order."""
        active = np.ones(len(gas), dtype=np.bool_) if active is None else np.asarray(active, dtype=np.bool_)
        if validate:
            self.validate(gas)
        active_ids = gas.ids[active]
        self._density_pass(gas, active, time)
        active = self._flags_of(gas, active_ids)
        h = gas.smoothing_length
        ghosts = self._force_ghosts.gather(gas, active, np.where(active, h, 0.0), h)
        combined = self._run_engine(gas, ghosts, active, None)
        self.ghost_counts.append((len(self._density_ghosts.received_ids), len(ghosts["ids"])))
        self._combined = combined
        self._ghost_index = positions_of(combined.ids, self._force_ghosts.received_ids)
        gas.arrays = subset(combined, self._local_index).arrays
        active = self._flags_of(gas, active_ids)
        if time is not None:  # the engine's references of the density evaluation (theory.md §7.1)
            gas.density_time[active] = time
            gas.density_reference[active] = gas.density[active]
            gas.smoothing_length_reference[active] = gas.smoothing_length[active]
            gas.force_state_reference[active] = gas.force_state[active]
            gas.internal_energy_reference[active] = gas.internal_energy[active]
        self._active = active
        self._wake = None

    def _combined_bins(self, gas: ParticleSet, time_bin: np.ndarray) -> np.ndarray:
        """Bins of local + force ghosts in the combined order, the ghosts' read from their owners."""
        bins = np.empty(len(self._combined), dtype=np.int64)
        bins[self._local_index] = time_bin
        bins[self._ghost_index] = self._force_ghosts.refresh(gas.ids, np.asarray(time_bin, dtype=np.int64))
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
        flags = np.zeros(len(self._combined), dtype=np.bool_)
        flags[self._local_index] = flag
        if not len(self._combined):
            return np.asarray(time_bin, dtype=np.int64).copy()
        return self.engine.limited_bins(self._combined, bins, limit, flags)[self._local_index]

    def wake_candidates(self, gas: ParticleSet, time_bin: np.ndarray, limit: int) -> np.ndarray:
        """As :meth:`HydroSolver.wake_candidates`, counting other ranks' active particles (collective);
        also limits the candidates against all their neighbours, for :meth:`limited_bins`."""
        bins = self._combined_bins(gas, time_bin)
        flag = self.engine.wake_candidates(self._combined, bins, limit) if len(self._combined) \
            else np.zeros(0, dtype=np.bool_)
        ids, remote = self._force_ghosts.return_to_owners(flag[self._ghost_index].astype(np.int64))
        candidates = flag[self._local_index].copy()
        candidates[positions_of(gas.ids, ids[remote > 0])] = True
        candidates &= ~self._active
        h = gas.smoothing_length
        ghosts = self._limiter_ghosts.gather(gas, candidates, np.where(candidates, h, 0.0), h, _LIMITER_FIELDS)
        combined = concatenate(subset(gas, np.arange(len(gas))), ghosts)
        combined.time_bin[:] = np.concatenate([time_bin, ghosts["time_bin"]])
        limited = np.asarray(time_bin, dtype=np.int64).copy()
        if candidates.any():
            self._limiter_engine.restore_lists(combined)
            local = positions_of(combined.ids, gas.ids)
            flags = np.zeros(len(combined), dtype=np.bool_)
            flags[local] = candidates
            limited = self._limiter_engine.limited_bins(combined, combined.time_bin, limit, flags)[local]
        self._wake = (candidates, np.asarray(time_bin).copy(), limited)
        return candidates
