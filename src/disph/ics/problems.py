"""Idealised test problems: each returns a :class:`Problem` with gas particles in
dimensionless units and the settings that define the test (theory.md §11)."""

from __future__ import annotations

import numpy as np

from ..particles import make_gas
from . import instabilities
from .lattice import cubic_lattice
from .problem import Problem  # re-exported: the record every problem returns


def sod_tube_3d(resolution: int = 32, gamma: float = 5.0 / 3.0, cross_section_cells: int = 10,
                rho_right: float = 0.125, p_right: float = 0.1, t_end: float = 0.2) -> Problem:
    """3D Sod shock tube in a periodic box [-1, 1) x [0, w)^2 (theory.md §11.1).

    Left (x < 0): rho = 1, P = 1 on a lattice of spacing 1/resolution; right: rho_right,
    P = p_right with the spacing scaled by (1/rho_right)^(1/3) so that masses are equal.
    Periodicity puts a second (mirrored) interface at x = +-1; compare with the exact
    solution in |x| < 0.5 up to t = 0.2.
    """
    spacing_left = 1.0 / resolution
    ratio = (1.0 / rho_right) ** (1.0 / 3.0)
    # The cross-section holds ``cross_section_cells`` right-state spacings, enough that
    # the support (about 3.1 spacings at 128 neighbours) stays below half the width.
    n_cross_right = int(cross_section_cells)
    n_cross_left = int(round(n_cross_right * ratio))
    if abs(n_cross_right * ratio - n_cross_left) > 1e-8 or abs(resolution / ratio - round(resolution / ratio)) > 1e-8:
        raise ValueError("the density ratio must be a perfect cube (e.g. 1/8) and resolution divisible by "
                         "its cube root")
    width = n_cross_left * spacing_left
    left = cubic_lattice([resolution, n_cross_left, n_cross_left], [-1.0, 0, 0], [0.0, width, width])
    n_right_x = int(round(resolution / ratio))
    right = cubic_lattice([n_right_x, n_cross_right, n_cross_right], [0.0, 0, 0], [1.0, width, width])
    positions = np.vstack([left, right])
    positions[:, 0] += 1.0  # box [0, 2): left state in [0, 1), right in [1, 2)
    mass = 1.0 * spacing_left**3
    is_left = np.arange(len(positions)) < len(left)
    pressure = np.where(is_left, 1.0, p_right)
    density = np.where(is_left, 1.0, rho_right)
    u = pressure / ((gamma - 1) * density)
    gas = make_gas(positions, np.zeros_like(positions), mass, u, alpha_visc=1.0)
    return Problem("sod", gas, 3, gamma, t_end, periodic=True, box_size=(2.0, width, width),
                   description="3D periodic Sod shock tube; main interface at x = 1, mirrored one at x = 0",
                   extra={"interface": 1.0, "rho_left": 1.0, "p_left": 1.0, "rho_right": rho_right,
                          "p_right": p_right})


def hydrostatic_square(resolution: int = 32, gamma: float = 5.0 / 3.0, pressure: float = 2.5,
                       density_inner: float = 4.0, density_outer: float = 1.0, t_end: float = 2.0) -> Problem:
    """2D hydrostatic square (Saitoh & Makino 2013; theory.md §11.4): a dense square of
    side 1/2 at rest in pressure equilibrium in a periodic unit box, equal masses."""
    ratio = np.sqrt(density_inner / density_outer)
    n_inner = int(round(resolution * ratio / 2))
    outer = cubic_lattice([resolution, resolution], [0, 0], [1, 1])
    keep = ~((np.abs(outer[:, 0] - 0.5) < 0.25) & (np.abs(outer[:, 1] - 0.5) < 0.25))
    outer = outer[keep]
    inner = cubic_lattice([n_inner, n_inner], [0.25, 0.25], [0.75, 0.75])
    positions = np.vstack([outer, inner])
    mass = density_outer / resolution**2
    is_inner = np.arange(len(positions)) >= len(outer)
    density = np.where(is_inner, density_inner, density_outer)
    u = pressure / ((gamma - 1) * density)
    gas = make_gas(positions, np.zeros_like(positions), mass, u, alpha_visc=0.1)
    return Problem("square", gas, 2, gamma, t_end, periodic=True, box_size=(1.0, 1.0),
                   description="2D hydrostatic square, density contrast 4, P = 2.5",
                   extra={"inner_ids": gas.ids[is_inner].copy(), "pressure": pressure})


