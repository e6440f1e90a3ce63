"""Integer timeline of power-of-two time-step bins (theory.md §7.3).

Time t = t_begin + ti * tick, where a run segment [t_begin, t_stop] (up to the next output) has
``tick = (t_stop - t_begin) / 2**MAX_BIN`` (``Simulation`` sets it).  A particle in
bin b takes steps of 2**b ticks; its step [ti_begin, ti_begin + 2**b) always starts
on a multiple of 2**b, so at any sync time the active particles are exactly those
whose step ends there.  Steps shrink at once and grow by at most one bin, and only
when the new, longer step starts on a multiple of its length.
"""

from __future__ import annotations

import numpy as np

MAX_BIN = 40
"""Finest resolution of the timeline: a segment is 2**40 ticks (~1e-12 of its length)."""


def step_ticks(time_bin: np.ndarray) -> np.ndarray:
    """Length of a step in ticks for each bin."""
    return np.left_shift(np.int64(1), np.asarray(time_bin, dtype=np.int64))


def bin_for_step(dt: np.ndarray, tick: float, what: str = "time step") -> np.ndarray:
    """Largest bin b with 2**b ticks <= dt (capped at MAX_BIN).  Raises if dt underflows the finest bin."""
    dt = np.asarray(dt, dtype=np.float64)
    bad = ~(dt >= tick)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise FloatingPointError(
            f"particle {i}: {what} {dt.flat[i]:.3e} is below the finest step of the timeline ({tick:.3e}); "
            "the run has become too stiff (check softening, ICs or increase max_step resolution)"
        )
    ratio = np.minimum(dt / tick, 2.0**MAX_BIN)
    b = np.floor(np.log2(ratio)).astype(np.int64)
    # guard against log2 rounding up at exact powers of two
    b = np.where(np.ldexp(1.0, b) * tick > dt, b - 1, b)
    return np.clip(b, 0, MAX_BIN).astype(np.int8)


def allowed_bin(new_bin: np.ndarray, old_bin: np.ndarray, ti_current: int) -> np.ndarray:
    """Apply the growth rule: at most one bin up, and only where ti_current is a multiple of the longer step."""
    new_bin = np.asarray(new_bin, dtype=np.int64)
    old_bin = np.asarray(old_bin, dtype=np.int64)
    up = np.minimum(new_bin, old_bin + 1)
    aligned = (np.int64(ti_current) % step_ticks(up)) == 0
    grown = np.where(aligned, up, old_bin)
    return np.where(new_bin > old_bin, grown, new_bin).astype(np.int8)


def aligned_bin(bin_wanted: np.ndarray, ti_current: int) -> np.ndarray:
    """Largest bin <= ``bin_wanted`` whose step length divides ``ti_current`` (for a step starting now)."""
    b = np.asarray(bin_wanted, dtype=np.int64).copy()
    if ti_current == 0:
        return b.astype(np.int8)
    # largest power of two dividing ti_current
    lowbit = int(ti_current & -ti_current).bit_length() - 1
    return np.minimum(b, lowbit).astype(np.int8)
