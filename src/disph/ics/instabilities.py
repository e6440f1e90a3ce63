"""Contact and instability test problems (theory.md §11.3, §11.5, §11.8), with the
diagnostics that define their outcome.

Problems (each ``f(resolution, gamma=5/3, **options) -> Problem``, dimensionless units):

* :func:`composition_contact` -- 1D periodic contact of two compositions, mu = 1 in
  0.25 <= x < 0.75 and mu = 2 elsewhere, P = T = 1 (paper Appendix A; §11.8);
* :func:`kelvin_helmholtz` -- 2D McNally, Lyra & Passy (2012) smooth shear layers,
  density contrast 2, on an equal-mass lattice that follows the smooth density (§11.3);
* :func:`blob` -- Agertz et al. (2007) cloud in a supersonic wind, 3D or a 2D
  (cylindrical cloud) variant (§11.5).

Diagnostics: :func:`temperature` (T = (gamma - 1) mu u with k_B/m_p = 1, §11.8),
:func:`kh_mode_amplitude` and :func:`growth_rate_fit` (McNally et al. mode amplitude),
:func:`cold_cloud_mass` (Agertz et al. cloud criterion).
"""

from __future__ import annotations

import numpy as np

from .. import thermo
from ..exact.kelvin_helmholtz import McNallyParameters, mcnally_profile
from ..particles import make_gas
from .lattice import cubic_lattice
from .problem import Problem

__all__ = [
    "PROBLEMS",
    "blob",
    "blob_2d",
    "cold_cloud_mass",
    "composition_contact",
    "growth_rate_fit",
    "kelvin_helmholtz",
    "kh_mode_amplitude",
    "mcnally_rows",
    "temperature",
]


# -- input checks -------------------------------------------------------------------------------

def _check_positive(name: str, value: float) -> float:
    value = float(value)
    if not (np.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} = {value!r} must be finite and > 0")
    return value


def _check_resolution(resolution: int, minimum: int) -> int:
    if int(resolution) != resolution or resolution < minimum:
        raise ValueError(f"resolution = {resolution!r} must be an integer >= {minimum}")
    return int(resolution)


def _check_gamma(gamma: float) -> float:
    gamma = float(gamma)
    if not (np.isfinite(gamma) and gamma > 1.0):
        raise ValueError(f"gamma = {gamma!r} must be finite and > 1")
    return gamma


def _reject_options(problem: str, dim_text: str, options: dict) -> None:
    """Unknown keyword options are errors; name the problem's dimensionality."""
    if not options:
        return
    names = ", ".join(sorted(options))
    if "dim" in options:
        raise ValueError(f"{problem} is a {dim_text} problem; it takes no dim option (got dim={options['dim']!r})")
    raise ValueError(f"{problem} ({dim_text}) does not take the option(s) {names}")


# -- diagnostics --------------------------------------------------------------------------------

def temperature(internal_energy: np.ndarray, mean_molecular_weight: np.ndarray, gamma: float) -> np.ndarray:
    """T = (gamma - 1) mu u in units with k_B / m_p = 1 (theory.md §11.8)."""
    return thermo.temperature(internal_energy, mean_molecular_weight, gamma, units=None)


def kh_mode_amplitude(positions: np.ndarray, velocities: np.ndarray, masses: np.ndarray, density: np.ndarray,
                      wavenumber: float = 4.0 * np.pi) -> float:
    """McNally et al. (2012) amplitude M of the seeded KH mode (theory.md §11.3).

    d_i = exp(-k |y_i - 1/4|) for y_i < 1/2 and exp(-k |(1 - y_i) - 1/4|) otherwise;
    M = 2 sqrt((sum V s)^2 + (sum V c)^2) / sum V d with s = v_y sin(kx) d,
    c = v_y cos(kx) d and V = m / rho.  For the seed v_y = A sin(kx), M = A.
    """
    x = positions[:, 0]
    y = positions[:, 1]
    vy = velocities[:, 1]
    volume = masses / density
    d = np.where(y < 0.5, np.exp(-wavenumber * np.abs(y - 0.25)), np.exp(-wavenumber * np.abs(1.0 - y - 0.25)))
    s = np.sum(volume * vy * np.sin(wavenumber * x) * d)
    c = np.sum(volume * vy * np.cos(wavenumber * x) * d)
    return float(2.0 * np.hypot(s, c) / np.sum(volume * d))


