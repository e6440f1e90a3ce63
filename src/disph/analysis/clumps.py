"""Self-bound clump finder (seed Appendix D, a SUBFIND-like excursion-set sweep) and clump diagnostics.

Steps (theory.md §9.4), for all particles within a radius (R200) of the centre:

1. Densities per species from the 128 nearest particles of the same species
   (gas from gas, dark matter from dark matter, seed Eq. 4 with Wendland C4); these 128
   are the particle's "local particles".
2. Descending-density sweep: each particle is compared with its local particles, i.e. the
   ``n_link`` = 128 nearest of its own species, by its own species' density.  Among the
   already-processed (denser) ones, take the two densest.  None → new group (a peak); only one,
   or both in one group → join it; two different groups → saddle point: **both** groups are
   registered as clump candidates (if they have at least ``min_particles``), the two are merged
   and the particle joins.  Gas and dark matter therefore form separate groups, as in the
   seed: a baryonic clump is one held together by its own gas (seed Fig. 25).  Groups are linked
   lists, so a candidate is stored as a (head, length) segment of the final chain order.
   ``linking="all"`` with ``saddle="smaller"`` and ``n_link=32`` is the earlier variant of this
   module (any-species links, ordering by the summed density rho_gas + rho_dm, only the smaller
   group registered at a saddle), kept for comparison.
3. Iterative unbinding of every candidate (mean velocity removed, members' own
   softened potential, at most 10 % of the members removed per pass).
4. Candidates with at least ``min_particles`` bound particles are kept; every particle
   belongs to the smallest kept clump containing it (processing by increasing size).
   What a larger candidate keeps after its smaller clumps are taken out is unbound
   again on its own, and dropped if fewer than ``min_particles`` remain bound.  A candidate
   that is a later, larger copy of a kept group of the same peak (same head: the larger partner
   registered again at a later saddle or at the end) replaces that copy when its own bound part
   is at least as large **[choice]**, so a peak is one clump at its largest bound extent, not
   a nest of near-copies.

Units: kpc, Msun, km/s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple

import numba as nb
import numpy as np

from .halo import warn
from .potential import potential_from_sources, species_softening_squared, unbind
from .sph import DEFAULT_NEIGHBOURS, gas_entropy, gather_density, query_workers, species_tree

DEFAULT_MIN_PARTICLES = 64
DEFAULT_LINK_NEIGHBOURS = DEFAULT_NEIGHBOURS
LINKING_CHOICES = ("species", "all")
SADDLE_CHOICES = ("both", "smaller")
UNBINDING_THETA = 0.7
"""Tree opening angle for unbinding: potential errors ~1e-3 |phi| only matter for members with
|E| < 1e-3 |phi|, which is immaterial for a bound/unbound decision."""


# The helpers of _sweep are inlined into it: as separate kernels they add ~0.4 s CPU to a cold-cache compile.
@nb.njit(cache=True, inline="always")
def _two_densest_before(i, r, rank, neighbours):
    """The two local particles of ``i`` that come before rank ``r`` in the sweep, densest first (-1: none)."""
    n = rank.shape[0]
    best1 = -1
    best2 = -1
    r1 = n
    r2 = n
    for kk in range(neighbours.shape[1]):
        j = neighbours[i, kk]
        if j < 0:
            continue
        rj = rank[j]
        if rj < r:
            if rj < r1:
                best2 = best1
                r2 = r1
                best1 = j
                r1 = rj
            elif rj < r2:
                best2 = j
                r2 = rj
    return best1, best2


@nb.njit(cache=True, inline="always")
def _merge_at_saddle(ha, hb, head, nxt, tail, length, cand_head, cand_len, n_cand, min_length, register_both):
    """Register the groups of heads ``ha`` and ``hb`` as candidates and merge them; returns (head, n_cand).

    The smaller group (ties: the larger head) is always registered, the larger only if ``register_both``.
    """
    if length[hb] > length[ha] or (length[hb] == length[ha] and hb < ha):
        ha, hb = hb, ha
    if length[hb] >= min_length:
        cand_head[n_cand] = hb
        cand_len[n_cand] = length[hb]
        n_cand += 1
    if register_both and length[ha] >= min_length:
        cand_head[n_cand] = ha
        cand_len[n_cand] = length[ha]
        n_cand += 1
    nxt[tail[ha]] = hb
    tail[ha] = tail[hb]
    length[ha] += length[hb]
    s = hb
    while s >= 0:
        head[s] = ha
        s = nxt[s]
    return ha, n_cand


@nb.njit(cache=True)
def _sweep(order, rank, neighbours, min_length, register_both):
    """Excursion-set sweep.  Returns (candidate heads, candidate lengths, chain order, chain position).

    At a saddle both groups are registered if ``register_both``, else only the smaller.
    """
    n = order.shape[0]
    head = np.full(n, -1, np.int64)
    nxt = np.full(n, -1, np.int64)
    tail = np.zeros(n, np.int64)
    length = np.zeros(n, np.int64)
    cand_head = np.empty(2 * n, np.int64)
    cand_len = np.empty(2 * n, np.int64)
    n_cand = 0
    for r in range(n):
        i = order[r]
        best1, best2 = _two_densest_before(i, r, rank, neighbours)
        if best1 < 0:  # a peak: a new group
            head[i] = i
            tail[i] = i
            length[i] = 1
            continue
        h = head[best1]
        if best2 >= 0 and head[best2] != h:
            h, n_cand = _merge_at_saddle(h, head[best2], head, nxt, tail, length, cand_head, cand_len, n_cand,
                                         min_length, register_both)
        head[i] = h
        nxt[tail[h]] = i
        tail[h] = i
        length[h] += 1
    # every final group is a candidate too; lay the groups out one after the other
    chain = np.empty(n, np.int64)
    position = np.empty(n, np.int64)
    filled = 0
    for i in range(n):
        if head[i] == i:
            if length[i] >= min_length:
                cand_head[n_cand] = i
                cand_len[n_cand] = length[i]
                n_cand += 1
            s = i
            while s >= 0:
                chain[filled] = s
                position[s] = filled
                filled += 1
                s = nxt[s]
    return cand_head[:n_cand], cand_len[:n_cand], chain, position


@dataclass
class ClumpCatalogue:
    """Self-bound clumps, most massive first.

    mass, gas_mass: Msun; n_particles, n_gas; position: (n, 3) kpc, the member with
    the highest local density; centre_of_mass: (n, 3) kpc; velocity: (n, 3) km/s
    (mass-weighted mean); distance: kpc from ``cluster_centre``; is_host: the most
    massive clump when it peaks at the cluster centre (the cluster itself); gas_ids / dm_ids:
    particle IDs per clump.
    """

    mass: np.ndarray
    gas_mass: np.ndarray
    n_particles: np.ndarray
    n_gas: np.ndarray
    position: np.ndarray
    centre_of_mass: np.ndarray
    velocity: np.ndarray
    distance: np.ndarray
    is_host: np.ndarray
    gas_ids: list = field(default_factory=list)
    dm_ids: list = field(default_factory=list)
    cluster_centre: np.ndarray = field(default_factory=lambda: np.full(3, np.nan))
    radius: float = math.nan
    redshift: float = math.nan
    time_gyr: float = math.nan
    n_candidates: int = 0

    def __len__(self) -> int:
        return int(self.mass.size)

    @classmethod
    def empty(cls, cluster_centre=None, radius=math.nan, redshift=math.nan, time_gyr=math.nan, n_candidates=0):
        """A catalogue without clumps."""
        z = np.zeros(0)
        return cls(z, z.copy(), np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros((0, 3)), np.zeros((0, 3)),
                   np.zeros((0, 3)), z.copy(), np.zeros(0, bool), [], [],
                   np.full(3, np.nan) if cluster_centre is None else np.asarray(cluster_centre, dtype=float),
                   radius, redshift, time_gyr, n_candidates)

    def substructure(self) -> np.ndarray:
        """Indices of the clumps other than the host."""
        return np.flatnonzero(~self.is_host)

    def summary_rows(self) -> list[dict]:
        """One dict per clump (for CSV/JSON)."""
        rows = []
        for k in range(len(self)):
            rows.append({
                "mass_msun": float(self.mass[k]), "gas_mass_msun": float(self.gas_mass[k]),
                "n_particles": int(self.n_particles[k]), "n_gas": int(self.n_gas[k]),
                "x_kpc": float(self.position[k, 0]), "y_kpc": float(self.position[k, 1]),
                "z_kpc": float(self.position[k, 2]), "vx_kms": float(self.velocity[k, 0]),
                "vy_kms": float(self.velocity[k, 1]), "vz_kms": float(self.velocity[k, 2]),
                "distance_kpc": float(self.distance[k]), "is_host": bool(self.is_host[k]),
            })
        return rows


def _merge_neighbours(dist: np.ndarray, idx: np.ndarray, n_link: int) -> np.ndarray:
    """(n, n_link) nearest other particles from per-species candidate lists (-1: outside the set or none)."""
    n = dist.shape[0]
    own = idx == np.arange(n)[:, None]
    dist = np.where(own | (idx < 0), np.inf, dist)
    order = np.argsort(dist, axis=1, kind="stable")[:, :n_link]
    chosen = np.take_along_axis(idx, order, axis=1)
    chosen[~np.isfinite(np.take_along_axis(dist, order, axis=1))] = -1
    return np.ascontiguousarray(chosen)


class _Members(NamedTuple):
    """The particles within the radius, gas first, as flat arrays (kpc, km/s, Msun, kpc^2)."""

    positions: np.ndarray
    velocities: np.ndarray
    masses: np.ndarray
    is_gas: np.ndarray
    ids: np.ndarray
    eps2: np.ndarray


def _blocks_within(snap, centre, radius: float) -> list:
    """(species, is_gas, indices of its particles within ``radius`` of ``centre``), gas first."""
    blocks = []
    for part, is_gas in ((snap.gas, True), (snap.dm, False)):
        if part is None:
            continue
        sel = np.flatnonzero(((part.positions - centre) ** 2).sum(axis=1) < radius * radius)
        blocks.append((part, is_gas, sel))
    return blocks


def _members(snap, blocks: list, softening_dm, softening_gas) -> _Members:
    overrides = {True: softening_gas, False: softening_dm}
    return _Members(
        positions=np.concatenate([b[0].positions[b[2]] for b in blocks]),
        velocities=np.concatenate([b[0].velocities[b[2]] for b in blocks]),
        masses=np.concatenate([b[0].masses[b[2]] for b in blocks]),
        is_gas=np.concatenate([np.full(b[2].size, b[1]) for b in blocks]),
        ids=np.concatenate([b[0].particle_ids[b[2]] for b in blocks]),
        eps2=np.concatenate([species_softening_squared(snap, b[0], overrides[b[1]])[b[2]] for b in blocks]),
    )


def _local_densities(snap, blocks, n_total: int, n_neighbours: int, n_link: int, linking: str):
    """Step 1: per-species densities; the same queries give each particle's nearest of each species.

    Returns (own-species density, summed density, candidate distances, candidate member indices);
    with ``linking="species"`` only the particle's own species is queried.
    """
    subset_index = {}
    offset = 0
    for part, part_is_gas, sel in blocks:
        lookup = np.full(part.count, -1, dtype=np.int64)
        lookup[sel] = offset + np.arange(sel.size)
        subset_index[part_is_gas] = lookup
        offset += sel.size
    own_density = np.zeros(n_total)
    total_density = np.zeros(n_total)
    n_columns = 2 * (n_link + 1) if linking == "all" else n_link + 1
    near_dist = np.full((n_total, n_columns), np.inf)
    near_idx = np.full((n_total, n_columns), -1, dtype=np.int64)
    known_gas_density = None
    if snap.gas is not None:
        known_gas_density = snap.gas.density if snap.gas.density is not None else snap.cache.get("gas_density")
    offset = 0
    for part, part_is_gas, sel in blocks:
        points = part.positions[sel]
        rows = slice(offset, offset + sel.size)
        column = 0
        for other, other_is_gas in ((snap.gas, True), (snap.dm, False)):
            if other is None or (linking == "species" and other_is_gas != part_is_gas):
                continue
            tree = species_tree(snap, "gas" if other_is_gas else "dm")
            if other_is_gas == part_is_gas and part_is_gas and known_gas_density is not None:
                rho = known_gas_density[sel]  # the SSPH density is known: only the neighbours are needed
                dist, idx = tree.query(points, k=min(n_link + 1, other.count), workers=query_workers())
                dist, idx = dist.reshape(sel.size, -1), idx.reshape(sel.size, -1)
            else:
                rho, _, _, dist, idx = gather_density(other.positions, other.masses, points,
                                                      max(n_neighbours, n_link), tree=tree, keep_nearest=n_link + 1)
            total_density[rows] += rho
            if other_is_gas == part_is_gas:
                own_density[rows] = rho
            width = dist.shape[1]
            near_dist[rows, column:column + width] = dist
            near_idx[rows, column:column + width] = subset_index[other_is_gas][idx]
            column += width
        offset += sel.size
    return own_density, total_density, near_dist, near_idx


def _bound_candidates(pairs, chain, chain_pos, m: _Members, min_particles: int, max_unbind_fraction: float,
                      theta: float) -> list:
    """Step 3: (head, bound members, their potential) of every candidate that keeps >= min_particles bound."""
    bound_sets = []
    for length, head in pairs:
        start = chain_pos[head]
        members = chain[start:start + length]
        mask, phi = unbind(m.positions[members], m.velocities[members], m.masses[members], m.eps2[members],
                           max_fraction=max_unbind_fraction, min_count=min_particles, theta=theta,
                           return_potential=True)
        if np.count_nonzero(mask) >= min_particles:
            bound_sets.append((head, members[mask], phi[mask]))
    return bound_sets


def _exclusive_clumps(bound_sets: list, m: _Members, min_particles: int, max_unbind_fraction: float,
                      theta: float) -> list:
    """Step 4: exclusive membership, smallest first; a later copy of the same peak replaces the earlier."""
    positions, velocities, masses, eps2 = m.positions, m.velocities, m.masses, m.eps2
    bound_sets.sort(key=lambda item: item[1].size)
    owner = np.full(positions.shape[0], -1, dtype=np.int64)  # index into `kept` of the clump holding each particle
    kept = []  # (head, members) or None once replaced
    for head, members, phi in bound_sets:
        holders = owner[members]
        same_peak = [k for k in np.unique(holders[holders >= 0]) if kept[k][0] == head]
        released = np.isin(holders, same_peak)
        taken = (holders >= 0) & ~released
        own = members[~taken]
        if min_particles <= own.size < members.size:
            # smaller clumps of other peaks took part of it: what is left must be self-bound on its
            # own; its potential is the candidate's minus that of the particles taken away
            lost = members[taken]
            phi_own = phi[~taken] - potential_from_sources(positions[lost], masses[lost], eps2[lost],
                                                           positions[own], eps2[own], theta)
            own = own[unbind(positions[own], velocities[own], masses[own], eps2[own],
                             max_fraction=max_unbind_fraction, min_count=min_particles, theta=theta,
                             initial_potential=phi_own)]
        previous = sum(kept[k][1].size for k in same_peak)
        if own.size >= min_particles and own.size >= previous:
            for k in same_peak:
                owner[kept[k][1]] = -1
                kept[k] = None
            owner[own] = len(kept)
            kept.append((head, own))
    return [entry[1] for entry in kept if entry is not None]


def _catalogue(clumps: list, m: _Members, density, cluster_centre, radius: float, host_fraction: float,
               n_candidates: int, meta: dict, linking: str) -> ClumpCatalogue:
    """The catalogue of ``clumps`` (member index arrays), most massive first."""
    positions, velocities, masses, is_gas, ids = m.positions, m.velocities, m.masses, m.is_gas, m.ids
    n_clumps = len(clumps)
    mass = np.array([masses[c].sum() for c in clumps])
    gas_mass = np.array([masses[c][is_gas[c]].sum() for c in clumps])
    n_gas = np.array([np.count_nonzero(is_gas[c]) for c in clumps])
    peak = np.array([positions[c[np.argmax(density[c])]] for c in clumps])
    com = np.array([(masses[c, None] * positions[c]).sum(axis=0) / masses[c].sum() for c in clumps])
    vel = np.array([(masses[c, None] * velocities[c]).sum(axis=0) / masses[c].sum() for c in clumps])
    order_out = np.argsort(-mass, kind="stable")
    mass, gas_mass, n_gas, peak, com, vel = (a[order_out] for a in (mass, gas_mass, n_gas, peak, com, vel))
    clumps = [clumps[k] for k in order_out]
    distance = np.sqrt(((peak - cluster_centre) ** 2).sum(axis=1))
    # the host is the most massive clump if it peaks at the cluster centre (within 10 % of the radius);
    # with species linking every clump holds one species, and the cluster is found once per species
    is_host = np.zeros(n_clumps, bool)
    gas_only = n_gas == np.array([c.size for c in clumps])
    for group in ((gas_only, ~gas_only) if linking == "species" else (np.ones(n_clumps, bool),)):
        if np.any(group):
            first = int(np.flatnonzero(group)[0])  # clumps are sorted by mass
            is_host[first] = distance[first] < host_fraction * radius
    return ClumpCatalogue(
        mass=mass,
        gas_mass=gas_mass,
        n_particles=np.array([c.size for c in clumps]),
        n_gas=n_gas,
        position=peak,
        centre_of_mass=com,
        velocity=vel,
        distance=distance,
        is_host=is_host,
        gas_ids=[ids[c][is_gas[c]] for c in clumps],
        dm_ids=[ids[c][~is_gas[c]] for c in clumps],
        n_candidates=n_candidates,
        **meta,
    )


def find_clumps(snap, centre, radius: float, *, n_neighbours: int = DEFAULT_NEIGHBOURS,
                n_link: int = DEFAULT_LINK_NEIGHBOURS, min_particles: int = DEFAULT_MIN_PARTICLES,
                max_unbind_fraction: float = 0.1, softening_dm: float | None = None,
                softening_gas: float | None = None, theta: float = UNBINDING_THETA,
                cluster_centre=None, host_fraction: float = 0.1, linking: str = "species",
                saddle: str = "both") -> ClumpCatalogue:
    """Find self-bound clumps among the particles within ``radius`` (kpc, normally R200) of ``centre``.

    ``linking``: ``"species"`` (seed Appendix D: local particles and densities of the particle's own
    species) or ``"all"`` (any-species links, summed density); ``saddle``: ``"both"`` (seed) or
    ``"smaller"`` groups registered at a saddle.  Potentials use the snapshot's softenings, or
    ``softening_dm`` / ``softening_gas`` (kpc) where given.  ``cluster_centre`` (default ``centre``)
    is the point distances are measured from.  The most massive clump (with species linking: the
    most massive of each species) is flagged as the host (the cluster itself) when its density peak
    lies within ``host_fraction * radius`` of ``cluster_centre``.  Returns an empty catalogue with a
    warning when nothing qualifies.
    The steps are those of the module docstring.
    """
    centre = np.asarray(centre, dtype=np.float64)
    cluster_centre = centre if cluster_centre is None else np.asarray(cluster_centre, dtype=np.float64)
    meta = dict(cluster_centre=cluster_centre, radius=radius, redshift=snap.redshift, time_gyr=snap.time_gyr)
    if linking not in LINKING_CHOICES or saddle not in SADDLE_CHOICES:
        raise ValueError(f"linking must be one of {LINKING_CHOICES} (got {linking!r}) and saddle one of "
                         f"{SADDLE_CHOICES} (got {saddle!r})")
    if not (np.isfinite(radius) and radius > 0 and np.all(np.isfinite(centre))):
        warn(f"clump finder skipped: radius {radius!r} or centre {centre!r} undefined; no clumps")
        return ClumpCatalogue.empty(**meta)
    if min_particles < 2 or not 0 < max_unbind_fraction <= 1 or n_link < 2:
        raise ValueError("min_particles and n_link must be >= 2 and max_unbind_fraction in (0, 1]")
    blocks = _blocks_within(snap, centre, radius)
    n_total = sum(b[2].size for b in blocks)
    if n_total < min_particles:
        warn(f"only {n_total} particles within {radius:.4g} kpc: fewer than min_particles = {min_particles}; no clumps")
        return ClumpCatalogue.empty(**meta)
    members = _members(snap, blocks, softening_dm, softening_gas)
    own_density, total_density, near_dist, near_idx = _local_densities(snap, blocks, n_total, n_neighbours, n_link,
                                                                       linking)
    # ---- step 2: sweep ----
    density = own_density if linking == "species" else total_density
    order = np.argsort(-density, kind="stable")
    rank = np.empty(n_total, np.int64)
    rank[order] = np.arange(n_total)
    neighbours = _merge_neighbours(near_dist, near_idx, n_link)
    cand_head, cand_len, chain, chain_pos = _sweep(order, rank, neighbours, min_particles, saddle == "both")
    pairs = np.unique(np.stack([cand_len, cand_head], axis=1), axis=0)  # ascending length, no duplicates
    n_candidates = int(pairs.shape[0])

    bound_sets = _bound_candidates(pairs, chain, chain_pos, members, min_particles, max_unbind_fraction, theta)
    clumps = _exclusive_clumps(bound_sets, members, min_particles, max_unbind_fraction, theta)
    if not clumps:
        warn(f"no self-bound clump with >= {min_particles} particles within {radius:.4g} kpc "
             f"({n_candidates} candidates examined)")
        return ClumpCatalogue.empty(n_candidates=n_candidates, **meta)
    return _catalogue(clumps, members, density, cluster_centre, radius, host_fraction, n_candidates, meta, linking)


# ----------------------------------------------------------------------------------------------
# Diagnostics built on catalogues (seed Figs. 13–16, 24, 25)
# ----------------------------------------------------------------------------------------------


def cumulative_mass_function(masses) -> tuple[np.ndarray, np.ndarray]:
    """(M sorted descending, N(>= M)) for a cumulative mass function plot."""
    m = np.sort(np.asarray(masses, dtype=np.float64)[np.asarray(masses) > 0])[::-1]
    return m, np.arange(1, m.size + 1)


def substructure_mass_functions(catalogue: ClumpCatalogue):
    """Cumulative mass functions of all non-host clumps (total mass) and of their baryons (Figs. 24, 25)."""
    sub = catalogue.substructure()
    return cumulative_mass_function(catalogue.mass[sub]), cumulative_mass_function(catalogue.gas_mass[sub])


def stack_gas_mass_distance(catalogues, r200s=None) -> tuple[np.ndarray, np.ndarray]:
    """Distances (kpc) and gas masses (Msun) of non-host gas-bearing clumps, stacked over snapshots (Fig. 16).

    With ``r200s`` (one per catalogue) only clumps inside R200 are kept.
    """
    distances, gas_masses = [], []
    for k, cat in enumerate(catalogues):
        sub = cat.substructure()
        keep = sub[cat.gas_mass[sub] > 0]
        if r200s is not None and np.isfinite(r200s[k]):
            keep = keep[cat.distance[keep] < r200s[k]]
        distances.append(cat.distance[keep])
        gas_masses.append(cat.gas_mass[keep])
    if not distances:
        return np.zeros(0), np.zeros(0)
    return np.concatenate(distances), np.concatenate(gas_masses)


def select_tracking_clump(catalogue: ClumpCatalogue, snap, r200: float, entropy_threshold: float = -4.5):
    """Index of the non-host clump inside R200 holding the most gas with s < ``entropy_threshold``.

    The seed's representative clump (§4.4.2) is a low-entropy clump inside R200;
    returns None if no clump qualifies.
    """
    if snap.gas is None or len(catalogue) == 0:
        return None
    s = gas_entropy(snap)
    order = np.argsort(snap.gas.particle_ids)
    sorted_ids = snap.gas.particle_ids[order]
    best, best_mass = None, 0.0
    for k in catalogue.substructure():
        if not (catalogue.distance[k] < r200) or catalogue.gas_ids[k].size == 0:
            continue
        where = order[np.searchsorted(sorted_ids, catalogue.gas_ids[k])]
        low = s[where] < entropy_threshold
        mass = float(snap.gas.masses[where][low].sum())
        if mass > best_mass:
            best, best_mass = k, mass
    return best


@dataclass
class ClumpTrack:
    """A set of particles followed through snapshots by ID (seed Fig. 15).

    Per snapshot: redshift, time_gyr, distance (kpc) of the entropy-weighted centre
    from the cluster centre; radius_25/50/75 (kpc) enclosing 25/50/75 % of the members'
    mass about that centre; entropy_mean, entropy_p10, entropy_p90 of the gas members;
    n_found members present.
    """

    redshift: np.ndarray
    time_gyr: np.ndarray
    distance: np.ndarray
    radius_25: np.ndarray
    radius_50: np.ndarray
    radius_75: np.ndarray
    entropy_mean: np.ndarray
    entropy_p10: np.ndarray
    entropy_p90: np.ndarray
    n_found: np.ndarray


def _mass_radii(distances, masses, fractions):
    order = np.argsort(distances)
    cumulative = np.cumsum(masses[order]) / masses.sum()
    return np.interp(fractions, cumulative, distances[order])


def clump_state(snap, cluster_centre, gas_ids, dm_ids=()):
    """One row of a :class:`ClumpTrack` for one snapshot (dict)."""
    gas_ids = np.asarray(gas_ids, dtype=np.int64)
    dm_ids = np.asarray(dm_ids, dtype=np.int64)
    pos, mass = [], []
    s_members = np.zeros(0)
    gas_pos = np.zeros((0, 3))
    if snap.gas is not None and gas_ids.size:
        sel = np.isin(snap.gas.particle_ids, gas_ids)
        gas_pos = snap.gas.positions[sel]
        s_members = gas_entropy(snap)[sel]
        pos.append(gas_pos)
        mass.append(snap.gas.masses[sel])
    if snap.dm is not None and dm_ids.size:
        sel = np.isin(snap.dm.particle_ids, dm_ids)
        pos.append(snap.dm.positions[sel])
        mass.append(snap.dm.masses[sel])
    pos = np.concatenate(pos) if pos else np.zeros((0, 3))
    mass = np.concatenate(mass) if mass else np.zeros(0)
    row = dict(redshift=snap.redshift, time_gyr=snap.time_gyr, n_found=int(mass.size))
    nan_row = dict(distance=math.nan, radius_25=math.nan, radius_50=math.nan, radius_75=math.nan,
                   entropy_mean=math.nan, entropy_p10=math.nan, entropy_p90=math.nan)
    if mass.size == 0:
        warn(f"none of the tracked particles is present in snapshot {snap.name}")
        row.update(nan_row)
        return row
    finite = np.isfinite(s_members)
    if np.any(finite):
        # entropy-weighted centre [choice]: weights exp(-(s - s_min)) favour the cold core
        w = np.exp(-(s_members[finite] - s_members[finite].min()))
        centre = (w[:, None] * gas_pos[finite]).sum(axis=0) / w.sum()
    else:
        centre = (mass[:, None] * pos).sum(axis=0) / mass.sum()
    r = np.sqrt(((pos - centre) ** 2).sum(axis=1))
    r25, r50, r75 = _mass_radii(r, mass, [0.25, 0.5, 0.75])
    row.update(distance=float(np.sqrt(((centre - np.asarray(cluster_centre)) ** 2).sum())),
               radius_25=float(r25), radius_50=float(r50), radius_75=float(r75))
    if np.any(finite):
        sf = s_members[finite]
        row.update(entropy_mean=float(sf.mean()), entropy_p10=float(np.percentile(sf, 10)),
                   entropy_p90=float(np.percentile(sf, 90)))
    else:
        row.update({k: math.nan for k in ("entropy_mean", "entropy_p10", "entropy_p90")})
    return row


def track_clump(snapshots, cluster_centres, gas_ids, dm_ids=()) -> ClumpTrack:
    """Follow particles (by ID) through ``snapshots`` (Snapshot), distances from ``cluster_centres``."""
    rows = [clump_state(s, c, gas_ids, dm_ids) for s, c in zip(snapshots, cluster_centres, strict=True)]
    return track_from_rows(rows)


def track_from_rows(rows) -> ClumpTrack:
    """Assemble a :class:`ClumpTrack` from :func:`clump_state` rows."""
    keys = ("redshift", "time_gyr", "distance", "radius_25", "radius_50", "radius_75", "entropy_mean",
            "entropy_p10", "entropy_p90", "n_found")
    return ClumpTrack(**{k: np.array([r[k] for r in rows]) for k in keys})
