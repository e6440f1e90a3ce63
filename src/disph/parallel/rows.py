"""Particles as rows of bytes: every field of a :class:`~disph.particles.ParticleSet`
packed side by side, so that one all-to-all moves whole particles (all fields kept)."""

from __future__ import annotations

import numpy as np

from ..particles import ParticleSet
from .comm import SerialCommunicator


def _field_layout(particles: ParticleSet, fields) -> list[tuple[str, tuple, np.dtype, int]]:
    names = list(particles.schema) if fields is None else list(fields)
    layout = []
    for name in names:
        if name not in particles.schema:
            raise ValueError(f"unknown particle field {name!r}")
        shape, dtype = particles.schema[name]
        dtype = np.dtype(dtype)
        layout.append((name, shape, dtype, int(dtype.itemsize * int(np.prod(shape, dtype=np.int64)))))
    return layout


def pack_rows(particles: ParticleSet, index: np.ndarray, fields=None) -> np.ndarray:
    """(len(index), row bytes) uint8: the ``fields`` (default all, in schema order) of the
    particles ``index``."""
    layout = _field_layout(particles, fields)
    n = len(index)
    out = np.empty((n, sum(size for *_, size in layout)), dtype=np.uint8)
    col = 0
    for name, _shape, dtype, size in layout:
        values = np.ascontiguousarray(particles.arrays[name][index], dtype=dtype).reshape(n, size // dtype.itemsize)
        out[:, col: col + size] = values.view(np.uint8).reshape(n, size)
        col += size
    return out


def unpack_rows(schema: dict, rows: np.ndarray, fields=None) -> dict[str, np.ndarray]:
    """The field arrays held in ``rows`` (the inverse of :func:`pack_rows`)."""
    template = ParticleSet.empty(0, schema)
    layout = _field_layout(template, fields)
    n = rows.shape[0]
    width = sum(size for *_, size in layout)
    if rows.ndim != 2 or rows.shape[1] != width:
        raise ValueError(f"rows of shape {rows.shape} do not match the {width}-byte layout of these fields")
    arrays = {}
    col = 0
    for name, shape, dtype, size in layout:
        block = np.ascontiguousarray(rows[:, col: col + size])
        arrays[name] = block.view(dtype).reshape(n, *shape)
        col += size
    return arrays


def subset(particles: ParticleSet, index: np.ndarray) -> ParticleSet:
    """A new set holding copies of the particles ``index`` (all fields)."""
    return ParticleSet(schema=particles.schema,
                       arrays={k: np.ascontiguousarray(v[index]) for k, v in particles.arrays.items()})


def concatenate(first: ParticleSet, arrays: dict[str, np.ndarray]) -> ParticleSet:
    """``first`` followed by the particles whose fields are ``arrays`` (all fields of the schema)."""
    return ParticleSet(schema=first.schema,
                       arrays={k: np.concatenate([v, arrays[k]]) for k, v in first.arrays.items()})


def send_rows(comm: SerialCommunicator, rows: np.ndarray, destination: np.ndarray) -> np.ndarray:
    """Send each row to rank ``destination[k]``; returns the rows received (by source rank)."""
    order = np.argsort(destination, kind="stable")
    counts = np.bincount(destination, minlength=comm.size).astype(np.int64)
    return comm.alltoallv(rows[order], counts)


def migrate(particles: ParticleSet, destination: np.ndarray, comm: SerialCommunicator) -> None:
    """Move every particle to rank ``destination[i]`` (all fields), in place: afterwards
    ``particles`` holds the particles kept and those received."""
    destination = np.asarray(destination, dtype=np.int64)
    if destination.shape != (len(particles),) or (destination.size and (
            destination.min() < 0 or destination.max() >= comm.size)):
        raise ValueError(f"destination must give a rank in [0, {comm.size}) for each of the {len(particles)} "
                         f"particles")
    leaving = np.flatnonzero(destination != comm.rank)
    staying = np.flatnonzero(destination == comm.rank)
    received = send_rows(comm, pack_rows(particles, leaving), destination[leaving])
    if leaving.size == 0 and len(received) == 0:
        return  # nothing moved here: no copy
    kept = subset(particles, staying)
    particles.arrays = concatenate(kept, unpack_rows(particles.schema, received)).arrays