def growth_rate_fit(times: np.ndarray, amplitudes: np.ndarray, window: tuple[float, float] = (0.015, 0.06)) -> float:
    """Least-squares slope of ln M against t over the samples with M inside ``window``
    (the linear phase, theory.md §11.3).  Returns nan if fewer than 3 samples qualify."""
    times = np.asarray(times, dtype=float)
    amplitudes = np.asarray(amplitudes, dtype=float)
    inside = (amplitudes >= window[0]) & (amplitudes <= window[1])
    # stop at the first sample past the window: later returns into it are nonlinear
    above = np.flatnonzero(amplitudes > window[1])
    if above.size:
        inside[above[0]:] = False
    if inside.sum() < 3:
        return float("nan")
    slope, _ = np.polyfit(times[inside], np.log(amplitudes[inside]), 1)
    return float(slope)


def cold_cloud_mass(masses: np.ndarray, density: np.ndarray, temperature_values: np.ndarray,
                    cloud_density: float, ambient_temperature: float, density_fraction: float = 0.64,
                    temperature_fraction: float = 0.9) -> float:
    """Mass with rho > 0.64 rho_cl and T < 0.9 T_amb (Agertz et al. 2007; theory.md §11.5)."""
    cold = (density > density_fraction * cloud_density) \
        & (temperature_values < temperature_fraction * ambient_temperature)
    return float(np.sum(masses[cold]))


# -- 1D composition contact (paper Appendix A; theory.md §11.8) ----------------------------------

def composition_contact(resolution: int = 100, gamma: float = 5.0 / 3.0, mu_inner: float = 1.0,
                        mu_outer: float = 2.0, pressure: float = 1.0, temperature_value: float = 1.0,
                        t_end: float = 100.0, alpha_visc: float = 0.1, **options) -> Problem:
    """1D periodic contact between two compositions in pressure and temperature equilibrium.

    Box 0 <= x < 1; mu = ``mu_inner`` in 0.25 <= x < 0.75, ``mu_outer`` elsewhere;
    P = ``pressure``, T = ``temperature_value`` everywhere, so rho = mu P / T and
    u = P / ((gamma - 1) rho) (k_B/m_p = 1, theory.md §11.8).  Equal-mass particles:
    ``resolution`` particles per unit length in the inner region, the outer spacing scaled
    by rho_inner / rho_outer (1/2 for the default).  ``t_end`` = 100 is about 100 sound
    crossings of the box (the paper's Fig. 20).
    """
    _reject_options("contact", "1D", options)
    resolution = _check_resolution(resolution, 8)
    gamma = _check_gamma(gamma)
    mu_inner = _check_positive("mu_inner (mean molecular weight)", mu_inner)
    mu_outer = _check_positive("mu_outer (mean molecular weight)", mu_outer)
    pressure = _check_positive("pressure", pressure)
    temperature_value = _check_positive("temperature_value", temperature_value)
    _check_positive("t_end", t_end)
    rho_inner = mu_inner * pressure / temperature_value
    rho_outer = mu_outer * pressure / temperature_value
    n_inner = resolution // 2
    if n_inner * 2 != resolution:
        raise ValueError(f"resolution = {resolution} must be even (the inner region is half the box)")
    n_outer_float = n_inner * rho_outer / rho_inner
    n_outer = int(np.rint(n_outer_float))
    if abs(n_outer - n_outer_float) > 1e-9 * n_outer_float:
        raise ValueError(f"equal masses need resolution * mu_outer / mu_inner / 2 = {n_outer_float:g} to be an "
                         f"integer; pick another resolution or mu ratio")
    x_inner = 0.25 + (np.arange(n_inner) + 0.5) * (0.5 / n_inner)
    x_outer = (0.75 + (np.arange(n_outer) + 0.5) * (0.5 / n_outer)) % 1.0
    x = np.concatenate([x_inner, x_outer])
    is_inner = np.arange(x.size) < n_inner
    mass = rho_inner * 0.5 / n_inner
    rho = np.where(is_inner, rho_inner, rho_outer)
    mu = np.where(is_inner, mu_inner, mu_outer)
    u = pressure / ((gamma - 1.0) * rho)
    gas = make_gas(x[:, None], np.zeros((x.size, 1)), mass, u, mean_molecular_weight=mu, alpha_visc=alpha_visc)
    return Problem(
        "contact", gas, 1, gamma, t_end, periodic=True, box_size=(1.0,),
        description=f"1D composition contact, mu = {mu_inner:g} in [0.25, 0.75), {mu_outer:g} outside, "
                    f"P = {pressure:g}, T = {temperature_value:g}",
        extra={"pressure": pressure, "temperature": temperature_value, "mu_inner": mu_inner, "mu_outer": mu_outer,
               "inner_ids": gas.ids[is_inner].copy(), "contacts": (0.25, 0.75),
               "sound_crossing_time": 1.0 / np.sqrt(gamma * pressure / rho_inner)},
    )


