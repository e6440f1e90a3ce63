"""Kernel-interpolated maps of gas density, temperature, entropy and pressure (seed Figs. 1–3, 10, 11).

Two kinds, on a square grid of side 2R centred on a point (R normally R200), in the
plane perpendicular to ``axis``:

* ``slice`` — at every pixel centre x in the plane through the centre, the gather
  estimate of seed Eq. 4, rho(x) = sum_j m_j W(|x - x_j|, H_x), with H_x holding
  the 128 nearest gas particles (theory.md §9.5); temperature and entropy are the
  kernel-weighted means sum m_j T_j W / sum m_j W; pressure is
  (gamma - 1) sum_j m_j u_j W (Msun kpc^-3 (km/s)^2).
* ``projection`` — line-of-sight integrals over |dz| < R: every particle spreads its
  mass over the pixels inside its support radius H_j with the column-integrated
  Wendland C4 kernel, normalised over the pixels of its footprint so that mass is
  conserved exactly (kernels smaller than a pixel go to their pixel).  Density is
  the surface density (Msun/kpc^2); temperature and entropy are mass-weighted
  means along the line of sight; pressure is the column integral
  (gamma - 1) sum m_j u_j / A (Msun kpc^-2 (km/s)^2).

Pixels whose centre lies beyond R from the centre are NaN when ``mask_outside`` is
set, which reproduces the seed's round maps "within R200".
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numba as nb
import numpy as np

from ..kernels import kernel_norm
from .halo import warn
from .sph import DEFAULT_NEIGHBOURS, gas_entropy, gas_support, gas_temperature, gather_density, species_tree

QUANTITIES = ("density", "temperature", "entropy", "pressure")
KINDS = ("slice", "projection")
DEFAULT_PIXEL_SIZE = 60.0
"""Default pixel side in kpc (the seed's maps use cells of ~60 kpc)."""

UNITS = {
    ("slice", "density"): "Msun kpc^-3",
    ("slice", "temperature"): "K",
    ("slice", "entropy"): "ln(K / (Msun Mpc^-3)^(2/3))",
    ("slice", "pressure"): "Msun kpc^-3 (km/s)^2",
    ("projection", "density"): "Msun kpc^-2",
    ("projection", "temperature"): "K (mass-weighted)",
    ("projection", "entropy"): "ln(K / (Msun Mpc^-3)^(2/3)) (mass-weighted)",
    ("projection", "pressure"): "Msun kpc^-2 (km/s)^2 (line-of-sight integral)",
}


@lru_cache(maxsize=1)
def projected_kernel_table(n_table: int = 1025) -> np.ndarray:
    """F(b) = integral of the 3D Wendland C4 W dz at impact parameter b = R/H, times H^2.

    Tabulated on b = 0 .. 1 with Gauss–Legendre quadrature (64 nodes) in z.
    """
    b = np.linspace(0.0, 1.0, n_table)
    nodes, weights = np.polynomial.legendre.leggauss(64)
    zmax = np.sqrt(np.maximum(0.0, 1.0 - b**2))
    z = 0.5 * zmax[:, None] * (nodes[None, :] + 1.0)  # one half of the chord, doubled below
    q = np.sqrt(b[:, None] ** 2 + z**2)
    om = np.clip(1.0 - q, 0.0, None)
    w = kernel_norm("wendland_c4", 3) * om**6 * (1.0 + 6.0 * q + (35.0 / 3.0) * q * q)
    return 2.0 * (0.5 * zmax) * (w * weights[None, :]).sum(axis=1)


@nb.njit(cache=True, error_model="numpy")
def _deposit(x, y, support, mass, values, table, n_x, n_y, pixel):
    """Conservative deposition of mass and mass-weighted values onto an n_y x n_x grid.

    x, y are relative to the grid's lower-left corner (kpc).  Returns the mass per
    pixel (n_y, n_x) and sum of m * value per pixel (n_values, n_y, n_x).
    """
    n_values = values.shape[0]
    grid_mass = np.zeros((n_y, n_x))
    grid_values = np.zeros((n_values, n_y, n_x))
    n_table = table.shape[0]
    for p in range(x.shape[0]):
        h = support[p]
        i0 = int(math.floor((x[p] - h) / pixel))
        i1 = int(math.floor((x[p] + h) / pixel))
        j0 = int(math.floor((y[p] - h) / pixel))
        j1 = int(math.floor((y[p] + h) / pixel))
        if i1 < 0 or j1 < 0 or i0 >= n_x or j0 >= n_y:
            continue
        total = 0.0
        for j in range(j0, j1 + 1):
            dy = (j + 0.5) * pixel - y[p]
            for i in range(i0, i1 + 1):
                dx = (i + 0.5) * pixel - x[p]
                b = math.sqrt(dx * dx + dy * dy) / h
                if b < 1.0:
                    total += table[int(b * (n_table - 1) + 0.5)]
        if total <= 0.0:  # kernel smaller than a pixel: all into the pixel holding the particle
            i = int(math.floor(x[p] / pixel))
            j = int(math.floor(y[p] / pixel))
            if 0 <= i < n_x and 0 <= j < n_y:
                grid_mass[j, i] += mass[p]
                for v in range(n_values):
                    grid_values[v, j, i] += mass[p] * values[v, p]
            continue
        scale = mass[p] / total
        for j in range(max(j0, 0), min(j1, n_y - 1) + 1):
            dy = (j + 0.5) * pixel - y[p]
            for i in range(max(i0, 0), min(i1, n_x - 1) + 1):
                dx = (i + 0.5) * pixel - x[p]
                b = math.sqrt(dx * dx + dy * dy) / h
                if b < 1.0:
                    w = scale * table[int(b * (n_table - 1) + 0.5)]
                    grid_mass[j, i] += w
                    for v in range(n_values):
                        grid_values[v, j, i] += w * values[v, p]
    return grid_mass, grid_values


@dataclass(frozen=True)
class MapSet:
    """Maps keyed by (kind, quantity), each an (n, n) array indexed [row = y, column = x].

    extent: (x_min, x_max, y_min, y_max) in kpc relative to ``centre`` (for imshow with
    origin="lower"); plane_axes: the two coordinate indices spanning the map.
    """

    images: dict
    extent: tuple
    pixel_size: float
    centre: np.ndarray
    axis: int
    plane_axes: tuple
    radius: float

    @property
    def units(self) -> dict:
        """Units of every map."""
        return {key: UNITS[key] for key in self.images}


def _plane_axes(axis: int) -> tuple[int, int]:
    if axis not in (0, 1, 2):
        raise ValueError(f"axis must be 0, 1 or 2, got {axis!r}")
    return tuple(a for a in range(3) if a != axis)


def _check_map_options(quantities, kinds, pixel_size: float) -> None:
    for q in quantities:
        if q not in QUANTITIES:
            raise ValueError(f"unknown map quantity {q!r}; choose from {QUANTITIES}")
    for k in kinds:
        if k not in KINDS:
            raise ValueError(f"unknown map kind {k!r}; choose from {KINDS}")
    if pixel_size <= 0:
        raise ValueError(f"pixel_size = {pixel_size} must be positive (kpc)")


def _slice_fields(snap, centre, axis: int, plane_axes, gx, gy, values, n_neighbours: int) -> dict:
    """Gather estimates at the pixel centres (gx, gy) of the plane through ``centre`` (seed Eq. 4).

    ``values``: (3, n_gas) temperature, entropy and u; returns flat per-pixel arrays by quantity.
    """
    ax, ay = plane_axes
    points = np.empty((gx.size, 3))
    points[:, axis] = centre[axis]
    points[:, ax] = centre[ax] + gx.ravel()
    points[:, ay] = centre[ay] + gy.ravel()
    gas = snap.gas
    rho, _, sums = gather_density(gas.positions, gas.masses, points, n_neighbours, values,
                                  tree=species_tree(snap, "gas"))
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "density": rho,
            "temperature": sums[0] / rho,
            "entropy": sums[1] / rho,
            "pressure": (snap.gamma - 1.0) * sums[2],
        }


