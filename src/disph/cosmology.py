"""Background cosmology and the linear power spectrum (theory.md §8.1, §8.3, §8.5).

The one place where the package computes H(a), cosmic time, the scale factor, the
mean density and the linear growth factor; initial conditions, the run driver and
the analysis all import it.  Flat models only: Omega_Lambda = 1 - Omega_m, with the
Einstein–de Sitter case (Omega_m = 1, the Santa Barbara cosmology) the default:

* H(a) = H0 sqrt(Omega_m a^-3 + Omega_Lambda), H0 = 100 h km/s/Mpc = 0.1 h km/s/kpc;
* t(a) = 2 / (3 H0 sqrt(Omega_Lambda)) asinh(sqrt(Omega_Lambda / Omega_m) a^(3/2)),
  which tends to the EdS t = 2 / (3 H0) a^(3/2) as Omega_Lambda -> 0;
* rho_bar(z) = Omega_m 3 H0^2 / (8 pi G) (1 + z)^3 (physical);
* linear growth D(a) = (5 Omega_m / 2) E(a) int_0^a da' / (a' E(a'))^3 with
  E = H / H0 (Heath 1977), normalised to D(1) = 1; D = a and f = 1 in EdS.

The Hubble parameter is called ``h`` everywhere (as in the snapshot ``Cosmology``
group).  Units follow :data:`disph.units.ASTRO_UNITS`: lengths in kpc, velocities in
km/s, time in kpc/(km/s), masses in Msun.  The power spectrum alone is written in Mpc
(k in Mpc^-1, P in Mpc^3), the units in which the literature quotes it.

The transfer function is the BBKS fit (Bardeen, Bond, Kaiser & Szalay 1986) with the
shape parameter Gamma as an explicit argument (default Gamma = Omega_m h = 0.5).  It is
five lines of NumPy, so no cosmology library is needed: colossus' ``sugiyama95``
model is the same formula with Sugiyama's baryon correction of Gamma, and using it
would add a dependency only to reproduce ``bbks_transfer(k, gamma_shape=0.5)``.
sigma_8 normalisation is a one-dimensional integral done here on a fixed
logarithmic grid (converged to better than 1e-6 relative).
"""

from __future__ import annotations

import math

import numpy as np

from disph.constants import DEFAULT_H
from disph.units import ASTRO_UNITS

KM_PER_S_PER_KPC_PER_H = 0.1
"""H0 / h in km/s/kpc (100 km/s/Mpc)."""

_GROWTH_POINTS = 2049
"""Points of the fixed Simpson grid of the growth integral (its integrand is smooth: error < 1e-12)."""


def _check_omega_m(omega_m: float) -> float:
    omega_m = float(omega_m)
    if not (0.0 < omega_m <= 1.0):
        raise ValueError(f"omega_m = {omega_m!r}: flat models need 0 < Omega_m <= 1 (Omega_Lambda = 1 - Omega_m)")
    return omega_m


def hubble_constant(h: float = DEFAULT_H) -> float:
    """Present Hubble rate H0 in km/s/kpc (= 1 / internal time unit)."""
    if not (h > 0.0):
        raise ValueError(f"h = {h!r} must be > 0")
    return KM_PER_S_PER_KPC_PER_H * h


def hubble(a, h: float = DEFAULT_H, omega_m: float = 1.0):
    """Hubble rate H(a) = H0 sqrt(Omega_m a^-3 + 1 - Omega_m) in km/s/kpc (theory.md §8.3)."""
    omega_m = _check_omega_m(omega_m)
    a = np.asarray(a, dtype=float)
    return hubble_constant(h) * np.sqrt(omega_m * a**-3 + (1.0 - omega_m))


def _time_of_scale_factor(a, h: float, omega_m: float):
    a = np.asarray(a, dtype=float)
    h0 = hubble_constant(h)
    if omega_m == 1.0:
        return 2.0 / (3.0 * h0) * a**1.5
    root_l = math.sqrt(1.0 - omega_m)
    return 2.0 / (3.0 * h0 * root_l) * np.arcsinh(math.sqrt((1.0 - omega_m) / omega_m) * a**1.5)


def age_of_universe(h: float = DEFAULT_H, omega_m: float = 1.0) -> float:
    """Age t0 in internal time units kpc/(km/s) (EdS: 2 / (3 H0) = 13.04 Gyr for h = 0.5)."""
    return float(_time_of_scale_factor(1.0, h, _check_omega_m(omega_m)))