# -- 2D Kelvin-Helmholtz (McNally et al. 2012; theory.md §11.3) ---------------------------------

def _cumulative_mass(params: McNallyParameters, samples: int = 200001):
    """Grid y in [0, 1/2] and M(y) = int_0^y rho dy' (trapezoid; profile smooth on this grid)."""
    y = np.linspace(0.0, 0.5, samples)
    rho = mcnally_profile(y, params)[0]
    cumulative = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(y))])
    return y, cumulative


def mcnally_rows(resolution: int, params: McNallyParameters | None = None) -> tuple[np.ndarray, float]:
    """Equal-mass particles in the unit square whose number density follows rho(y).

    Rows of n_k = round(resolution sqrt(rho / rho_1)) equally spaced particles; each row
    holds the mass m n_k of a strip int rho dy, so the row spacing tracks the smooth
    profile while dx ~ dy stays nearly isotropic.  Built on 0 <= y < 1/2 and mirrored
    about y = 1/2 (the profile's symmetry).  ``params``: the profile (default: McNally et al.).
    Returns ((N, 3) positions with z = 0, particle mass).
    """
    params = McNallyParameters() if params is None else params
    grid, cumulative = _cumulative_mass(params)
    half_mass = cumulative[-1]
    mass = params.rho_1 / resolution**2
    counts = []
    total = 0.0
    boundary = 0.0
    while True:
        rho_here = mcnally_profile(np.array([boundary + 0.5 / resolution]), params)[0][0]
        n = max(1, int(np.rint(resolution * np.sqrt(rho_here / params.rho_1))))
        if total + n * mass > half_mass:
            # keep the last row only if that brings the total mass closer to the strip's
            if total + n * mass - half_mass < half_mass - total:
                counts.append(n)
            break
        counts.append(n)
        total += n * mass
        boundary = float(np.interp(total, cumulative, grid))
    counts = np.asarray(counts)
    mass = half_mass / counts.sum()  # close the half box exactly (relative change < 1/N)
    start = np.concatenate([[0], np.cumsum(counts)[:-1]]) * mass
    centres = np.interp(start + 0.5 * counts * mass, cumulative, grid)
    rows = []
    for y_row, n in zip(centres, counts):
        x_row = (np.arange(n) + 0.5) / n
        rows.append(np.column_stack([x_row, np.full(n, y_row)]))
    lower = np.vstack(rows)
    upper = lower.copy()
    upper[:, 1] = 1.0 - upper[:, 1]
    xy = np.vstack([lower, upper])
    out = np.zeros((xy.shape[0], 3))
    out[:, :2] = xy
    return out, mass


KH_LAYOUTS = ("equal_mass", "uniform_lattice")


