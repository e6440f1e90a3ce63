"""Integer timeline of power-of-two time-step bins (theory.md §7.3).

Time t = t_begin + ti * tick, where a run segment [t_begin, t_stop] (up to the next output) has
``tick = (t_stop - t_begin) / 2**MAX_BIN`` (``Simulation`` sets it).  A particle in
bin b takes steps of 2**b ticks; its step [ti_begin, ti_begin + 2**b) always starts
on a multiple of 2**b, so at any sync time the active particles are exactly those
whose step ends there.  Steps shrink at once and grow by at most one bin, and only
when the new, longer step starts on a multiple of its length.

The rules are written once, per particle (``step_bin``, ``grown_bin``, ``aligned_step_bin``,
compiled and inlined into the run loop's passes); the array functions apply them elementwise.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

MAX_BIN = 40
"""Finest resolution of the timeline: a segment is 2**40 ticks (~1e-12 of its length)."""


@nb.njit(inline="always", cache=True)
def step_bin(dt, tick):
    """Largest bin b with 2**b ticks <= dt, capped at MAX_BIN; -1 if dt < tick (or NaN)."""
    if not (dt >= tick):
        return -1
    ratio = min(dt / tick, 2.0**MAX_BIN)
    b = math.frexp(ratio)[1] - 1  # exact floor(log2(ratio)) for ratio >= 1
    if math.ldexp(1.0, b) * tick > dt:  # 2**b ticks may round above dt
        b -= 1
    return min(max(b, 0), MAX_BIN)


@nb.njit(inline="always", cache=True)
def grown_bin(new_bin, old_bin, ti_current):
    """The growth rule: at most one bin up, and only where ti_current is a multiple of the longer step."""
    if new_bin <= old_bin:
        return new_bin
    up = min(new_bin, old_bin + 1)
    return up if ti_current % (np.int64(1) << up) == 0 else old_bin


@nb.njit(inline="always", cache=True)
def aligned_step_bin(bin_wanted, ti_current):
    """Largest bin <= ``bin_wanted`` whose step length divides ``ti_current`` (any bin at 0)."""
    if ti_current == 0:
        return bin_wanted
    lowbit = 0  # the largest power of two dividing ti_current
    while (ti_current >> lowbit) & 1 == 0:
        lowbit += 1
    return min(bin_wanted, lowbit)


def step_ticks(time_bin: np.ndarray) -> np.ndarray:
    """Length of a step in ticks for each bin."""
    return np.left_shift(np.int64(1), np.asarray(time_bin, dtype=np.int64))


@nb.njit(cache=True)
def _next_sync(ti_begin, time_bin):
    end = np.int64(1) << np.int64(MAX_BIN + 1)
    for i in range(ti_begin.size):
        end = min(end, ti_begin[i] + (np.int64(1) << np.int64(time_bin[i])))
    return end


def next_sync(ti_begin: np.ndarray, time_bin: np.ndarray) -> int:
    """The first tick at which a step ends (the next sync time; beyond the segment if none)."""
    return int(_next_sync(ti_begin, time_bin))


@nb.njit(cache=True)
def _active_particles(ti_begin, time_bin, ti_now, mask, index):
    n = 0
    for i in range(ti_begin.size):
        mask[i] = ti_begin[i] + (np.int64(1) << np.int64(time_bin[i])) == ti_now
        if mask[i]:
            index[n] = i
            n += 1
    return n


def active_particles(ti_begin: np.ndarray, time_bin: np.ndarray, ti_now: int) -> tuple[np.ndarray, np.ndarray]:
    """The particles whose step ends at tick ``ti_now``: a boolean mask and their indices (ascending)."""
    mask = np.empty(ti_begin.size, dtype=np.bool_)
    index = np.empty(ti_begin.size, dtype=np.int64)
    n = _active_particles(ti_begin, time_bin, np.int64(ti_now), mask, index)
    return mask, index[:n]


@nb.njit(cache=True)
def _step_bins(dt, tick, out):
    for i in range(dt.size):
        b = step_bin(dt[i], tick)
        if b < 0:
            return i
        out[i] = b
    return -1


def bin_for_step(dt: np.ndarray, tick: float, what: str = "time step") -> np.ndarray:
    """Largest bin b with 2**b ticks <= dt (capped at MAX_BIN).  Raises if dt underflows the finest bin."""
    dt = np.asarray(dt, dtype=np.float64)
    out = np.empty(dt.shape, dtype=np.int8)
    bad = _step_bins(dt.ravel(), float(tick), out.ravel())
    if bad >= 0:
        raise_step_underflow(bad, what, float(dt.flat[bad]), tick)
    return out


def raise_step_underflow(index: int, what: str, dt: float, tick: float) -> None:
    """The error of a step below one tick (the run has become too stiff)."""
    raise FloatingPointError(
        f"particle {index}: {what} {dt:.3e} is below the finest step of the timeline ({tick:.3e}); "
        "the run has become too stiff (check softening, ICs or increase max_step resolution)"
    )


@nb.njit(cache=True)
def _grown_bins(new_bin, old_bin, ti_current, out):
    for i in range(new_bin.size):
        out[i] = grown_bin(new_bin[i], old_bin[i], ti_current)


def allowed_bin(new_bin: np.ndarray, old_bin: np.ndarray, ti_current: int) -> np.ndarray:
    """Apply the growth rule: at most one bin up, and only where ti_current is a multiple of the longer step."""
    new_bin, old_bin = np.broadcast_arrays(np.asarray(new_bin, dtype=np.int64), np.asarray(old_bin, dtype=np.int64))
    out = np.empty(new_bin.shape, dtype=np.int8)
    _grown_bins(np.ascontiguousarray(new_bin).ravel(), np.ascontiguousarray(old_bin).ravel(), np.int64(ti_current),
                out.ravel())
    return out


def aligned_bin(bin_wanted: np.ndarray, ti_current: int) -> np.ndarray:
    """Largest bin <= ``bin_wanted`` whose step length divides ``ti_current`` (for a step starting now)."""
    b = np.asarray(bin_wanted, dtype=np.int64)
    return np.minimum(b, aligned_step_bin(np.int64(MAX_BIN), np.int64(ti_current))).astype(np.int8)