def cosmic_time(z, h: float = DEFAULT_H, omega_m: float = 1.0):
    """Cosmic time t(z) in kpc/(km/s); EdS: t0 (1 + z)^(-3/2) (theory.md §8.5)."""
    z = np.asarray(z, dtype=float)
    return _time_of_scale_factor(1.0 / (1.0 + z), h, _check_omega_m(omega_m))


def scale_factor(t, h: float = DEFAULT_H, omega_m: float = 1.0):
    """Scale factor a(t); EdS: (t / t0)^(2/3); t in kpc/(km/s)."""
    omega_m = _check_omega_m(omega_m)
    t = np.asarray(t, dtype=float)
    if np.any(t <= 0):
        raise ValueError("scale_factor: cosmic time t must be > 0 (internal units kpc/(km/s))")
    h0 = hubble_constant(h)
    if omega_m == 1.0:
        return (1.5 * h0 * t) ** (2.0 / 3.0)
    root_l = math.sqrt(1.0 - omega_m)
    return (omega_m / (1.0 - omega_m)) ** (1.0 / 3.0) * np.sinh(1.5 * root_l * h0 * t) ** (2.0 / 3.0)


def redshift_of_time(t, h: float = DEFAULT_H, omega_m: float = 1.0):
    """Redshift z(t) = 1 / a(t) - 1; t in kpc/(km/s)."""
    return 1.0 / scale_factor(t, h, omega_m) - 1.0


def critical_density_today(h: float = DEFAULT_H) -> float:
    """rho_crit,0 = 3 H0^2 / (8 pi G) in Msun/kpc^3 (69.38 for h = 0.5, theory.md §8.5)."""
    return 3.0 * hubble_constant(h) ** 2 / (8.0 * math.pi * ASTRO_UNITS.gravitational_constant)


def background_density(z, h: float = DEFAULT_H, omega_m: float = 1.0):
    """Physical mean matter density Omega_m rho_crit,0 (1 + z)^3 in Msun/kpc^3."""
    z = np.asarray(z, dtype=float)
    return omega_m * critical_density_today(h) * (1.0 + z) ** 3


def _growth_unnormalised(a: float, omega_m: float) -> float:
    """(5 Omega_m / 2) E(a) int_0^a da' / (a' E)^3 by Simpson's rule in x = a'^(5/2).

    With a' = x^(2/5) the integrand (a'E)^-3 da' becomes smooth at x = 0 (it tends to
    (2/5) / Omega_m^(3/2)), so a fixed grid converges fast.
    """
    x = np.linspace(0.0, a**2.5, _GROWTH_POINTS)
    ap = x ** 0.4
    # (a'E)^3 = (Omega_m + Omega_L a'^3)^(3/2) a'^(-3/2) and da' = (2/5) x^(-3/5) dx = (2/5) a'^(-3/2) dx
    integrand = 0.4 * (omega_m + (1.0 - omega_m) * ap**3) ** -1.5
    integral = (x[1] - x[0]) / 3.0 * (integrand[0] + integrand[-1] + 4.0 * integrand[1:-1:2].sum()
                                      + 2.0 * integrand[2:-1:2].sum())
    e = math.sqrt(omega_m * a**-3 + (1.0 - omega_m))
    return 2.5 * omega_m * e * integral


def growth_factor(a, omega_m: float = 1.0):
    """Linear growth factor D(a), normalised to D(1) = 1 (EdS: D = a exactly)."""
    omega_m = _check_omega_m(omega_m)
    a = np.asarray(a, dtype=float)
    if omega_m == 1.0:
        return a
    norm = _growth_unnormalised(1.0, omega_m)
    return np.vectorize(lambda ai: _growth_unnormalised(float(ai), omega_m) / norm, otypes=[float])(a)


def growth_rate(a, omega_m: float = 1.0):
    """Logarithmic growth rate f = d ln D / d ln a (EdS: 1).

    f = d ln E / d ln a + 5 Omega_m / (2 a^2 E^2 D_u) with D_u the unnormalised growth,
    from differentiating Heath's integral.
    """
    omega_m = _check_omega_m(omega_m)
    a = np.asarray(a, dtype=float)
    if omega_m == 1.0:
        return np.ones_like(a)

    def rate(ai: float) -> float:
        e2 = omega_m * ai**-3 + (1.0 - omega_m)
        dln_e = -1.5 * omega_m * ai**-3 / e2
        return dln_e + 2.5 * omega_m / (ai**2 * e2 * _growth_unnormalised(ai, omega_m))

    return np.vectorize(rate, otypes=[float])(a)


