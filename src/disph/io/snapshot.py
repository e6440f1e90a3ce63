"""HDF5 snapshots in the SWIFT layout, readable by swiftsimio, pynbody and yt.

The package is split along its seams: :mod:`~disph.io.snapshot_schema` (the field table and the
attribute conventions), :mod:`~disph.io.snapshot_writer` (:func:`write_snapshot`),
:mod:`~disph.io.snapshot_reader` (:func:`read_snapshot`) and :mod:`~disph.io.snapshot_data` (the
typed container :class:`Snapshot` the reader returns).  docs/snapshots.md describes the layout.

Conventions (SWIFT's, so that other readers need no special case):

* **Comoving storage.**  disph integrates physical positions x.  The file stores SWIFT's comoving
  values with SWIFT's scale-factor exponents: Coordinates x / a + Shift (a^1), SmoothingLengths
  and Softenings / a (a^1), Densities rho a^3 (a^-3), InternalEnergies u a^(3 gamma - 3),
  Pressures P a^(3 gamma), Potentials phi a (a^-1); ``Value stored as physical`` = [0].
  Non-cosmological runs use a = 1, so their values are stored unscaled.
* **Box and shift.**  Every particle lies in [0, BoxSize) (comoving).  Vacuum-boundary runs get a
  cubic box 1 % larger than the smallest origin-centred cube holding every particle and the shift
  ``Header/Shift`` = BoxSize / 2 (the run's origin at the box centre); periodic runs are shifted
  only if their particles are not in [0, L) already.  :func:`read_snapshot` undoes the shift.
* **Velocities** are the physical dr/dt *including the Hubble flow* (a^0), not SWIFT's peculiar
  velocity; the dataset description says so.
* **Smoothing length.**  disph's ``smoothing_length`` is the kernel support radius H; the file
  stores SWIFT's h = H / gamma_K (``HydroScheme/Kernel gamma``).
* **Entropy.**  ``LogEntropies`` is the seed paper's s = ln(T[K] / rho[Msun Mpc^-3]^(2/3)).
* **Temperatures** are Kelvin in runs with physical units; in dimensionless runs the field holds
  (gamma - 1) mu u with specific-energy unit exponents and says so.
* ``Header/Code`` is "SWIFT" because yt selects its frontend by it; the writing code is named in
  ``/Code``.  ``Policy/self gravity`` says whether the run had self-gravity.
"""

from .snapshot_data import Cosmology, GasParticles, ParticleSpecies, Snapshot
from .snapshot_reader import read_initial_conditions, read_snapshot
from .snapshot_schema import DM_FIELDS, GAS_FIELDS, REQUIRED_FIELDS, FieldSpec
from .snapshot_writer import write_initial_conditions, write_snapshot

__all__ = [
    "DM_FIELDS",
    "GAS_FIELDS",
    "REQUIRED_FIELDS",
    "Cosmology",
    "FieldSpec",
    "GasParticles",
    "ParticleSpecies",
    "Snapshot",
    "read_initial_conditions",
    "read_snapshot",
    "write_initial_conditions",
    "write_snapshot",
]