def _projection_fields(snap, centre, radius: float, axis: int, plane_axes, n_pix: int, pixel: float, values,
                       n_neighbours: int) -> dict:
    """Line-of-sight integrals over |dz| < radius, deposited conservatively (module docstring).

    ``values``: (3, n_gas) temperature, entropy and u; returns (n_pix, n_pix) images by quantity.
    """
    ax, ay = plane_axes
    gas = snap.gas
    support = gas_support(snap, n_neighbours)
    rel = gas.positions - centre
    keep = ((np.abs(rel[:, axis]) < radius) & (np.abs(rel[:, ax]) < radius + support)
            & (np.abs(rel[:, ay]) < radius + support))
    mass_grid, value_grid = _deposit(
        np.ascontiguousarray(rel[keep, ax] + radius), np.ascontiguousarray(rel[keep, ay] + radius),
        np.ascontiguousarray(support[keep]), np.ascontiguousarray(gas.masses[keep]),
        np.ascontiguousarray(values[:, keep]), projected_kernel_table(), n_pix, n_pix, pixel)
    area = pixel * pixel
    with np.errstate(invalid="ignore", divide="ignore"):
        return {
            "density": mass_grid / area,
            "temperature": value_grid[0] / mass_grid,
            "entropy": value_grid[1] / mass_grid,
            "pressure": (snap.gamma - 1.0) * value_grid[2] / area,
        }