def kelvin_helmholtz(resolution: int = 64, gamma: float = 5.0 / 3.0, density_contrast: float = 2.0,
                     perturbation: float = 0.01, t_end: float = 2.0, alpha_visc: float = 0.1,
                     layout: str = "equal_mass", **options) -> Problem:
    """2D Kelvin-Helmholtz instability, McNally, Lyra & Passy (2012) smooth set-up.

    Periodic unit box, P = 2.5, rho_1 = 1 (|y - 1/2| > 1/4) and rho_2 = ``density_contrast``,
    v_x = +-0.5 with shear layers of width L = 0.025, seed v_y = ``perturbation`` sin(4 pi x).
    Equal-mass particles (``resolution`` per unit length in the rho_1 gas) follow the smooth
    density profile (:func:`mcnally_rows`); u = P / ((gamma - 1) rho(y)) from the exact profile.
    Reference: linear growth rate of the k = 4 pi mode from
    :func:`disph.exact.kelvin_helmholtz.kh_growth_rate` (2.83 for the default).
    """
    _reject_options("kelvin_helmholtz", "2D", options)
    resolution = _check_resolution(resolution, 16)
    gamma = _check_gamma(gamma)
    density_contrast = _check_positive("density_contrast", density_contrast)
    _check_positive("t_end", t_end)
    if not (np.isfinite(perturbation) and perturbation >= 0):
        raise ValueError(f"perturbation = {perturbation!r} must be finite and >= 0")
    if layout not in KH_LAYOUTS:
        raise ValueError(f"layout = {layout!r}; choose one of {KH_LAYOUTS}")
    params = McNallyParameters(rho_2=density_contrast, gamma=gamma)
    if layout == "equal_mass":
        positions, mass = mcnally_rows(resolution, params)
        rho, vx, _, _ = mcnally_profile(positions[:, 1], params)
    else:
        positions = cubic_lattice([resolution, resolution], [0.0, 0.0], [1.0, 1.0])
        rho, vx, _, _ = mcnally_profile(positions[:, 1], params)
        mass = rho / resolution**2
    n = positions.shape[0]
    velocities = np.zeros((n, 3))
    velocities[:, 0] = vx
    velocities[:, 1] = perturbation * np.sin(4.0 * np.pi * positions[:, 0])
    u = params.pressure / ((gamma - 1.0) * rho)
    gas = make_gas(positions[:, :2], velocities[:, :2], mass, u, alpha_visc=alpha_visc)
    return Problem(
        "kelvin_helmholtz", gas, 2, gamma, t_end, periodic=True, box_size=(1.0, 1.0),
        description=f"2D McNally et al. (2012) Kelvin-Helmholtz, contrast {density_contrast:g}, "
                    f"{resolution} particles per unit length in the light gas",
        extra={"wavenumber": 4.0 * np.pi, "perturbation": perturbation, "mcnally": params},
    )


# -- blob test (Agertz et al. 2007; theory.md §11.5) -------------------------------------------

_BLOB_BOX = {2: (10.0, 30.0), 3: (10.0, 10.0, 30.0)}
"""Default wind tunnel in cloud radii (Agertz et al.: 2000 x 2000 x 6000 kpc for R = 197 kpc)."""


