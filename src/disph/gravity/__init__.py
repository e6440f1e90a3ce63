"""Self-gravity: Barnes–Hut tree with quadrupoles and the symmetrised Plummer softening of
Saitoh & Makino (2012), open (vacuum) boundary; direct summation as the reference.

Typical use, every step::

    tree, moments = build_gravity_tree(x, m, eps)
    acc, pot = tree_accelerations(tree, moments, x, m, eps, active=active, G=G)

In the run loop :class:`TreeGravity` keeps the tree between steps and refreshes it (moments and
enclosing cubes from the drifted positions, theory.md §6.2) on steps with few targets.

Units: any consistent set (length, mass, time), with G given in them; accelerations are
length/time^2 and potentials length^2/time^2.  Softenings are Plummer lengths eps_i, combined
per pair as eps_i^2 + eps_j^2 (theory.md §6.1).  The potential excludes the self term.

Choices beyond theory.md §6.2, all keeping its criterion (l/d < theta from the centre of mass,
10 %-enlarged containment guard, softening criterion) as the floor:
* targets are walked in groups (tree nodes of <= 256 particles, distance taken to the tight box
  of the group's active targets), so each target's list is a refinement of its own walk's; each
  list entry is summed for all the group's targets at once (targets as vector lanes, terms added
  in list order: no reassociation, results independent of the numba cache state);
* accepted cells of <= 2 particles are summed particle by particle (exact, no dearer);
* the pair terms are float32 (positions relative to the group, lengths and masses in power-of-two
  units; ~1e-7 relative, four orders below the truncation error), summed in float32 over blocks of
  64 list entries and in float64 across blocks; the tree, moments, criteria and lists are float64
  (theory.md §6.2, Precision).  A softening below 1e-12 of the tree's size is refused.
"""

from .direct import direct_accelerations, potential_energy
from .moments import SECOND_MOMENT_COMPONENTS, GravityMoments
from .solver import TreeGravity
from .tree_gravity import (
    DEFAULT_GROUP_SIZE,
    DEFAULT_LEAF_SIZE,
    build_gravity_tree,
    compute_moments,
    tree_accelerations,
)

__all__ = [
    "DEFAULT_GROUP_SIZE",
    "DEFAULT_LEAF_SIZE",
    "SECOND_MOMENT_COMPONENTS",
    "GravityMoments",
    "TreeGravity",
    "build_gravity_tree",
    "compute_moments",
    "direct_accelerations",
    "potential_energy",
    "tree_accelerations",
]