def make_maps(snap, centre, radius: float, *, pixel_size: float = DEFAULT_PIXEL_SIZE,
              quantities=QUANTITIES, kinds=KINDS, axis: int = 2, n_neighbours: int = DEFAULT_NEIGHBOURS,
              mask_outside: bool = True) -> MapSet:
    """Slices and/or projections of gas quantities within ``radius`` (kpc) of ``centre``.

    The grid has ceil(2 radius / pixel_size) pixels a side, so the actual pixel is at
    most ``pixel_size``.  Without gas (or with an undefined radius) every map is NaN,
    with a warning.
    """
    centre = np.asarray(centre, dtype=np.float64)
    _check_map_options(quantities, kinds, pixel_size)
    plane_axes = _plane_axes(axis)
    valid = np.isfinite(radius) and radius > 0 and centre.shape == (3,) and np.all(np.isfinite(centre))
    n_pix = max(1, int(math.ceil(2.0 * radius / pixel_size))) if valid else 1
    pixel = 2.0 * radius / n_pix if valid else math.nan
    extent = (-radius, radius, -radius, radius)
    images = {}
    if not valid or snap.gas is None:
        warn("maps are NaN: " + ("the snapshot has no gas" if snap.gas is None else
                                 f"radius {radius!r} or centre {centre!r} is undefined"))
        for k in kinds:
            for q in quantities:
                images[(k, q)] = np.full((n_pix, n_pix), np.nan)
        return MapSet(images, extent, pixel, centre, axis, plane_axes, radius)

    values = np.vstack([gas_temperature(snap), gas_entropy(snap), snap.gas.internal_energy])
    coords = (np.arange(n_pix) + 0.5) * pixel - radius
    gx, gy = np.meshgrid(coords, coords)  # gx[row, col] varies along columns (x)
    outside = gx**2 + gy**2 > radius**2
    for kind in KINDS:
        if kind not in kinds:
            continue
        if kind == "slice":
            fields = _slice_fields(snap, centre, axis, plane_axes, gx, gy, values, n_neighbours)
        else:
            fields = _projection_fields(snap, centre, radius, axis, plane_axes, n_pix, pixel, values, n_neighbours)
        for q in quantities:
            image = fields[q].reshape(n_pix, n_pix)
            if mask_outside:
                image[outside] = np.nan
            images[(kind, q)] = image
    return MapSet(images, extent, pixel, centre, axis, plane_axes, radius)
