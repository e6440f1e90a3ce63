"""Snapshots for the analysis: the typed container of :mod:`disph.io.snapshot`, in astro units.

All arrays of the :class:`Snapshot` returned by :func:`load_snapshot` are **physical** quantities in
the astrophysical unit system of :mod:`disph.units`: positions and smoothing lengths in kpc,
velocities in km/s (as stored, i.e. including the Hubble flow for runs in physical coordinates),
masses in Msun, specific energies and potentials in (km/s)^2, densities in Msun/kpc^3, time in
kpc/(km/s).  ``smoothing_length`` is the kernel support radius H.  Softenings, the kernel and
gamma_K, the adiabatic index and the cosmology are those stored in the file.

The analysis never modifies these arrays in place; derived quantities that are expensive (SSPH
densities, support radii) are cached on the snapshot object.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from ..io.snapshot import GasParticles, ParticleSpecies, Snapshot, read_snapshot
from ..units import ASTRO_UNITS

__all__ = ["GasParticles", "ParticleSpecies", "Snapshot", "find_snapshots", "load_snapshot"]

_SNAPSHOT_NAME = re.compile(r"snapshot_(\d+)\.hdf5$")


def find_snapshots(run_dir: str | Path) -> list[Path]:
    """Files ``snapshot_*.hdf5`` in ``run_dir``, ordered by their number (then name)."""
    run_dir = Path(run_dir)
    files = [p for p in run_dir.glob("snapshot_*.hdf5") if p.is_file()]

    def key(p: Path):
        match = _SNAPSHOT_NAME.search(p.name)
        return (int(match.group(1)) if match else math.inf, p.name)

    return sorted(files, key=key)


def load_snapshot(path: str | Path, label: str | None = None) -> Snapshot:
    """Read a SWIFT-layout HDF5 snapshot into physical astro units (kpc, Msun, km/s).

    ``label`` defaults to the name of the folder holding the file.  Raises ValueError naming the
    file and the missing group, dataset or attribute.
    """
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such snapshot file")
    return read_snapshot(path, units=ASTRO_UNITS, label=label)
