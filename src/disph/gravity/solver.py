"""Tree gravity for the run loop: gas and collisionless particles in one tree.

:class:`TreeGravity` fills ``acceleration_gravity`` and ``potential`` of the active particles of
both species (any object with ``positions``, ``masses``, ``softening``, ``acceleration_gravity``
and ``potential`` arrays will do, e.g. :class:`disph.particles.ParticleSet`).  Units are those of
the run; G is given in them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tree_gravity import DEFAULT_GROUP_SIZE, DEFAULT_LEAF_SIZE, build_gravity_tree, tree_accelerations


def _species_arrays(name, species):
    softening = np.asarray(species.softening, dtype=np.float64)
    bad = ~np.isfinite(softening) | (softening <= 0.0)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{name} softening[{i}] = {softening[i]!r}: every particle needs a finite softening > 0 "
                         "for self-gravity (set it in the initial conditions)")
    return np.asarray(species.positions), np.asarray(species.masses), softening


@dataclass
class TreeGravity:
    """Barnes–Hut gravity (theory.md §6) of gas + DM with the symmetrised Plummer softening.

    ``G``: gravitational constant in run units; ``theta``: opening angle; ``quadrupole``: use
    second moments; ``leaf_size`` / ``group_size``: tree leaves and walk groups (particles).
    The tree is rebuilt at every call, from the drifted positions of all particles.
    """

    G: float
    theta: float = 0.5
    quadrupole: bool = True
    leaf_size: int = DEFAULT_LEAF_SIZE
    group_size: int = DEFAULT_GROUP_SIZE

    def compute(self, gas, dm, gas_active=None, dm_active=None) -> None:
        """Set ``acceleration_gravity`` and ``potential`` of the active gas and DM particles
        (``*_active``: bool masks or index arrays; None = all of that species)."""
        species = [(name, s, active) for name, s, active in (("gas", gas, gas_active), ("dm", dm, dm_active))
                   if s is not None and len(s) > 0]
        if not species:
            return
        arrays = [_species_arrays(name, s) for name, s, _ in species]
        positions = np.concatenate([a[0] for a in arrays])
        masses = np.concatenate([a[1] for a in arrays])
        softening = np.concatenate([a[2] for a in arrays])
        offsets = np.cumsum([0] + [len(s) for _, s, _ in species])
        targets = []
        for (_, s, active), offset in zip(species, offsets[:-1]):
            if active is None:
                local = np.arange(len(s))
            else:
                active = np.asarray(active)
                local = np.flatnonzero(active) if active.dtype == np.bool_ else active.astype(np.int64)
            targets.append(local + offset)
        targets = np.concatenate(targets)
        if targets.size == 0:
            return
        tree, moments = build_gravity_tree(positions, masses, softening, leaf_size=self.leaf_size)
        acc, pot = tree_accelerations(tree, moments, positions, masses, softening, active=targets, theta=self.theta,
                                      G=self.G, quadrupole=self.quadrupole, group_size=self.group_size)
        for (_, s, _), lo, hi in zip(species, offsets[:-1], offsets[1:]):
            mine = (targets >= lo) & (targets < hi)
            rows = targets[mine] - lo
            s.acceleration_gravity[rows] = acc[mine]
            s.potential[rows] = pot[mine]