# --------------------------------------------------------------------------------------
# Linear power spectrum (k in Mpc^-1, P in Mpc^3, z = 0)
# --------------------------------------------------------------------------------------


def bbks_transfer(k_mpc, gamma_shape: float = 0.5, h: float = DEFAULT_H):
    """BBKS CDM transfer function T(k) (theory.md §8.1).

    ``s = k / (Gamma h Mpc^-1)`` with k in Mpc^-1; T -> 1 for k -> 0.
    """
    k = np.asarray(k_mpc, dtype=float)
    s = k / (gamma_shape * h)
    out = np.ones_like(s)
    pos = s > 0
    sp = s[pos]
    poly = 1.0 + 3.89 * sp + (16.1 * sp) ** 2 + (5.46 * sp) ** 3 + (6.71 * sp) ** 4
    out[pos] = np.log1p(2.34 * sp) / (2.34 * sp) * poly**-0.25
    return out


def tophat_window(x):
    """Fourier transform of a spherical top hat, W(x) = 3 (sin x - x cos x) / x^3."""
    x = np.asarray(x, dtype=float)
    out = np.ones_like(x)
    big = np.abs(x) > 1e-3
    xb = x[big]
    out[big] = 3.0 * (np.sin(xb) - xb * np.cos(xb)) / xb**3
    small = ~big
    out[small] = 1.0 - x[small] ** 2 / 10.0
    return out


def gaussian_window(k_mpc, radius_mpc: float):
    """Fourier transform of a normalised Gaussian filter, exp(-k^2 R^2 / 2)."""
    k = np.asarray(k_mpc, dtype=float)
    return np.exp(-0.5 * (k * radius_mpc) ** 2)


def _unnormalised_power(k_mpc, gamma_shape: float, h: float, spectral_index: float):
    k = np.asarray(k_mpc, dtype=float)
    return k**spectral_index * bbks_transfer(k, gamma_shape, h) ** 2


def sigma_r(
    radius_mpc: float,
    amplitude: float,
    gamma_shape: float = 0.5,
    h: float = DEFAULT_H,
    spectral_index: float = 1.0,
    window: str = "tophat",
) -> float:
    """rms linear overdensity (z = 0) in a sphere (``"tophat"``) or Gaussian of radius R [Mpc].

    sigma^2 = 1/(2 pi^2) int k^2 P(k) W^2(kR) dk, integrated over all k (continuous
    spectrum; not restricted to the modes of a finite box).
    """
    ln_k = np.linspace(math.log(1e-6), math.log(1e3), 40001)
    k = np.exp(ln_k)
    if window == "tophat":
        w = tophat_window(k * radius_mpc)
    elif window == "gaussian":
        w = gaussian_window(k, radius_mpc)
    else:
        raise ValueError(f"sigma_r: unknown window {window!r}; use 'tophat' or 'gaussian'")
    integrand = k**3 * amplitude * _unnormalised_power(k, gamma_shape, h, spectral_index) * w**2
    return math.sqrt(np.trapezoid(integrand, ln_k) / (2.0 * math.pi**2))


def power_spectrum_amplitude(
    sigma8: float = 0.9, gamma_shape: float = 0.5, h: float = DEFAULT_H, spectral_index: float = 1.0
) -> float:
    """Amplitude A of P(k) = A k^n T^2(k) [Mpc^(3+n)] such that sigma(8/h Mpc) = sigma8.

    For the Santa Barbara values A = 4.34e6 Mpc^4 (theory.md §8.1).
    """
    if sigma8 <= 0 or gamma_shape <= 0 or h <= 0:
        raise ValueError("power_spectrum_amplitude: sigma8, gamma_shape and h must all be > 0")
    unit = sigma_r(8.0 / h, 1.0, gamma_shape, h, spectral_index, "tophat")
    return (sigma8 / unit) ** 2


def linear_power_spectrum(
    k_mpc,
    sigma8: float = 0.9,
    gamma_shape: float = 0.5,
    h: float = DEFAULT_H,
    spectral_index: float = 1.0,
):
    """Linear z = 0 power spectrum P(k) = A k^n T^2(k) in Mpc^3, k in Mpc^-1."""
    amplitude = power_spectrum_amplitude(sigma8, gamma_shape, h, spectral_index)
    return amplitude * _unnormalised_power(k_mpc, gamma_shape, h, spectral_index)