def blob(resolution: int = 2, gamma: float = 5.0 / 3.0, dim: int = 3, box: tuple | None = None,
         density_contrast: float = 10.0, mach: float = 2.7, pressure: float = 1.0,
         ambient_density: float = 1.0, t_end_kh: float = 4.0, alpha_visc: float = 0.1,
         max_particles: int = 2_000_000, **options) -> Problem:
    """Agertz et al. (2007) blob test: a cold cloud in a hot, supersonic, periodic wind.

    Units: cloud radius R = 1, ambient density and pressure as given, mu = 1.  The cloud
    (density ``density_contrast`` x ambient, same pressure) sits at rest at the centre of
    the cross-section, one sixth of the box along the wind axis (the last one: z in 3D,
    y in the 2D variant, where the "cloud" is a cylinder seen end-on).  The ambient gas
    streams along that axis at ``mach`` times its sound speed.  Equal-mass particles:
    ``resolution`` ambient lattice spacings per cloud radius, the cloud lattice finer by
    chi^(1/D).  ``box``: tunnel lengths in cloud radii (default 10 x 30 / 10 x 10 x 30).
    Time unit of the diagnostics: t_KH = 1.6 t_cc with t_cc = 2 R chi^(1/2) / v_wind
    (theory.md §11.5); ``t_end_kh`` sets ``t_end`` in those units.  Set-ups with more than
    ``max_particles`` ambient lattice sites are refused (resolution 2 gives 24k particles in
    3D, and the count grows as resolution^D).
    """
    if dim not in (2, 3):
        raise ValueError(f"blob is a 2D or 3D problem (cylindrical or spherical cloud); dim = {dim!r} "
                         f"is not supported")
    _reject_options("blob", f"{dim}D", options)
    resolution = _check_resolution(resolution, 2)
    gamma = _check_gamma(gamma)
    chi = _check_positive("density_contrast", density_contrast)
    mach = _check_positive("mach", mach)
    pressure = _check_positive("pressure", pressure)
    rho_amb = _check_positive("ambient_density", ambient_density)
    _check_positive("t_end_kh", t_end_kh)
    box = tuple(float(b) for b in (_BLOB_BOX[dim] if box is None else box))
    if len(box) != dim:
        raise ValueError(f"box = {box} must give {dim} tunnel lengths (in cloud radii) for a {dim}D blob")
    counts = []
    for length in box:
        _check_positive("box length", length)
        cells = length * resolution
        if abs(cells - round(cells)) > 1e-9 or length <= 4.0:
            raise ValueError(f"box length {length:g} must exceed 4 cloud radii and be a multiple of "
                             f"1/resolution = {1.0 / resolution:g}")
        counts.append(int(np.rint(cells)))
    if np.prod(counts, dtype=float) > max_particles:
        raise ValueError(f"blob: resolution {resolution} in a {' x '.join(f'{b:g}' for b in box)} tunnel needs "
                         f"{np.prod(counts, dtype=float):.3g} particles (> max_particles = {max_particles}); "
                         f"lower the resolution (ambient spacings per cloud radius)")
    centre = np.array([0.5 * b for b in box])
    centre[-1] = box[-1] / 6.0
    ambient = cubic_lattice(counts, [0.0] * dim, box)[:, :dim]
    ambient = ambient[np.linalg.norm(ambient - centre, axis=1) >= 1.0]
    fine = resolution * chi ** (1.0 / dim)
    half_cells = int(np.ceil(fine)) + 1  # a lattice over the cloud's bounding cube
    span = half_cells / fine
    cloud = cubic_lattice([2 * half_cells] * dim, list(centre - span), list(centre + span))[:, :dim]
    cloud = cloud[np.linalg.norm(cloud - centre, axis=1) < 1.0]
    positions = np.vstack([ambient, cloud]) % np.asarray(box)
    n_ambient = ambient.shape[0]
    is_cloud = np.arange(positions.shape[0]) >= n_ambient
    mass = rho_amb / resolution**dim
    rho = np.where(is_cloud, chi * rho_amb, rho_amb)
    u = pressure / ((gamma - 1.0) * rho)
    c_amb = np.sqrt(gamma * pressure / rho_amb)
    v_wind = mach * c_amb
    velocities = np.zeros_like(positions)
    velocities[~is_cloud, -1] = v_wind
    gas = make_gas(positions, velocities, mass, u, alpha_visc=alpha_visc)
    t_cc = 2.0 * np.sqrt(chi) / v_wind
    t_kh = 1.6 * t_cc
    ambient_temperature = pressure / rho_amb  # T = (gamma - 1) mu u = P mu / rho with mu = 1
    return Problem(
        "blob" if dim == 3 else "blob2d", gas, dim, gamma, t_end_kh * t_kh, periodic=True, box_size=box,
        description=f"{dim}D blob test: chi = {chi:g}, Mach {mach:g} wind along axis {dim - 1}, "
                    f"{resolution} ambient spacings per cloud radius",
        extra={"cloud_ids": gas.ids[is_cloud].copy(), "cloud_density": chi * rho_amb,
               "ambient_temperature": ambient_temperature, "cloud_centre": centre, "wind_speed": v_wind,
               "t_cc": t_cc, "t_kh": t_kh, "cloud_mass": float(mass * is_cloud.sum())},
    )


def blob_2d(resolution: int = 4, gamma: float = 5.0 / 3.0, **options) -> Problem:
    """The 2D variant of :func:`blob` (a cylindrical cloud, tunnel 10 x 30 cloud radii)."""
    return blob(resolution, gamma, dim=2, **options)


PROBLEMS = {"contact": composition_contact, "kelvin_helmholtz": kelvin_helmholtz, "blob": blob, "blob2d": blob_2d}
"""Registry entries for ``disph run NAME`` (merge into :data:`disph.ics.problems.PROBLEMS`)."""