def sound_wave_3d(resolution: int = 16, amplitude: float = 1e-2, gamma: float = 5.0 / 3.0,
                  t_end: float = 0.5) -> Problem:
    """Adiabatic pressure pulse in a periodic unit cube (smooth flow, no shocks):
    a Gaussian bump in u of relative ``amplitude`` on a jittered lattice."""
    rng = np.random.default_rng(12345)
    positions = cubic_lattice([resolution] * 3, [0, 0, 0], [1, 1, 1], jitter=0.2, rng=rng) % 1.0
    r2 = ((positions - 0.5) ** 2).sum(axis=1)
    u = 1.0 + amplitude * np.exp(-r2 / (2 * 0.1**2))
    gas = make_gas(positions, np.zeros_like(positions), 1.0 / len(positions), u, alpha_visc=0.1)
    return Problem("pulse", gas, 3, gamma, t_end, periodic=True, box_size=(1.0, 1.0, 1.0),
                   description="3D periodic adiabatic pressure pulse")


PROBLEMS = {"sod": sod_tube_3d, "square": hydrostatic_square, "pulse": sound_wave_3d}


def sedov_3d(resolution: int = 32, gamma: float = 5.0 / 3.0, energy: float = 1.0, injection_particles: int = 64,
             t_end: float = 0.035) -> Problem:
    """Sedov–Taylor point explosion (theory.md §11.2) in a periodic unit cube of density 1.

    ``energy`` goes into the ``injection_particles`` nearest the centre (top hat);
    the ambient pressure is 1e-6 energy / volume.  At ``t_end`` = 0.035 the exact
    shock radius is 0.303 (xi_0 = 1.15167 for gamma = 5/3).
    """
    rng = np.random.default_rng(2024)
    positions = cubic_lattice([resolution] * 3, [0, 0, 0], [1, 1, 1], jitter=0.3, rng=rng) % 1.0
    n = len(positions)
    mass = 1.0 / n
    r = np.linalg.norm(positions - 0.5, axis=1)
    hot = np.argsort(r)[:injection_particles]
    u = np.full(n, 1e-6 * energy / ((gamma - 1.0) * 1.0))
    u[hot] = energy / (injection_particles * mass)
    gas = make_gas(positions, np.zeros_like(positions), mass, u, alpha_visc=1.0)
    return Problem("sedov", gas, 3, gamma, t_end, periodic=True, box_size=(1.0, 1.0, 1.0),
                   description="3D Sedov-Taylor blast in a periodic unit cube",
                   extra={"energy": energy, "density": 1.0, "centre": (0.5, 0.5, 0.5)})


PROBLEMS["sedov"] = sedov_3d


def evrard_collapse(resolution: int = 20, gamma: float = 5.0 / 3.0, n_particles: int | None = None,
                    t_end: float = 3.0) -> Problem:
    """Evrard (1988) adiabatic collapse (theory.md §11.6): G = M = R = 1, rho = 1/(2 pi r),
    u = 0.05, at rest; an open (vacuum) boundary.

    A cubic lattice of ``resolution`` points across the diameter (or the lattice whose
    unit ball holds about ``n_particles``) is cut to the unit ball and stretched
    r -> r^(3/2), which maps uniform density to rho ~ 1/r.  Softening 0.0034 at
    N = 61,432, scaled as N^(-1/3).
    """
    if n_particles is not None:
        resolution = int(round((6.0 * n_particles / np.pi) ** (1.0 / 3.0)))
    lattice = cubic_lattice([resolution] * 3, [-1, -1, -1], [1, 1, 1])
    r = np.linalg.norm(lattice, axis=1)
    lattice = lattice[r < 1.0]
    r = r[r < 1.0]
    positions = lattice * np.sqrt(r)[:, None]  # |x| -> |x|^(3/2)
    n = len(positions)
    softening = 0.0034 * (n / 61432.0) ** (-1.0 / 3.0)
    gas = make_gas(positions, np.zeros_like(positions), 1.0 / n, 0.05, alpha_visc=0.1, softening=softening)
    return Problem("evrard", gas, 3, gamma, t_end, periodic=False, gravitational_constant=1.0,
                   description="Evrard adiabatic collapse of a 1/r gas sphere",
                   extra={"softening": softening, "initial_total_energy": -2.0 / 3.0 + 0.05})


PROBLEMS["evrard"] = evrard_collapse

PROBLEMS.update(instabilities.PROBLEMS)
"""The problem registry: name -> IC builder ``f(resolution, gamma=...) -> Problem``."""

DEFAULT_PROBLEM = "sod"


def names() -> list[str]:
    """Every registered problem name."""
    return list(PROBLEMS)


def get(name: str):
    """The IC builder of a problem name; raises ValueError for unknown names."""
    try:
        return PROBLEMS[name]
    except KeyError:
        raise ValueError(f"unknown problem {name!r}; choose one of {sorted(PROBLEMS)}") from None
