"""Particle containers: structure-of-arrays, one flat array per field.

A :class:`ParticleSet` holds named NumPy arrays of equal length.  Reordering (for
the Morton order of a tree) permutes every field together, so per-particle state
of every layer (hydro, gravity, integrator) lives here and never goes stale.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

GAS_FIELDS: dict[str, tuple[tuple[int, ...], type]] = {
    "positions": ((3,), np.float64),
    "velocities": ((3,), np.float64),
    "masses": ((), np.float64),
    "ids": ((), np.int64),
    "internal_energy": ((), np.float64),
    "smoothing_length": ((), np.float64),
    "mean_molecular_weight": ((), np.float64),
    "softening": ((), np.float64),
    "alpha_visc": ((), np.float64),
    "density": ((), np.float64),
    "density_scheme": ((), np.float64),
    "pressure": ((), np.float64),
    "soundspeed": ((), np.float64),
    "div_v": ((), np.float64),
    "curl_v": ((), np.float64),
    "balsara": ((), np.float64),
    "alpha_cond": ((), np.float64),
    "force_state": ((2,), np.float64),  # one column per slot of the scheme's STATE (HydroSolver.declare_fields)
    "neighbour_count": ((), np.int64),
    "acceleration_hydro": ((3,), np.float64),
    "acceleration_gravity": ((3,), np.float64),
    "potential": ((), np.float64),
    "du_dt": ((), np.float64),
    "signal_velocity": ((), np.float64),
    "time_bin": ((), np.int8),
    "velocities_half": ((3,), np.float64),
    "acceleration_start": ((3,), np.float64),
    "internal_energy_start": ((), np.float64),
    "du_dt_start": ((), np.float64),
    "time_start": ((), np.float64),
    "time_step": ((), np.float64),
    "ti_begin": ((), np.int64),
    "grav_bin": ((), np.int8),
    "ti_begin_grav": ((), np.int64),
    "density_time": ((), np.float64),
    "density_reference": ((), np.float64),
    "smoothing_length_reference": ((), np.float64),
    "force_state_reference": ((2,), np.float64),
    "internal_energy_reference": ((), np.float64),
}
"""Gas fields: name -> (trailing shape, dtype).  Units are those of the run."""

DM_FIELDS: dict[str, tuple[tuple[int, ...], type]] = {
    "positions": ((3,), np.float64),
    "velocities": ((3,), np.float64),
    "masses": ((), np.float64),
    "ids": ((), np.int64),
    "softening": ((), np.float64),
    "acceleration_gravity": ((3,), np.float64),
    "potential": ((), np.float64),
    "time_bin": ((), np.int8),
    "velocities_half": ((3,), np.float64),
    "acceleration_start": ((3,), np.float64),
    "time_start": ((), np.float64),
    "time_step": ((), np.float64),
    "ti_begin": ((), np.int64),
}


@nb.njit(cache=True, parallel=True)
def _take_rows(values, permutation, out):
    for k in nb.prange(permutation.size):
        for c in range(values.shape[1]):
            out[k, c] = values[permutation[k], c]


def permuted_rows(array: np.ndarray, permutation: np.ndarray) -> np.ndarray:
    """``array[permutation]`` (contiguous) for an in-range int64 ``permutation`` of its rows, gathered
    in parallel as raw words: one compiled loop for every field's dtype and shape."""
    array = np.ascontiguousarray(array)
    n = array.shape[0] if array.ndim else 0
    if n == 0 or array.size == 0 or array.dtype.hasobject or permutation.size != n:
        return np.ascontiguousarray(array[permutation])
    row_bytes = array.itemsize * (array.size // n)
    word = np.uint64 if row_bytes % 8 == 0 else np.uint8
    raw = array.reshape(n, -1).view(np.uint8).reshape(n, row_bytes).view(word)
    out = np.empty_like(raw)
    _take_rows(raw, permutation, out)
    return out.view(np.uint8).reshape(n, -1).view(array.dtype).reshape(array.shape)


@dataclass
class ParticleSet:
    """Equal-length named arrays of one particle species."""

    schema: dict
    arrays: dict = field(default_factory=dict)

    @classmethod
    def empty(cls, n: int, schema: dict) -> ParticleSet:
        arrays = {name: np.zeros((n, *shape), dtype=dtype) for name, (shape, dtype) in schema.items()}
        return cls(schema=schema, arrays=arrays)

    def __len__(self) -> int:
        return len(self.arrays["masses"])

    def __getattr__(self, name):
        arrays = self.__dict__.get("arrays")
        if arrays is not None and name in arrays:
            return arrays[name]
        raise AttributeError(name)

    def __setattr__(self, name, value):
        if name in ("schema", "arrays"):
            object.__setattr__(self, name, value)
            return
        if name not in self.schema:
            raise AttributeError(f"unknown particle field {name!r}")
        shape, dtype = self.schema[name]
        value = np.array(value, dtype=dtype, order="C", copy=True)
        if value.shape != (len(self), *shape):
            raise ValueError(f"field {name!r} must have shape {(len(self), *shape)}, got {value.shape}")
        self.arrays[name] = value

    def declare(self, name: str, shape: tuple[int, ...], dtype) -> None:
        """Make ``name`` a field of trailing ``shape`` and ``dtype`` (a scheme's own fields):
        kept as it is when it already has that shape, else (re)allocated as zeros.  The
        schema is copied, never changed in place."""
        shape = tuple(shape)
        array = self.arrays.get(name)
        if self.schema.get(name) == (shape, dtype) and array is not None and array.shape[1:] == shape:
            return
        self.schema = {**self.schema, name: (shape, dtype)}
        if array is None or array.shape[1:] != shape or array.dtype != dtype:
            self.arrays[name] = np.zeros((len(self), *shape), dtype=dtype)

    def reorder(self, permutation: np.ndarray) -> None:
        """Permute every field: new[k] = old[permutation[k]] (``permutation`` of 0..N-1)."""
        permutation = np.ascontiguousarray(permutation, dtype=np.int64)
        n = len(self)
        if permutation.shape != (n,) or (n and (permutation.min() < 0 or permutation.max() >= n)):
            raise ValueError(f"reorder needs a permutation of the {n} particles, got {permutation.shape[0]} "
                             f"indices in [{permutation.min(initial=0)}, {permutation.max(initial=0)}]")
        for name in self.arrays:
            self.arrays[name] = permuted_rows(self.arrays[name], permutation)

    def copy(self) -> ParticleSet:
        return ParticleSet(schema=self.schema, arrays={k: v.copy() for k, v in self.arrays.items()})


def make_gas(positions, velocities, masses, internal_energy, smoothing_length=None, ids=None,
             mean_molecular_weight=1.0, softening=0.0, alpha_visc=1.0) -> ParticleSet:
    """Gas particles from arrays (any consistent units); other fields start at zero."""
    positions = np.asarray(positions, dtype=np.float64)
    n = positions.shape[0]
    gas = ParticleSet.empty(n, GAS_FIELDS)
    gas.positions = _as_3d(positions, "positions")
    gas.velocities = _as_3d(np.asarray(velocities, dtype=np.float64), "velocities")
    gas.masses = np.broadcast_to(masses, (n,))
    gas.internal_energy = np.broadcast_to(internal_energy, (n,))
    gas.ids = np.arange(n) if ids is None else ids
    gas.mean_molecular_weight = np.broadcast_to(mean_molecular_weight, (n,))
    gas.softening = np.broadcast_to(softening, (n,))
    gas.alpha_visc = np.broadcast_to(alpha_visc, (n,))
    if smoothing_length is not None:
        gas.smoothing_length = np.broadcast_to(smoothing_length, (n,))
    return gas


def make_dark_matter(positions, velocities, masses, softening, ids=None) -> ParticleSet:
    """Collisionless particles from arrays."""
    positions = np.asarray(positions, dtype=np.float64)
    n = positions.shape[0]
    dm = ParticleSet.empty(n, DM_FIELDS)
    dm.positions = _as_3d(positions, "positions")
    dm.velocities = _as_3d(np.asarray(velocities, dtype=np.float64), "velocities")
    dm.masses = np.broadcast_to(masses, (n,))
    dm.softening = np.broadcast_to(softening, (n,))
    dm.ids = np.arange(n) if ids is None else ids
    return dm


def _as_3d(values: np.ndarray, name: str) -> np.ndarray:
    if values.ndim == 1:
        values = values[:, None]
    if values.ndim != 2 or values.shape[1] > 3:
        raise ValueError(f"{name} must have shape (N, D) with D <= 3, got {values.shape}")
    out = np.zeros((values.shape[0], 3))
    out[:, : values.shape[1]] = values
    return out


def check_finite(name: str, values: np.ndarray, positive: bool = False, species: str = "gas") -> None:
    """Raise ValueError naming the first particle whose ``name`` is non-finite (or <= 0)."""
    values = np.asarray(values)
    flat = values.reshape(values.shape[0], -1) if values.ndim > 1 else values[:, None]
    bad = ~np.isfinite(flat).all(axis=1)
    if positive:
        bad |= ~(flat > 0).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        what = "positive and finite" if positive else "finite"
        raise ValueError(
            f"{species} particle {i}: {name} = {values[i]!r} must be {what} "
            f"({int(bad.sum())} particle(s) affected); fix the initial conditions"
        )
