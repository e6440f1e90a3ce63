"""The SPH neighbour loops, generic over the hydro scheme (theory.md §2–5).

Two loops, both gathers over the leaf interaction lists of :mod:`disph.tree`,
``prange`` over leaves, writing only particle i (no races, no atomics):

1. **density** (j with r_ij < H_i): rho, number density n, their H derivatives,
   div v, |curl v|, |grad u|, and the scheme's extra sums; then the scheme's
   ``density_finish`` gives pressure and the force state.
2. **force** (j with r_ij < max(H_i, H_j)): the scheme's pair coefficients in
   the generic equations documented in :mod:`disph.hydro.schemes`, plus the
   artificial viscosity and (optionally) conductivity hooks.

Loops are specialised by closure integers (scheme, kernel, dimension,
periodicity, switches) so unused branches vanish and compiled code is cached.
The loops expect particle arrays in the tree's order (``tree.order`` = identity);
:class:`HydroSolver` takes care of that by reordering the particle set.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..kernels import kernel_dw_over_q, kernel_id, kernel_w
from ..neighbours import (
    NeighbourSettings,
    compact_within,
    compact_within_either,
    fill_distances,
    leaf_candidates,
    smoothing_length_from_tree,
    solve_smoothing_lengths,
)
from ..particles import ParticleSet, check_finite
from ..tree import (
    SERIAL_LIST_LEAVES,
    build_octree,
    identity_order,
    interaction_lists,
    leaf_hmax,
    leaves_with,
    octree_from_structure,
    octree_structure,
    refresh_octree,
    update_node_hmax,
)
from . import schemes
from .conductivity import ConductivityParams, conductivity_pair, conductivity_switch
from .eos import sound_speed
from .viscosity import ViscosityParams, balsara_factor, viscosity_pair

_LOOP_CACHE: dict = {}

TREE_MARGIN = 0.5
"""How far (in cell sides, on each side) a leaf box of a kept tree may grow past its cell before
:meth:`HydroSolver.compute` builds a new tree (see :func:`disph.tree.refresh_octree`; BENCHMARKS.md)."""


@nb.njit(cache=True, parallel=True)
def _predict_inactive(sid, dim, gamma, active, time, div_v, density_time, density_ref, h_ref, state_ref, u_ref, u,
                      density, h, state, pressure, density_scheme, soundspeed):
    """Drift the hydro state of inactive particles to ``time`` (theory.md §7.1): rho and H
    follow div v (d ln rho/dt = -div v, H ~ rho^(-1/D)), the scheme state follows rho and
    the predicted u.  Active particles get only the predicted H, as the first guess of the
    smoothing-length solve (most then need no iteration, e.g. in a Hubble flow)."""
    for i in nb.prange(active.size):
        if h_ref[i] <= 0.0:
            continue  # never evaluated: nothing to drift from
        x = -div_v[i] * (time - density_time[i])
        x = min(max(x, -0.7), 0.7)  # at most a factor 2 between density evaluations
        ratio = math.exp(x)
        h[i] = h_ref[i] * ratio ** (-1.0 / dim)
        if active[i]:
            continue
        density[i] = density_ref[i] * ratio
        energy_ratio = u[i] / u_ref[i]
        s0, s1, p, rho_s = schemes.predict_state(sid, state_ref[i, 0], state_ref[i, 1], density[i], u[i], ratio,
                                                 energy_ratio, gamma)
        state[i, 0] = s0
        state[i, 1] = s1
        pressure[i] = p
        density_scheme[i] = rho_s
        soundspeed[i] = sound_speed(gamma, u[i])


def _make_density_loop(sid, kid, dim, periodic, use_balsara):
    @nb.njit(cache=True, parallel=True)
    def density_loop(active, leaves, offsets, nodes, node_start, node_count, bbox_min, bbox_max, x, v, mass, u, h,
                     box_size, gamma, alpha_cond_max, rho, number_density, div_v, curl_v, grad_u, pressure,
                     density_scheme, force_state, soundspeed, balsara, alpha_cond, neighbour_count):
        for li in nb.prange(leaves.size):
            leaf = leaves[li]
            lo = node_start[leaf]
            hi = lo + node_count[leaf]
            m, centre, rel_x, rel_y, rel_z, index = leaf_candidates(
                dim, periodic, box_size, x, h, active, leaf, li, offsets, nodes, node_start, node_count, bbox_min,
                bbox_max, False)
            if m < 0:
                continue
            r2_buf = np.empty(m)
            within = np.empty(m, dtype=np.int64)
            dx = np.zeros(3)  # components beyond dim stay zero
            for i in range(lo, hi):
                if not active[i]:
                    continue
                h_i = h[i]
                h2 = h_i * h_i
                hinv = 1.0 / h_i
                xi0 = x[i, 0] - centre[0]
                xi1 = x[i, 1] - centre[1]
                xi2 = x[i, 2] - centre[2]
                fill_distances(dim, xi0, xi1, xi2, rel_x, rel_y, rel_z, m, r2_buf)
                rho_i = 0.0
                n_i = 0.0
                drho = 0.0
                dn = 0.0
                a0 = 0.0
                a1 = 0.0
                dvx = 0.0  # sum m_j v_ij . dx F  (F = dW/dr / r without H power)
                cx = 0.0
                cy = 0.0
                cz = 0.0
                gx = 0.0
                gy = 0.0
                gz = 0.0
                count = compact_within(r2_buf, m, h2, within)
                for t in range(count):
                    k = within[t]
                    r2 = r2_buf[k]
                    j = index[k]
                    dx[0] = xi0 - rel_x[k]
                    if dim > 1:
                        dx[1] = xi1 - rel_y[k]
                    if dim > 2:
                        dx[2] = xi2 - rel_z[k]
                    r = math.sqrt(r2)
                    q = r * hinv
                    w = kernel_w(kid, dim, q)
                    w_over_q = kernel_dw_over_q(kid, dim, q)
                    dwh = dim * w + q * q * w_over_q  # = D w + q w'(q)
                    m_j = mass[j]
                    rho_i += m_j * w
                    n_i += w
                    drho += m_j * dwh
                    dn += dwh
                    a0, a1 = schemes.density_pair(sid, a0, a1, m_j, u[j], w, dwh)
                    # grad W = dx w'(q)/(q H^(D+2)); the self pair has dx = 0 and adds nothing
                    f = m_j * w_over_q
                    vx = v[i, 0] - v[j, 0]
                    vy = v[i, 1] - v[j, 1]
                    vz = v[i, 2] - v[j, 2]
                    dvx += f * (vx * dx[0] + vy * dx[1] + vz * dx[2])
                    if dim > 1:
                        cx += f * (vy * dx[2] - vz * dx[1])
                        cy += f * (vz * dx[0] - vx * dx[2])
                        cz += f * (vx * dx[1] - vy * dx[0])
                    du = f * (u[j] - u[i])
                    gx += du * dx[0]
                    gy += du * dx[1]
                    gz += du * dx[2]
                hd = hinv ** dim
                hd1 = hd * hinv
                hd2 = hd1 * hinv
                rho_i *= hd
                n_i *= hd
                drho_dh = -drho * hd1  # theory.md §2: d rho/dH = -(1/H^(D+1)) sum m_j [D w + q w']
                dn_dh = -dn * hd1
                rho[i] = rho_i
                number_density[i] = n_i
                neighbour_count[i] = count
                p_i, dens_i, s0, s1 = schemes.density_finish(
                    sid, a0 * hd, -a1 * hd1, rho_i, n_i, drho_dh, dn_dh, mass[i], u[i], h_i, dim, gamma
                )
                pressure[i] = p_i
                density_scheme[i] = dens_i
                force_state[i, 0] = s0
                force_state[i, 1] = s1
                div_v[i] = -dvx * hd2 / rho_i
                curl = math.sqrt(cx * cx + cy * cy + cz * cz) * hd2 / rho_i
                curl_v[i] = curl
                gnorm = math.sqrt(gx * gx + gy * gy + gz * gz) * hd2 / rho_i
                grad_u[i] = gnorm
                c_i = sound_speed(gamma, u[i])
                soundspeed[i] = c_i
                if use_balsara:
                    balsara[i] = balsara_factor(div_v[i], curl, c_i, h_i)
                else:
                    balsara[i] = 1.0
                alpha_cond[i] = conductivity_switch(h_i, gnorm, u[i], alpha_cond_max)

    return density_loop


def _make_force_loop(sid, kid, dim, periodic, use_conductivity):
    @nb.njit(cache=True, parallel=True)
    def force_loop(active, leaves, offsets, nodes, node_start, node_count, bbox_min, bbox_max, x, v, mass, u, h,
                   box_size, gamma, beta, cond_prefactor, rho, pressure, force_state, soundspeed, balsara, alpha_visc,
                   alpha_cond, acceleration, du_dt, signal_velocity):
        for li in nb.prange(leaves.size):
            leaf = leaves[li]
            lo = node_start[leaf]
            hi = lo + node_count[leaf]
            m, centre, rel_x, rel_y, rel_z, index = leaf_candidates(
                dim, periodic, box_size, x, h, active, leaf, li, offsets, nodes, node_start, node_count, bbox_min,
                bbox_max, True)
            if m < 0:
                continue
            r2_buf = np.empty(m)
            h2_buf = np.empty(m)
            hinv_buf = np.empty(m)
            hpow_buf = np.empty(m)
            within = np.empty(m, dtype=np.int64)
            for k in range(m):
                h_k = h[index[k]]
                h2_buf[k] = h_k * h_k
                hinv_buf[k] = 1.0 / h_k
                hpow_buf[k] = hinv_buf[k] ** (dim + 2)
            dx = np.zeros(3)  # components beyond dim stay zero
            for i in range(lo, hi):
                if not active[i]:
                    continue
                h_i = h[i]
                h2_i = h_i * h_i
                hi_inv = 1.0 / h_i
                hi_d2 = hi_inv ** (dim + 2)
                s0_i = force_state[i, 0]
                s1_i = force_state[i, 1]
                c_i = soundspeed[i]
                ax = 0.0
                ay = 0.0
                az = 0.0
                dudt = 0.0
                vsig_max = 2.0 * c_i  # theory.md §4.4
                xi0 = x[i, 0] - centre[0]
                xi1 = x[i, 1] - centre[1]
                xi2 = x[i, 2] - centre[2]
                fill_distances(dim, xi0, xi1, xi2, rel_x, rel_y, rel_z, m, r2_buf)
                count = compact_within_either(r2_buf, h2_buf, m, h2_i, within)
                for t in range(count):
                    k = within[t]
                    r2 = r2_buf[k]
                    j = index[k]
                    if j == i or r2 == 0.0:
                        continue  # self or coincident: zero kernel gradient
                    dx[0] = xi0 - rel_x[k]
                    if dim > 1:
                        dx[1] = xi1 - rel_y[k]
                    if dim > 2:
                        dx[2] = xi2 - rel_z[k]
                    r = math.sqrt(r2)
                    rinv = 1.0 / r
                    # grad_i W(H) = dx * g with g = w'(q) / (q H^(D+2))
                    g_i = kernel_dw_over_q(kid, dim, r * hi_inv) * hi_d2
                    g_j = kernel_dw_over_q(kid, dim, r * hinv_buf[k]) * hpow_buf[k]
                    m_j = mass[j]
                    coef_a, coef_b = schemes.force_pair(
                        sid, s0_i, s1_i, force_state[j, 0], force_state[j, 1], mass[i], m_j, u[i], u[j], gamma
                    )
                    vx = v[i, 0] - v[j, 0]
                    vy = v[i, 1] - v[j, 1]
                    vz = v[i, 2] - v[j, 2]
                    vdotr = vx * dx[0] + vy * dx[1] + vz * dx[2]
                    g_bar = 0.5 * (g_i + g_j)
                    w_ij = vdotr * rinv
                    c_j = soundspeed[j]
                    visc = viscosity_pair(w_ij, c_i, c_j, rho[i], rho[j], alpha_visc[i], alpha_visc[j],
                                          balsara[i], balsara[j], beta)
                    scalar = m_j * (coef_a * g_i + coef_b * g_j + visc * g_bar)
                    ax -= scalar * dx[0]
                    ay -= scalar * dx[1]
                    az -= scalar * dx[2]
                    dudt += m_j * (coef_a * g_i + 0.5 * visc * g_bar) * vdotr
                    if use_conductivity:
                        # theory.md §5: r_hat . grad_bar W = g_bar r
                        dudt += m_j * conductivity_pair(alpha_cond[i], alpha_cond[j], pressure[i], pressure[j],
                                                        rho[i], rho[j], u[i], u[j], cond_prefactor) * g_bar * r
                    vs = c_i + c_j - beta * min(w_ij, 0.0)
                    if vs > vsig_max:
                        vsig_max = vs
                acceleration[i, 0] = ax
                acceleration[i, 1] = ay
                acceleration[i, 2] = az
                du_dt[i] = dudt
                signal_velocity[i] = vsig_max

    return force_loop


def _loops(sid, kid, dim, periodic, use_balsara, use_conductivity):
    key = (sid, kid, dim, periodic, use_balsara, use_conductivity)
    if key not in _LOOP_CACHE:
        _LOOP_CACHE[key] = (
            _make_density_loop(sid, kid, dim, periodic, use_balsara),
            _make_force_loop(sid, kid, dim, periodic, use_conductivity),
        )
    return _LOOP_CACHE[key]


@dataclass(frozen=True)
class HydroConfig:
    """Everything that defines the hydrodynamics of a run.

    ``scheme``: ``"ssph"`` or ``"disph"``; ``kernel``: ``"wendland_c4"`` or
    ``"cubic_spline"``; ``dim``: 1, 2 or 3; ``gamma``: adiabatic index;
    ``periodic``/``box_size``: periodic box lengths (per dimension) or an open box.
    ``leaf_size``: most particles per tree leaf, the unit of the neighbour loops
    (default 16/32/64 in 1/2/3D: larger leaves share one candidate list among more
    particles, smaller ones scan fewer candidates; 64 is the fastest measured in 3D,
    see BENCHMARKS.md).
    """

    scheme: str = "disph"
    kernel: str = "wendland_c4"
    dim: int = 3
    gamma: float = 5.0 / 3.0
    periodic: bool = False
    box_size: tuple = (0.0, 0.0, 0.0)
    neighbours: NeighbourSettings | None = None
    viscosity: ViscosityParams = field(default_factory=ViscosityParams)
    conductivity: ConductivityParams = field(default_factory=ConductivityParams)
    leaf_size: int | None = None

    def __post_init__(self):
        schemes.scheme_id(self.scheme)
        kernel_id(self.kernel)
        if self.dim not in (1, 2, 3):
            raise ValueError(f"dim must be 1, 2 or 3, got {self.dim}")
        if not (np.isfinite(self.gamma) and self.gamma > 1.0):
            raise ValueError(f"gamma must be > 1, got {self.gamma}")
        if self.leaf_size is None:
            object.__setattr__(self, "leaf_size", {1: 16, 2: 32, 3: 64}[self.dim])
        if int(self.leaf_size) < 1:
            raise ValueError(f"leaf_size must be >= 1, got {self.leaf_size}")
        if self.neighbours is None:
            object.__setattr__(self, "neighbours",
                               NeighbourSettings.for_dimension(self.dim, kernel=self.kernel))
        box = tuple(float(b) for b in np.broadcast_to(np.asarray(self.box_size, dtype=float), (3,))) \
            if np.ndim(self.box_size) == 0 \
            else tuple(float(b) for b in self.box_size) + (0.0,) * (3 - len(self.box_size))
        object.__setattr__(self, "box_size", box)
        if self.periodic and any(b <= 0 for b in box[: self.dim]):
            raise ValueError(f"a periodic box needs positive box_size in {self.dim} dimensions, got {box}")


class HydroSolver:
    """Computes hydro accelerations and du/dt of a gas :class:`ParticleSet`.

    :meth:`compute` reads ``positions``, ``velocities`` (predicted),
    ``internal_energy`` (predicted), ``masses``, ``alpha_visc`` and a first guess of
    ``smoothing_length``, and writes, for the active particles, ``smoothing_length``,
    ``density`` (smoothed SSPH), ``density_scheme``, ``pressure``, ``soundspeed``,
    ``div_v``, ``curl_v``, ``balsara``, ``alpha_cond``, ``force_state``,
    ``neighbour_count``, ``acceleration_hydro``, ``du_dt``, ``signal_velocity``.
    Inactive neighbours contribute with their stored state.

    The particle set is **reordered** into the tree's Morton order (all fields
    together) whenever :meth:`compute` builds a tree: at every call with all particles
    active, and otherwise when the kept tree has degraded (a leaf box grew more than
    ``TREE_MARGIN`` cell sides past its cell, see :func:`disph.tree.refresh_octree`).
    In between, the tree of the last build is kept for the same particle set and only its
    boxes are refreshed at the current positions; :meth:`tree_state` holds what a
    checkpoint needs to continue bit for bit.
    """

    def __init__(self, config: HydroConfig):
        self.config = config
        self._sid = schemes.scheme_id(config.scheme)
        self._kid = kernel_id(config.kernel)
        self._box = np.asarray(config.box_size, dtype=np.float64)
        self._tree = None  # the kept tree (identity order) and the particle set it was built for
        self._tree_owner = None
        self._density_loop, self._force_loop = _loops(
            self._sid, self._kid, config.dim, config.periodic, config.viscosity.balsara and config.dim > 1,
            config.conductivity.enabled,
        )

    def validate(self, gas: ParticleSet) -> None:
        """Raise ValueError naming the field and particle of any unusable input."""
        dim = self.config.dim
        check_finite("positions", gas.positions)
        check_finite("velocities", gas.velocities)
        check_finite("masses", gas.masses, positive=True)
        check_finite("internal_energy", gas.internal_energy, positive=True)
        if self.config.periodic:
            x = gas.positions[:, :dim]
            outside = ((x < 0) | (x >= self._box[:dim])).any(axis=1)
            if outside.any():
                i = int(np.flatnonzero(outside)[0])
                raise ValueError(
                    f"gas particle {i}: position {gas.positions[i, :dim]} lies outside the periodic box "
                    f"[0, {self._box[:dim]}); wrap positions into the box (x % box_size)"
                )
        if dim < 3 and np.any(gas.positions[:, dim:] != 0):
            raise ValueError(f"a {dim}D run needs the unused position components to be zero")

    def _lists(self, tree, h, active):
        """Symmetric interaction lists for the leaves holding active particles."""
        update_node_hmax(tree, h)
        search = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h)
        mask = leaves_with(tree.order, tree.leaves, tree.node_start, tree.node_count, active)
        return interaction_lists(tree, search, symmetric=True, leaf_mask=mask)

    def _run_density(self, tree, offsets, nodes, gas, active):
        cfg = self.config
        self._number_density = getattr(self, "_number_density", None)
        if self._number_density is None or self._number_density.size != len(gas):
            self._number_density = np.empty(len(gas))
        self._density_loop(
            active, tree.leaves, offsets, nodes, tree.node_start, tree.node_count, tree.node_bbox_min,
            tree.node_bbox_max, gas.positions, gas.velocities,
            gas.masses, gas.internal_energy, gas.smoothing_length, self._box, cfg.gamma, cfg.conductivity.alpha_max,
            gas.density, self._number_density, gas.div_v, gas.curl_v, np.empty(len(gas)), gas.pressure,
            gas.density_scheme, gas.force_state, gas.soundspeed, gas.balsara, gas.alpha_cond, gas.neighbour_count,
        )

    def _converged(self, gas) -> np.ndarray:
        settings = self.config.neighbours
        if settings.mode == "count":
            count = gas.neighbour_count
            return (count >= settings.target - settings.tolerance) & (count <= settings.target + settings.tolerance)
        from ..kernels import VOLUME_UNIT_SPHERE

        nsph = VOLUME_UNIT_SPHERE[self.config.dim - 1] * gas.smoothing_length ** self.config.dim * self._number_density
        return np.abs(nsph - settings.target) <= settings.tolerance

    def limited_bins(self, gas: ParticleSet, time_bin: np.ndarray, limit: int,
                     flag: np.ndarray | None = None) -> np.ndarray:
        """``min(time_bin_i, limit + min_j time_bin_j)`` over each flagged particle's neighbours j
        (r < max(H_i, H_j)); unflagged particles keep ``time_bin``.

        The time-step limiter (theory.md §7.4): no particle's step may exceed 2^limit times a
        neighbour's.  Valid right after :meth:`compute`, before particles move (it reuses that
        call's tree and interaction lists).
        """
        return _limited_bins(self, gas, time_bin, int(limit), flag)

    def wake_candidates(self, gas: ParticleSet, time_bin: np.ndarray, limit: int) -> np.ndarray:
        """Inactive particles that may neighbour an active particle of the last :meth:`compute`
        more than ``limit`` bins below their own (a superset of those the limiter must wake)."""
        tree, offsets, nodes, active = self._last_lists
        return _wake_candidates(tree.leaves, offsets, nodes, tree.node_start, tree.node_count, active,
                                np.ascontiguousarray(time_bin, dtype=np.int64), int(limit),
                                tree.node_start.size)

    def restore_lists(self, gas: ParticleSet) -> None:
        """Rebuild the tree and interaction lists of a :meth:`compute` over every particle at the
        current positions and supports, computing nothing else: a run restored from a checkpoint
        at a synchronised time calls :meth:`limited_bins` before its first compute."""
        active = np.ones(len(gas), dtype=np.bool_)
        tree, active = self._tree_for(gas, active)
        offsets, nodes = self._lists(tree, gas.smoothing_length, active)
        self._last_lists = (tree, offsets, nodes, active)

    def tree_state(self) -> dict[str, np.ndarray] | None:
        """The kept tree's structure (:func:`disph.tree.octree_structure`), None if there is none:
        with the particle arrays in their current order it is all :meth:`restore_tree_state` needs."""
        return None if self._tree is None else octree_structure(self._tree)

    def restore_tree_state(self, gas: ParticleSet, state: dict[str, np.ndarray]) -> None:
        """Keep the tree of :meth:`tree_state` for ``gas`` (its arrays in the order they had then)."""
        cfg = self.config
        tree = octree_from_structure(cfg.dim, cfg.periodic, self._box[: cfg.dim], state)
        if tree.num_particles != len(gas):
            raise ValueError(f"stored hydro tree holds {tree.num_particles} particles, the gas {len(gas)}")
        self._tree, self._tree_owner = tree, gas

    def _tree_for(self, gas: ParticleSet, active: np.ndarray | None):
        """The tree of this compute (identity order) and ``active`` in its order.

        All particles active, a new particle set, or a kept tree that degraded: a new tree, the gas
        reordered along it.  Otherwise the kept tree with its boxes refreshed at the current positions.
        """
        cfg = self.config
        tree = self._tree
        if active is not None and tree is not None and self._tree_owner is gas and tree.num_particles == len(gas) \
                and not active.all():
            reach = float(gas.smoothing_length.max()) if cfg.periodic else 0.0
            if refresh_octree(tree, gas.positions, TREE_MARGIN, reach):
                return tree, np.ascontiguousarray(active, dtype=np.bool_)
        tree = build_octree(gas.positions, cfg.dim, cfg.periodic, self._box[: cfg.dim], cfg.leaf_size)
        gas.reorder(tree.order)
        if active is not None:
            active = np.ascontiguousarray(np.asarray(active, dtype=np.bool_)[tree.order])
        tree = identity_order(tree)
        self._tree, self._tree_owner = tree, gas
        return tree, active

    def compute(self, gas: ParticleSet, active: np.ndarray | None = None, validate: bool = True,
                time: float | None = None) -> None:
        """Solve smoothing lengths, run the density and force loops (see class docstring).

        ``time``: current time; when given, inactive particles' density, smoothing length and
        force state are first drifted from their last evaluation to it (block time steps)."""
        cfg = self.config
        if validate:
            self.validate(gas)
        tree, active = self._tree_for(gas, None if active is None else np.asarray(active, dtype=np.bool_))
        if active is None:
            active = np.ones(len(gas), dtype=np.bool_)
        h = gas.smoothing_length
        if time is not None:
            _predict_inactive(self._sid, cfg.dim, cfg.gamma, active, float(time), gas.div_v, gas.density_time,
                              gas.density_reference, gas.smoothing_length_reference, gas.force_state_reference,
                              gas.internal_energy_reference, gas.internal_energy, gas.density, h, gas.force_state,
                              gas.pressure, gas.density_scheme, gas.soundspeed)
        unset = active & ~(h > 0)
        if unset.any():
            # No previous support: start from the number density of each particle's leaf;
            # the solver finds the rest (usually in one pass).
            smoothing_length_from_tree(tree, cfg.neighbours.target, h, unset)
            solve_smoothing_lengths(tree, gas.positions, h, cfg.neighbours, unset)
        offsets, nodes = self._lists(tree, h, active)
        self._run_density(tree, offsets, nodes, gas, active)
        # theory.md §1.4–1.5: only particles whose support misses the neighbour target go
        # through the solver; the density loop above already counted their neighbours.
        unconverged = active & ~self._converged(gas)
        if unconverged.any():
            searched = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h)
            solve_smoothing_lengths(tree, gas.positions, h, cfg.neighbours, unconverged)
            grown = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h) > searched
            if grown.any():  # lists built for smaller supports miss pairs: rebuild
                offsets, nodes = self._lists(tree, h, active)
            self._run_density(tree, offsets, nodes, gas, unconverged)
        self._force_loop(
            active, tree.leaves, offsets, nodes, tree.node_start, tree.node_count, tree.node_bbox_min,
            tree.node_bbox_max, gas.positions, gas.velocities,
            gas.masses, gas.internal_energy, h, self._box, cfg.gamma, cfg.viscosity.beta,
            cfg.conductivity.prefactor, gas.density, gas.pressure, gas.force_state, gas.soundspeed, gas.balsara,
            gas.alpha_visc, gas.alpha_cond, gas.acceleration_hydro, gas.du_dt, gas.signal_velocity,
        )
        self._last_lists = (tree, offsets, nodes, active)
        if time is not None:
            gas.density_time[active] = time
            gas.density_reference[active] = gas.density[active]
            gas.smoothing_length_reference[active] = h[active]
            gas.force_state_reference[active] = gas.force_state[active]
            gas.internal_energy_reference[active] = gas.internal_energy[active]
        bad = active & ~(np.isfinite(gas.du_dt) & np.isfinite(gas.acceleration_hydro).all(axis=1))
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise FloatingPointError(
                f"non-finite hydro force on gas particle {i} (id {gas.ids[i]}): "
                f"h={h[i]:g}, rho={gas.density[i]:g}, u={gas.internal_energy[i]:g}"
            )


_NO_BIN = 1 << 30


@nb.njit(cache=True)
def _leaf_min_bins(leaves, node_start, node_count, time_bin, mask, num_nodes):
    """Smallest time bin of the masked particles in each leaf, indexed by node (_NO_BIN if none)."""
    out = np.full(num_nodes, _NO_BIN, dtype=np.int64)
    for li in range(leaves.size):
        node = leaves[li]
        best = _NO_BIN
        for k in range(node_start[node], node_start[node] + node_count[node]):
            if mask[k]:
                best = min(best, time_bin[k])
        out[node] = best
    return out


@nb.njit(cache=True)
def _wake_candidates(leaves, offsets, nodes, node_start, node_count, active, time_bin, limit, num_nodes):
    # smallest active bin that can reach each leaf, through the active leaves' interaction lists
    active_min = _leaf_min_bins(leaves, node_start, node_count, time_bin, active, num_nodes)
    reach_min = np.full(num_nodes, _NO_BIN, dtype=np.int64)
    for li in range(leaves.size):
        best = active_min[leaves[li]]
        if best == _NO_BIN:
            continue
        for c in range(offsets[li], offsets[li + 1]):
            reach_min[nodes[c]] = min(reach_min[nodes[c]], best)
    flag = np.zeros(active.size, dtype=np.bool_)
    for li in range(leaves.size):
        leaf = leaves[li]
        if reach_min[leaf] == _NO_BIN:
            continue
        for k in range(node_start[leaf], node_start[leaf] + node_count[leaf]):
            flag[k] = (not active[k]) and time_bin[k] > reach_min[leaf] + limit
    return flag


@nb.njit(inline="always", cache=True)
def _limit_leaf(li, dim, periodic, flag, leaves, offsets, nodes, node_start, node_count, bbox_min, bbox_max, x, h,
                box_size, time_bin, leaf_min_bin, limit, out):
    leaf = leaves[li]
    # Skip leaves that no candidate leaf can limit (the common case).
    reach = _NO_BIN
    for c in range(offsets[li], offsets[li + 1]):
        reach = min(reach, leaf_min_bin[nodes[c]])
    needed = False
    for i in range(node_start[leaf], node_start[leaf] + node_count[leaf]):
        if flag[i] and time_bin[i] > reach + limit:
            needed = True
    if not needed:
        return
    m, centre, rel_x, rel_y, rel_z, index = leaf_candidates(
        dim, periodic, box_size, x, h, flag, leaf, li, offsets, nodes, node_start, node_count, bbox_min,
        bbox_max, True)
    if m < 0:
        return
    r2_buf = np.empty(m)
    h2_buf = np.empty(m)
    bin_buf = np.empty(m, dtype=np.int64)
    for k in range(m):
        h2_buf[k] = h[index[k]] * h[index[k]]
        bin_buf[k] = time_bin[index[k]]
    for i in range(node_start[leaf], node_start[leaf] + node_count[leaf]):
        if not flag[i] or time_bin[i] <= reach + limit:
            continue
        best = time_bin[i]
        h2_i = h[i] * h[i]
        fill_distances(dim, x[i, 0] - centre[0], x[i, 1] - centre[1], x[i, 2] - centre[2], rel_x, rel_y, rel_z,
                       m, r2_buf)
        for k in range(m):  # branch-free minimum over the pairs r < max(H_i, H_j)
            candidate = bin_buf[k] if r2_buf[k] < max(h2_i, h2_buf[k]) else best
            best = min(best, candidate)
        out[i] = min(time_bin[i], best + limit)


@nb.njit(cache=True, parallel=True)
def _limited_bins_loop(dim, periodic, flag, leaves, offsets, nodes, node_start, node_count, bbox_min, bbox_max,
                       x, h, box_size, time_bin, leaf_min_bin, limit, out):
    for li in nb.prange(leaves.size):
        _limit_leaf(li, dim, periodic, flag, leaves, offsets, nodes, node_start, node_count, bbox_min, bbox_max, x,
                    h, box_size, time_bin, leaf_min_bin, limit, out)


@nb.njit(cache=True)
def _limited_bins_loop_serial(dim, periodic, flag, leaves, offsets, nodes, node_start, node_count, bbox_min,
                              bbox_max, x, h, box_size, time_bin, leaf_min_bin, limit, out):
    """:func:`_limited_bins_loop` on one thread, for a few flagged leaves."""
    for li in range(leaves.size):
        _limit_leaf(li, dim, periodic, flag, leaves, offsets, nodes, node_start, node_count, bbox_min, bbox_max, x,
                    h, box_size, time_bin, leaf_min_bin, limit, out)


def _limited_bins(solver: HydroSolver, gas: ParticleSet, time_bin: np.ndarray, limit: int,
                  flag: np.ndarray | None) -> np.ndarray:
    cfg = solver.config
    tree, offsets, nodes, last_active = solver._last_lists
    h = gas.smoothing_length
    flags = np.ones(len(gas), dtype=np.bool_) if flag is None else np.ascontiguousarray(flag, dtype=np.bool_)
    mask = leaves_with(tree.order, tree.leaves, tree.node_start, tree.node_count, flags)
    if (flags & ~last_active).any():  # lists of the last compute do not cover every flagged leaf
        search = leaf_hmax(tree.order, tree.leaves, tree.node_start, tree.node_count, h)
        offsets, nodes = interaction_lists(tree, search, symmetric=True, leaf_mask=mask)
    bins = np.ascontiguousarray(time_bin, dtype=np.int64)
    out = bins.copy()
    leaf_min = _leaf_min_bins(tree.leaves, tree.node_start, tree.node_count, bins,
                              np.ones(bins.size, dtype=np.bool_), tree.node_start.size)
    loop = _limited_bins_loop_serial if np.count_nonzero(mask) < SERIAL_LIST_LEAVES else _limited_bins_loop
    loop(cfg.dim, cfg.periodic, flags, tree.leaves, offsets, nodes, tree.node_start,
                       tree.node_count, tree.node_bbox_min, tree.node_bbox_max, gas.positions, h,
                       solver._box, bins, leaf_min, limit, out)
    return out
