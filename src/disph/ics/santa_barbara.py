"""Santa Barbara cluster initial conditions (theory.md §8; Frenk et al. 1999; Heitmann et al. 2005).

Pipeline (each step is a public function, so tests and the degraded 128^3 set can reuse them):

1. :func:`gaussian_random_field` - a Gaussian random field of the linear z = 0 overdensity on a
   periodic N^3 lattice, box L = 64 Mpc comoving, SCDM spectrum P(k) = A k T_BBKS^2(k)
   normalised to sigma_8 (:mod:`disph.cosmology`).  The white noise is drawn mode by mode
   from the seed and the integer wavevector, so every N of one seed is the same field
   (Fourier truncation).
2. :func:`constrain_peak` - Hoffman & Ribak (1991) constraints so that the field smoothed with a
   Gaussian of radius R_G = 10 Mpc has the requested value at the box centre, zero gradient and
   the mean curvature of such a peak there (a maximum).  The default delta_G(z=0) = 1.31 is
   2.35 sigma_G of the *box's* modes (sigma_G = 0.558), not 3 sigma; ``peak_height=3`` gives a
   true 3 sigma peak (theory.md §8.1-8.2).  Defaults of the whole pipeline: :data:`SB_DEFAULTS`.
3. :func:`zeldovich_displacements` - psi_k = i k delta_k / k^2 (so delta = -div psi).
4. :func:`degrade_by_block_average` - optional 2x2x2 block averaging (256^3 -> 128^3 as in the seed).
5. :func:`ics_from_zeldovich_grid` - Zel'dovich positions and growing-mode velocities at z_start,
   the sphere of comoving radius 32 Mpc around the box centre, physical coordinates with the
   Hubble flow, and each particle split into DM (0.9 of the mass) and gas (0.1) at the same place.

Conventions:

* Fourier arrays are NumPy ``rfftn`` of the real-space field on the lattice x_i = i L/N, so the
  physics-normalised coefficients of theory.md §8.2 are delta_k = F / N^3 with
  <|delta_k|^2> = P(k) / L^3.  Modes with k = 0 and the Nyquist planes are set to zero (the
  displacement i k delta / k^2 has no real Nyquist counterpart).
* The output coordinates are **physical kpc centred on the sphere centre**, velocities physical
  km/s = H(a) r + peculiar (theory.md §8.3), masses Msun.  Cosmic time is EdS, in internal
  time units kpc/(km/s).
* Particle IDs encode the Lagrangian lattice cell: DM id = 1 + (ix N + iy) N + iz, gas id = N^3 + DM id.
"""

from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field, replace

import numpy as np

from disph import cosmology, thermo
from disph.constants import DEFAULT_H, DEFAULT_MEAN_MOLECULAR_WEIGHT

GRID_SIZE_MIN = 16
GRID_SIZE_MAX = 256
"""Allowed lattice sizes (powers of two); 256^3 needs ~4 GiB of memory, 512^3 would not fit."""

REFERENCE_GRID_SIZE = 128
REFERENCE_SOFTENING_DM_KPC = 20.0
"""Seed Table 1: epsilon_DM = 20 kpc at 128^3 (10 kpc at 256^3); epsilon_gas = epsilon_DM / 2."""

KPC_PER_MPC = 1000.0


@dataclass(frozen=True)
class SantaBarbaraDefaults:
    """The one source of the Santa Barbara IC defaults (main job, ``disph ics santa-barbara``, Python API).

    Lengths comoving Mpc, temperature K.  The central peak: ``peak_overdensity_z0`` = 1.31 is the
    smoothed linear overdensity at z = 0 on ``smoothing_radius_mpc`` = 10 Mpc (Frenk et al. 1999),
    which is 2.35 sigma of this box's own modes (sigma_G = 0.558, :func:`gaussian_sigma_of_box`);
    the "3 sigma" of the literature is 3 x the continuous-spectrum sigma 0.436.  A true 3 sigma peak
    of the box is ``peak_height=3.0`` with ``peak_overdensity_z0=None``.  The peak is imposed with
    zero gradient and the mean curvature (:func:`constrain_peak`), so the centre is a maximum.
    """

    grid_size: int = 16
    seed: int = 2016
    z_start: float = 63.0
    box_comoving_mpc: float = 64.0
    sphere_radius_mpc: float = 32.0
    h: float = 0.5
    sigma8: float = 0.9
    gamma_shape: float = 0.5
    spectral_index: float = 1.0
    smoothing_radius_mpc: float = 10.0
    peak_overdensity_z0: float | None = 1.31
    peak_height: float | None = None
    zero_gradient: bool = True
    mean_curvature: bool = True
    dm_fraction: float = 0.9
    initial_temperature: float = 100.0
    mean_molecular_weight: float = 0.59


SB_DEFAULTS = SantaBarbaraDefaults()


# --------------------------------------------------------------------------------------
# Containers
# --------------------------------------------------------------------------------------


@dataclass
class InitialConditions:
    """Particle initial conditions in ASTRO units (kpc and km/s physical, Msun).

    Velocities include the Hubble flow about the coordinate origin.  ``time`` is cosmic
    time in kpc/(km/s).  ``parameters`` records how the set was made (strings or numbers).
    """

    gas_positions: np.ndarray
    gas_velocities: np.ndarray
    gas_masses: np.ndarray
    gas_internal_energy: np.ndarray
    gas_ids: np.ndarray
    gas_softening: np.ndarray
    gas_mean_molecular_weight: np.ndarray
    dm_positions: np.ndarray
    dm_velocities: np.ndarray
    dm_masses: np.ndarray
    dm_ids: np.ndarray
    dm_softening: np.ndarray
    redshift: float
    time: float
    scale_factor: float
    h: float = DEFAULT_H
    Omega_m: float = 1.0
    Omega_b: float = 0.1
    seed: int | None = None
    grid_size: int | None = None
    parameters: dict = field(default_factory=dict)

    @property
    def n_gas(self) -> int:
        """Number of gas particles."""
        return int(self.gas_masses.shape[0])

    @property
    def n_dm(self) -> int:
        """Number of dark-matter particles."""
        return int(self.dm_masses.shape[0])

    @property
    def total_mass(self) -> float:
        """Total mass of gas and DM in Msun."""
        return float(self.gas_masses.sum() + self.dm_masses.sum())

    def cosmology(self) -> dict:
        """Cosmological parameters in the form :func:`disph.io.snapshot.write_snapshot` takes."""
        return {
            "h": self.h,
            "Omega_m": self.Omega_m,
            "Omega_b": self.Omega_b,
            "Omega_lambda": 1.0 - self.Omega_m,
        }


@dataclass
class DensityField:
    """Linear overdensity at z = 0 on a periodic lattice, stored as ``rfftn`` of delta(x_i)."""

    grid_size: int
    box_mpc: float
    fourier: np.ndarray
    seed: int
    sigma8: float
    gamma_shape: float
    h: float
    spectral_index: float
    info: dict = field(default_factory=dict)

    def real_space(self) -> np.ndarray:
        """delta(x) on the lattice x_i = i L / N (z = 0 linear amplitude)."""
        n = self.grid_size
        return np.fft.irfftn(self.fourier, s=(n, n, n), axes=(0, 1, 2))


@dataclass
class ZeldovichGrid:
    """Zel'dovich displacement field psi (comoving Mpc, growth factor D = 1) on a lattice.

    Lagrangian points are q_i = lattice_offset_mpc + i L / N along each axis;
    ``displacement[axis, ix, iy, iz]``.
    """

    grid_size: int
    box_mpc: float
    displacement: np.ndarray
    lattice_offset_mpc: float = 0.0
    info: dict = field(default_factory=dict)

    @property
    def spacing_mpc(self) -> float:
        """Lattice spacing L / N in comoving Mpc."""
        return self.box_mpc / self.grid_size

    def lagrangian_coordinates(self) -> np.ndarray:
        """1D array of the lattice coordinates q_i (comoving Mpc), the same on every axis."""
        return self.lattice_offset_mpc + self.spacing_mpc * np.arange(self.grid_size)


# --------------------------------------------------------------------------------------
# Lattice helpers
# --------------------------------------------------------------------------------------


def validate_grid_size(grid_size, name: str = "grid_size") -> int:
    """Return ``grid_size`` as int or raise ValueError (power of two in [16, 256])."""
    if isinstance(grid_size, bool) or not isinstance(grid_size, (int, np.integer)):
        raise ValueError(
            f"{name} must be an integer power of two in [{GRID_SIZE_MIN}, {GRID_SIZE_MAX}], got {grid_size!r}"
        )
    n = int(grid_size)
    if n < GRID_SIZE_MIN or n > GRID_SIZE_MAX or n & (n - 1):
        raise ValueError(
            f"{name} = {n} is not allowed: use a power of two in [{GRID_SIZE_MIN}, {GRID_SIZE_MAX}] "
            "(the box centre must be a lattice point and 2x2x2 block averaging must divide the lattice; "
            "256^3 is the largest set that fits in memory)"
        )
    return n


def _wavevectors(n: int, box_mpc: float):
    """Broadcastable k_x (n,1,1), k_y (1,n,1), k_z (1,1,n/2+1) in Mpc^-1 for the rfftn layout."""
    spacing = box_mpc / n
    k_full = 2.0 * math.pi * np.fft.fftfreq(n, d=spacing)
    k_half = 2.0 * math.pi * np.fft.rfftfreq(n, d=spacing)
    return k_full[:, None, None], k_full[None, :, None], k_half[None, None, :]


def _k_squared(n: int, box_mpc: float) -> np.ndarray:
    kx, ky, kz = _wavevectors(n, box_mpc)
    return kx**2 + ky**2 + kz**2


def _active_modes(n: int) -> np.ndarray:
    """Boolean rfftn-shaped mask: True except k = 0 and the three Nyquist planes."""
    mask = np.ones((n, n, n // 2 + 1), dtype=bool)
    mask[0, 0, 0] = False
    mask[n // 2, :, :] = False
    mask[:, n // 2, :] = False
    mask[:, :, n // 2] = False
    return mask


def _half_space_weights(n: int) -> np.ndarray:
    """Multiplicity of each rfftn mode in the full k space: 1 on the k_z = 0 plane, else 2."""
    w = np.full((1, 1, n // 2 + 1), 2.0)
    w[..., 0] = 1.0
    w[..., n // 2] = 1.0
    return w


def _power_on_grid(n, box_mpc, sigma8, gamma_shape, h, spectral_index) -> np.ndarray:
    """P(|k|) in Mpc^3 on the rfftn grid, zero on inactive modes."""
    k = np.sqrt(_k_squared(n, box_mpc))
    power = cosmology.linear_power_spectrum(k, sigma8, gamma_shape, h, spectral_index)
    power[~_active_modes(n)] = 0.0
    return power


def _phase_at(n, box_mpc, position_mpc):
    """Separable factors of exp(i k . x0) for the rfftn grid."""
    kx, ky, kz = _wavevectors(n, box_mpc)
    x0 = np.asarray(position_mpc, dtype=float)
    return np.exp(1j * kx * x0[0]), np.exp(1j * ky * x0[1]), np.exp(1j * kz * x0[2])


# --------------------------------------------------------------------------------------
# Random field and constraint
# --------------------------------------------------------------------------------------


_MIX_1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX_2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_WAVENUMBER_OFFSET = 1 << 20
"""Integer wavenumbers n are stored as n + 2^20 in 21 bits each (|n| < 2^20, far beyond any grid)."""


def _splitmix64(x: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser (Steele, Lea & Flood 2014): a bijective, well-mixed map of uint64 arrays."""
    with np.errstate(over="ignore"):
        x = x + _GOLDEN
        x = (x ^ (x >> np.uint64(30))) * _MIX_1
        x = (x ^ (x >> np.uint64(27))) * _MIX_2
        return x ^ (x >> np.uint64(31))


def _unit_interval(bits: np.ndarray) -> np.ndarray:
    """Top 53 bits of a uint64 -> float64 in (0, 1] (never 0, so log() is safe)."""
    return ((bits >> np.uint64(11)).astype(np.float64) + 1.0) / 2.0**53


def mode_white_noise(seed: int, nx, ny, nz) -> np.ndarray:
    """Complex unit white noise w(n) of the integer wavevector n = (nx, ny, nz), independent of the grid.

    Each mode's value is a pure function of (seed, n): the canonical member of the pair {n, -n}
    (the one whose last non-zero component is positive) gets w = sqrt(-ln u1) exp(2 pi i u2) from
    two SplitMix64 hashes of (seed, n), and w(-n) = conj(w(n)), so that the real-space field is
    real.  |w|^2 is exponentially distributed with mean 1: Re w and Im w are independent normal
    deviates of variance 1/2, i.e. a complex Gaussian with <|w|^2> = 1.  ``nx, ny, nz`` broadcast
    against each other (integer arrays); n = 0 gives an arbitrary value (callers zero it).
    """
    nx, ny, nz = np.broadcast_arrays(*(np.asarray(v, dtype=np.int64) for v in (nx, ny, nz)))
    flip = (nz < 0) | ((nz == 0) & ((ny < 0) | ((ny == 0) & (nx < 0))))
    sign = np.where(flip, -1, 1)
    packed = np.zeros(nx.shape, dtype=np.uint64)
    for component in (nx, ny, nz):
        packed = (packed << np.uint64(21)) | (sign * component + _WAVENUMBER_OFFSET).astype(np.uint64)
    key = _splitmix64(np.array([int(seed) & 0xFFFFFFFFFFFFFFFF], dtype=np.uint64))[0]
    first = _splitmix64(key ^ packed)
    second = _splitmix64(first ^ key)
    amplitude = np.sqrt(-np.log(_unit_interval(first)))
    phase = 2.0 * math.pi * _unit_interval(second)
    return amplitude * np.exp(np.where(flip, -1j, 1j) * phase)


def gaussian_random_field(
    grid_size: int,
    box_mpc: float = 64.0,
    seed: int = 2016,
    sigma8: float = 0.9,
    gamma_shape: float = 0.5,
    h: float = DEFAULT_H,
    spectral_index: float = 1.0,
) -> DensityField:
    """Unconstrained Gaussian realisation of the z = 0 linear overdensity (theory.md §8.2 step 1).

    **Nested by construction (Fourier truncation).**  The white noise is defined mode by mode:
    delta_k = w(n) sqrt(P(k) / L^3) with w from :func:`mode_white_noise`, a hash of the seed and the
    integer wavevector n = k L / (2 pi).  A mode's amplitude and phase therefore do not depend on
    the grid it is drawn on, and the N^3 field of a seed is exactly the 2N^3 field of the same seed
    with its modes |n_i| >= N/2 removed (the N^3 grid's Nyquist planes are zero, as always here).
    Every grid size of a seed is one and the same cluster; only the small scales the coarser
    lattice cannot carry are missing.  Fourier truncation was chosen over block averaging a finest
    grid because it never builds the finest grid (a 256^3 complex field alone is 270 MB), costs
    O(N^3) for any N and keeps each lattice's modes at exactly the target power; the seed's
    block-averaged set is still available through ``parent_grid_size`` of
    :func:`make_santa_barbara_ics`.
    """
    n = validate_grid_size(grid_size)
    if box_mpc <= 0:
        raise ValueError(f"box_mpc must be > 0, got {box_mpc}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    wavenumber_full = np.rint(np.fft.fftfreq(n, d=1.0 / n)).astype(np.int64)
    wavenumber_half = np.arange(n // 2 + 1, dtype=np.int64)
    fourier = mode_white_noise(
        seed, wavenumber_full[:, None, None], wavenumber_full[None, :, None], wavenumber_half[None, None, :]
    )
    power = _power_on_grid(n, box_mpc, sigma8, gamma_shape, h, spectral_index)
    # stored rfftn coefficients are N^3 delta_k (module docstring), <|delta_k|^2> = P / L^3
    fourier *= n**3 * np.sqrt(power / box_mpc**3)
    return DensityField(n, float(box_mpc), fourier, int(seed), sigma8, gamma_shape, h, spectral_index)


def smoothed_overdensity(
    field: DensityField, smoothing_radius_mpc: float, position_mpc=None
) -> tuple[float, np.ndarray]:
    """Gaussian-smoothed overdensity and its gradient [Mpc^-1] at ``position_mpc`` (default: box centre).

    Evaluated as the exact Fourier sum delta_G(x0) = sum_k delta_k W_G(k) exp(i k . x0).
    """
    n, box = field.grid_size, field.box_mpc
    x0 = np.full(3, box / 2.0) if position_mpc is None else np.asarray(position_mpc, dtype=float)
    kx, ky, kz = _wavevectors(n, box)
    px, py, pz = _phase_at(n, box, x0)
    weights = _half_space_weights(n)
    smooth = field.fourier * cosmology.gaussian_window(np.sqrt(kx**2 + ky**2 + kz**2), smoothing_radius_mpc)
    smooth = smooth * px * py * pz
    value = float(np.sum(weights * smooth.real)) / n**3
    gradient = np.array([float(np.sum(weights * (1j * k * smooth).real)) / n**3 for k in (kx, ky, kz)])
    return value, gradient


def gaussian_sigma_of_box(field: DensityField, smoothing_radius_mpc: float) -> float:
    """sigma_G^2 = sum over the box's active modes of P(k) W_G^2(k) / L^3 (theory.md §8.2 step 3)."""
    n, box = field.grid_size, field.box_mpc
    power = _power_on_grid(n, box, field.sigma8, field.gamma_shape, field.h, field.spectral_index)
    window = cosmology.gaussian_window(np.sqrt(_k_squared(n, box)), smoothing_radius_mpc)
    return math.sqrt(float(np.sum(_half_space_weights(n) * power * window**2)) / box**3)


PEAK_CONSTRAINTS = ("value", "gradient", "curvature")
"""Constraint sets of :func:`constrain_peak`: the smoothed value only; value and zero gradient;
value, zero gradient and the mean curvature of a peak of that height."""


def _constraint_factors(kx, ky, kz, constraints: str) -> list:
    """Factors f_i(k) of the constraint kernels g_i = f_i W_G e^{ik.x0}: 1, i k_a, -k_a k_b (a <= b)."""
    factors = [np.ones_like(kz) + 0j]
    if constraints in ("gradient", "curvature"):
        factors += [1j * k for k in (kx, ky, kz)]
    if constraints == "curvature":
        ks = (kx, ky, kz)
        factors += [-(ks[a] * ks[b]) + 0j for a in range(3) for b in range(a, 3)]
    return factors


def constrain_peak(
    field: DensityField,
    peak_height: float | None = 3.0,
    smoothing_radius_mpc: float = 10.0,
    zero_gradient: bool = True,
    position_mpc=None,
    peak_overdensity_z0: float | None = None,
    mean_curvature: bool | None = None,
) -> DensityField:
    """Hoffman & Ribak (1991) constrained realisation of a peak of the Gaussian-smoothed field (theory.md §8.2).

    Imposes delta_G(x0) = peak_height * sigma_G, with sigma_G the rms of the *box's* modes
    smoothed on ``smoothing_radius_mpc`` (``peak_overdensity_z0`` gives the z = 0 value directly),
    and, with ``zero_gradient``, grad delta_G(x0) = 0.  A zero gradient alone makes x0 a stationary
    point but often not the maximum: at 2.35 sigma, 25 of seeds 0-59 (16^3) had a higher point of
    the smoothed field within 20 Mpc, 12 of them within 3 Mpc (x0 a saddle); ``mean_curvature``
    (needs ``zero_gradient``; None: the same as it) also sets the six second derivatives
    to their mean given the value, <d_a d_b delta_G | delta_G = c> = -c sigma_1a^2 / sigma_G^2 delta_ab
    with sigma_1a^2 = sum P W_G^2 k_a^2 / L^3 (Bertschinger 1987), so that x0 is a local maximum
    of the mean peak shape; then 1 of the 60 seeds has a higher point within 20 Mpc (17 Mpc away).
    A higher maximum far from x0 stays a legitimate outcome: the constraints barely reach there
    (the correlation of delta_G falls as exp(-r^2 / 4 R_G^2)).

    Constraints C_i = sum_k delta_k g_i(k), g_i = f_i W_G e^{ik.x0} with f = 1, i k_a, -k_a k_b;
    the correction delta_k += (P/L^3) sum_i g_i*(k) [xi^-1 (c - C~)]_i with
    xi_ij = sum_k (P/L^3) g_i g_j* is the mean field given the constraints (Hoffman & Ribak 1991).
    """
    if smoothing_radius_mpc <= 0:
        raise ValueError(f"smoothing_radius_mpc must be > 0, got {smoothing_radius_mpc}")
    if mean_curvature is None:
        mean_curvature = zero_gradient
    if mean_curvature and not zero_gradient:
        raise ValueError("constrain_peak: mean_curvature=True needs zero_gradient=True (the curvature of a peak)")
    constraints = "curvature" if mean_curvature else ("gradient" if zero_gradient else "value")
    n, box = field.grid_size, field.box_mpc
    x0 = np.full(3, box / 2.0) if position_mpc is None else np.asarray(position_mpc, dtype=float)
    kx, ky, kz = _wavevectors(n, box)
    weights = _half_space_weights(n)
    power = _power_on_grid(n, box, field.sigma8, field.gamma_shape, field.h, field.spectral_index)
    window = cosmology.gaussian_window(np.sqrt(kx**2 + ky**2 + kz**2), smoothing_radius_mpc)
    base = weights * power * window**2 / box**3  # real, >= 0; the half-space weights count k and -k
    factors = _constraint_factors(kx, ky, kz, constraints)
    # xi_ij = sum over the full k space = sum over the half space of 2 Re(f_i f_j*) (f(-k) = f(k)*)
    xi = np.array([[float(np.sum(base * (fi * np.conj(fj)).real)) for fj in factors] for fi in factors])
    sigma_g = math.sqrt(xi[0, 0])

    px, py, pz = _phase_at(n, box, x0)
    smooth = (field.fourier / n**3) * window * px * py * pz
    current = np.array([float(np.sum(weights * (smooth * f).real)) for f in factors])
    target = np.zeros(len(factors))
    if peak_overdensity_z0 is None:
        if peak_height is None:
            raise ValueError("constrain_peak: give peak_height or peak_overdensity_z0")
        target[0] = peak_height * sigma_g
    else:
        target[0] = float(peak_overdensity_z0)
    if constraints == "curvature":
        # mean second derivatives given the value (the gradient is uncorrelated with both)
        target[4:] = xi[4:, 0] * target[0] / xi[0, 0]
    lam = np.linalg.solve(xi, target - current)
    response = sum(lam_i * np.conj(f) for lam_i, f in zip(lam, factors))
    correction = (n**3 / box**3) * power * window * np.conj(px * py * pz) * response
    new_fourier = field.fourier + correction
    info = dict(field.info)
    info.update(
        peak_height=float(target[0] / sigma_g),
        smoothing_radius_mpc=float(smoothing_radius_mpc),
        sigma_gaussian_box_z0=sigma_g,
        constraint_target_z0=float(target[0]),
        unconstrained_value_z0=float(current[0]),
        unconstrained_gradient_z0=[float(v) for v in current[1:4]] if len(current) > 1 else None,
        zero_gradient=bool(zero_gradient),
        mean_curvature=bool(mean_curvature),
        peak_constraints=constraints,
    )
    return replace(field, fourier=new_fourier, info=info)


def binned_power_spectrum(field: DensityField, bin_width_in_fundamental: float = 1.0):
    """Measured and expected power in spherical k shells of the field's active modes.

    Returns ``(k_mean, p_measured, p_expected, n_modes)``: k in Mpc^-1, P in Mpc^3
    (P_measured = L^3 <|delta_k|^2>, P_expected = <P(k)> over the same modes), and the number
    of modes in the full k space.  The relative cosmic variance of a shell is sqrt(2 / n_modes).
    """
    n, box = field.grid_size, field.box_mpc
    k_fund = 2.0 * math.pi / box
    k = np.sqrt(_k_squared(n, box))
    active = _active_modes(n)
    weights = np.broadcast_to(_half_space_weights(n), k.shape)
    delta2 = np.abs(field.fourier / n**3) ** 2 * box**3
    power = _power_on_grid(n, box, field.sigma8, field.gamma_shape, field.h, field.spectral_index)
    shell = np.floor(k / (bin_width_in_fundamental * k_fund) - 0.5).astype(np.int64)
    shell = shell[active]
    w = weights[active]
    n_shell = int(shell.max()) + 1
    counts = np.bincount(shell, weights=w, minlength=n_shell)
    keep = counts > 0
    k_mean = np.bincount(shell, weights=w * k[active], minlength=n_shell)[keep] / counts[keep]
    measured = np.bincount(shell, weights=w * delta2[active], minlength=n_shell)[keep] / counts[keep]
    expected = np.bincount(shell, weights=w * power[active], minlength=n_shell)[keep] / counts[keep]
    return k_mean, measured, expected, counts[keep]


# --------------------------------------------------------------------------------------
# Zel'dovich displacements and degradation
# --------------------------------------------------------------------------------------


def zeldovich_displacements(field: DensityField) -> ZeldovichGrid:
    """psi(q) with psi_k = i k delta_k / k^2 (theory.md §8.3), comoving Mpc for D = 1."""
    n, box = field.grid_size, field.box_mpc
    kx, ky, kz = _wavevectors(n, box)
    k2 = kx**2 + ky**2 + kz**2
    k2[0, 0, 0] = 1.0  # the k = 0 mode of the field is zero anyway
    potential_k = field.fourier / k2
    displacement = np.empty((3, n, n, n))
    for axis, k in enumerate((kx, ky, kz)):
        displacement[axis] = np.fft.irfftn(1j * k * potential_k, s=(n, n, n), axes=(0, 1, 2))
    return ZeldovichGrid(n, box, displacement, 0.0, dict(field.info, seed=field.seed))


def _lattice_index_to_block(lattice_index: np.ndarray, grid_size: int, factor: int) -> np.ndarray:
    n_coarse = grid_size // factor
    iz = lattice_index % grid_size
    iy = (lattice_index // grid_size) % grid_size
    ix = lattice_index // (grid_size * grid_size)
    return ((ix // factor) * n_coarse + iy // factor) * n_coarse + iz // factor


def _block_average_particles(positions, velocities, masses, lattice_index, grid_size, factor, extra=(), period=None,
                             hubble=0.0):
    """Average complete factor^3 blocks; masses add.  Returns arrays for the kept blocks.

    With ``period`` (the box side in the positions' unit) a block that straddles the periodic
    wrap is averaged in the minimum image about one of its members; a member moved by a period
    has ``hubble`` x the shift added to its velocity (the Hubble flow of its new image).
    """
    block = _lattice_index_to_block(lattice_index, grid_size, factor)
    n_blocks = (grid_size // factor) ** 3
    counts = np.bincount(block, minlength=n_blocks)
    complete = np.flatnonzero(counts == factor**3)
    keep = np.isin(block, complete)
    block_kept = np.searchsorted(complete, block[keep])
    n_out = complete.size
    if period is not None:
        reference = np.empty((n_out, 3))
        reference[block_kept] = positions[keep]  # any member of each block
        offset = positions[keep] - reference[block_kept]
        offset -= period * np.round(offset / period)
        shifted = reference[block_kept] + offset
        velocities = velocities.copy()
        velocities[keep] += hubble * (shifted - positions[keep])
        positions = positions.copy()
        positions[keep] = shifted

    def mean_of(values):
        values = values[keep]
        if values.ndim == 1:
            return np.bincount(block_kept, weights=values, minlength=n_out) / factor**3
        return (
            np.stack(
                [np.bincount(block_kept, weights=values[:, c], minlength=n_out) for c in range(values.shape[1])], axis=1
            )
            / factor**3
        )

    out_masses = mean_of(masses) * factor**3
    return complete, mean_of(positions), mean_of(velocities), out_masses, [mean_of(e) for e in extra]


def degrade_by_block_average(ics_or_grid, factor: int = 2):
    """Average factor^3 blocks of Lagrangian lattice cells (seed: 256^3 -> 128^3, Heitmann et al. 2005).

    * A :class:`ZeldovichGrid` (recommended, exact): displacements are averaged over each block and
      the Lagrangian points move to the block centres.  Positions and velocities are linear in psi,
      so this is the same as averaging the particles' positions and velocities over the full
      periodic box; cut the sphere afterwards with :func:`ics_from_zeldovich_grid`.
    * An :class:`InitialConditions` made by this module (IDs encode the lattice cell): positions,
      velocities, energies and mean molecular weights are averaged, masses summed, softenings
      multiplied by ``factor``; blocks cut by the sphere boundary (fewer than factor^3 members) are
      dropped, so the edge differs slightly from averaging before the cut.
    """
    if isinstance(factor, bool) or not isinstance(factor, (int, np.integer)) or factor < 1:
        raise ValueError(f"factor must be a positive integer, got {factor!r}")
    factor = int(factor)
    if isinstance(ics_or_grid, ZeldovichGrid):
        grid = ics_or_grid
        n = grid.grid_size
        if n % factor:
            raise ValueError(f"degrade_by_block_average: grid_size {n} is not divisible by factor {factor}")
        m = n // factor
        coarse = grid.displacement.reshape(3, m, factor, m, factor, m, factor).mean(axis=(2, 4, 6))
        offset = grid.lattice_offset_mpc + 0.5 * (factor - 1) * grid.spacing_mpc
        info = dict(grid.info, parent_grid_size=n, block_factor=factor)
        return ZeldovichGrid(m, grid.box_mpc, coarse, offset, info)
    if isinstance(ics_or_grid, InitialConditions):
        return _degrade_ics(ics_or_grid, factor)
    raise TypeError(
        f"degrade_by_block_average expects a ZeldovichGrid or InitialConditions, got {type(ics_or_grid).__name__}"
    )


def _degrade_ics(ics: InitialConditions, factor: int) -> InitialConditions:
    n = ics.grid_size
    if n is None:
        raise ValueError("degrade_by_block_average: the InitialConditions have no grid_size (not made on a lattice)")
    if n % factor:
        raise ValueError(f"degrade_by_block_average: grid_size {n} is not divisible by factor {factor}")
    m = n // factor
    dm_index = ics.dm_ids.astype(np.int64) - 1
    gas_index = ics.gas_ids.astype(np.int64) - 1 - n**3
    for name, index in (("dm_ids", dm_index), ("gas_ids", gas_index)):
        if index.size and (index.min() < 0 or index.max() >= n**3):
            raise ValueError(f"degrade_by_block_average: {name} do not encode lattice cells of a {n}^3 grid")
    box = ics.parameters.get("box_comoving_mpc")
    period = None if box is None else KPC_PER_MPC * ics.scale_factor * float(box)  # physical kpc
    hubble = float(cosmology.hubble(ics.scale_factor, ics.h))  # km/s/kpc
    dm_block, dm_x, dm_v, dm_m, (dm_eps,) = _block_average_particles(
        ics.dm_positions, ics.dm_velocities, ics.dm_masses, dm_index, n, factor, (ics.dm_softening,), period, hubble
    )
    gas_block, gas_x, gas_v, gas_m, (gas_u, gas_mu, gas_eps) = _block_average_particles(
        ics.gas_positions,
        ics.gas_velocities,
        ics.gas_masses,
        gas_index,
        n,
        factor,
        (ics.gas_internal_energy, ics.gas_mean_molecular_weight, ics.gas_softening),
        period,
        hubble,
    )
    params = dict(ics.parameters, parent_grid_size=n, block_factor=factor, grid_size=m)
    return replace(
        ics,
        gas_positions=gas_x,
        gas_velocities=gas_v,
        gas_masses=gas_m,
        gas_internal_energy=gas_u,
        gas_ids=(gas_block + 1 + m**3).astype(np.int64),
        gas_softening=gas_eps * factor,
        gas_mean_molecular_weight=gas_mu,
        dm_positions=dm_x,
        dm_velocities=dm_v,
        dm_masses=dm_m,
        dm_ids=(dm_block + 1).astype(np.int64),
        dm_softening=dm_eps * factor,
        grid_size=m,
        parameters=params,
    )


# --------------------------------------------------------------------------------------
# Particles
# --------------------------------------------------------------------------------------


def default_softening(grid_size_effective: int) -> tuple[float, float]:
    """Seed Table 1 softenings scaled with the mean spacing: (eps_DM, eps_gas) in physical kpc."""
    eps_dm = REFERENCE_SOFTENING_DM_KPC * REFERENCE_GRID_SIZE / grid_size_effective
    return eps_dm, 0.5 * eps_dm


def physical_from_comoving(offsets_mpc, peculiar_velocity_kms, scale_factor_value: float, h: float):
    """Comoving offsets from the centre [Mpc] and peculiar velocities [km/s] -> physical r [kpc], v [km/s].

    r = a x and v = H(a) r + v_pec (theory.md §8.3, §8.4 step 2).
    """
    r = KPC_PER_MPC * scale_factor_value * np.asarray(offsets_mpc, dtype=float)
    v = float(cosmology.hubble(scale_factor_value, h)) * r + np.asarray(peculiar_velocity_kms, dtype=float)
    return r, v


def cut_sphere(positions_mpc, box_mpc: float, radius_mpc: float, centre_mpc=None):
    """Select points within ``radius_mpc`` of the centre in a periodic box (minimum image).

    Returns ``(mask, offsets)`` with offsets = minimum-image position - centre for the selected points.
    """
    x = np.asarray(positions_mpc, dtype=float)
    centre = np.full(3, box_mpc / 2.0) if centre_mpc is None else np.asarray(centre_mpc, dtype=float)
    d = x - centre
    d -= box_mpc * np.round(d / box_mpc)
    mask = np.einsum("ij,ij->i", d, d) < radius_mpc**2
    return mask, d[mask]


def split_into_gas_and_dm(
    positions_kpc,
    velocities_kms,
    masses_msun,
    lattice_ids,
    *,
    n_lattice: int,
    dm_fraction: float,
    internal_energy: float,
    mean_molecular_weight: float,
    softening_dm: float,
    softening_gas: float,
) -> dict:
    """Seed §8.4 step 4: each particle -> DM (dm_fraction of the mass) + gas at the same position and velocity.

    ``lattice_ids`` >= 1; gas ids are offset by ``n_lattice``.  Returns the InitialConditions
    particle fields as a dict.
    """
    count = len(masses_msun)
    x = np.ascontiguousarray(positions_kpc, dtype=float)
    v = np.ascontiguousarray(velocities_kms, dtype=float)
    m = np.asarray(masses_msun, dtype=float)
    ids = np.asarray(lattice_ids, dtype=np.int64)
    return {
        "gas_positions": x.copy(),
        "gas_velocities": v.copy(),
        "gas_masses": (1.0 - dm_fraction) * m,
        "gas_internal_energy": np.full(count, internal_energy),
        "gas_ids": ids + n_lattice,
        "gas_softening": np.full(count, softening_gas),
        "gas_mean_molecular_weight": np.full(count, mean_molecular_weight),
        "dm_positions": x,
        "dm_velocities": v,
        "dm_masses": dm_fraction * m,
        "dm_ids": ids.copy(),
        "dm_softening": np.full(count, softening_dm),
    }


def _check_positive(name: str, value) -> float:
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be a finite number > 0, got {value}")
    return value


def _zeldovich_sphere(grid: ZeldovichGrid, a: float, radius_mpc: float, h: float):
    """Lattice points inside the sphere after the Zel'dovich move, in physical units (theory.md §8.3).

    Comoving x = q + D psi with D = a (EdS growth), cut on the minimum-image offset from the box
    centre; peculiar velocity a H D psi.  Returns (flat lattice indices inside, physical positions
    [kpc] about the centre, physical velocities [km/s] including the Hubble flow).
    """
    n, box = grid.grid_size, grid.box_mpc
    growth = float(cosmology.growth_factor(a))
    centre = box / 2.0
    q = grid.lagrangian_coordinates()
    # Minimum-image comoving offsets from the centre, one axis at a time to bound memory.
    r2 = np.zeros(n**3)
    offsets = []
    for axis in range(3):
        shape = [1, 1, 1]
        shape[axis] = n
        d = (q.reshape(shape) + growth * grid.displacement[axis]).ravel() - centre
        d -= box * np.round(d / box)
        r2 += d * d
        offsets.append(d)
    inside = np.flatnonzero(r2 < radius_mpc**2)
    del r2
    offset_in = np.stack([d[inside] for d in offsets], axis=1)
    del offsets
    psi_in = np.stack([grid.displacement[axis].ravel()[inside] for axis in range(3)], axis=1)
    hubble_mpc = KPC_PER_MPC * float(cosmology.hubble(a, h))  # km/s/Mpc
    peculiar = a * hubble_mpc * growth * psi_in  # a dx/dt, f = 1 in EdS
    del psi_in
    positions, velocities = physical_from_comoving(offset_in, peculiar, a, h)
    return inside, positions, velocities


def ics_from_zeldovich_grid(
    grid: ZeldovichGrid,
    z_start: float = 63.0,
    sphere_radius_mpc: float = 32.0,
    *,
    h: float = DEFAULT_H,
    dm_fraction: float = 0.9,
    initial_temperature: float = 100.0,
    mean_molecular_weight: float = DEFAULT_MEAN_MOLECULAR_WEIGHT,
    softening_dm: float | None = None,
    softening_gas: float | None = None,
    seed: int | None = None,
) -> InitialConditions:
    """Zel'dovich particles at z_start, spherical cut and gas/DM split (theory.md §8.3-8.4).

    Comoving x = q + D psi with D = a; peculiar velocity a H D psi; the sphere is cut on the
    displaced positions (minimum image about the box centre); output physical coordinates
    relative to the box centre with the Hubble flow added.
    """
    z_start = _check_positive("z_start", z_start)
    radius = _check_positive("sphere_radius_mpc", sphere_radius_mpc)
    if radius > grid.box_mpc / 2.0:
        raise ValueError(f"sphere_radius_mpc = {radius} exceeds half the box ({grid.box_mpc / 2.0} Mpc)")
    if not 0.0 < dm_fraction < 1.0:
        raise ValueError(f"dm_fraction must lie in (0, 1), got {dm_fraction}")
    temperature = _check_positive("initial_temperature", initial_temperature)
    mu = _check_positive("mean_molecular_weight", mean_molecular_weight)
    eps_dm_default, eps_gas_default = default_softening(grid.grid_size)
    eps_dm = eps_dm_default if softening_dm is None else _check_positive("softening_dm", softening_dm)
    eps_gas = eps_gas_default if softening_gas is None else _check_positive("softening_gas", softening_gas)

    n, box = grid.grid_size, grid.box_mpc
    a = 1.0 / (1.0 + z_start)
    inside, positions, velocities = _zeldovich_sphere(grid, a, radius, h)

    particle_mass = float(cosmology.background_density(0.0, h)) * (KPC_PER_MPC * box) ** 3 / n**3
    u = float(thermo.internal_energy(temperature, mu))
    fields = split_into_gas_and_dm(
        positions,
        velocities,
        np.full(inside.size, particle_mass),
        inside.astype(np.int64) + 1,
        n_lattice=n**3,
        dm_fraction=dm_fraction,
        internal_energy=u,
        mean_molecular_weight=mu,
        softening_dm=eps_dm,
        softening_gas=eps_gas,
    )
    parameters = dict(grid.info)
    parameters.update(
        generator="disph.ics.santa_barbara",
        grid_size=n,
        box_comoving_mpc=box,
        z_start=z_start,
        sphere_radius_mpc=radius,
        dm_fraction=dm_fraction,
        initial_temperature_K=temperature,
        mean_molecular_weight=mu,
        softening_dm_kpc=eps_dm,
        softening_gas_kpc=eps_gas,
        coordinates="physical kpc relative to the sphere centre; velocities include the Hubble flow",
    )
    if seed is None:
        seed = grid.info.get("seed")
    return InitialConditions(
        **fields,
        redshift=z_start,
        time=float(cosmology.cosmic_time(z_start, h)),
        scale_factor=a,
        h=h,
        Omega_m=1.0,
        Omega_b=1.0 - dm_fraction,
        seed=seed,
        grid_size=n,
        parameters=parameters,
    )


def _checked_lattices(grid_size, parent_grid_size, peak_height, peak_overdensity_z0) -> tuple[int, int]:
    """(output lattice, field lattice) of :func:`make_santa_barbara_ics`, with its peak options checked."""
    if peak_height is not None and peak_overdensity_z0 is not None:
        raise ValueError(
            f"give one of peak_height ({peak_height}) and peak_overdensity_z0 ({peak_overdensity_z0}), "
            "not both (set the other to None)"
        )
    n_out = validate_grid_size(grid_size)
    n_field = n_out if parent_grid_size is None else validate_grid_size(parent_grid_size, "parent_grid_size")
    if n_field < n_out:
        raise ValueError(f"parent_grid_size = {n_field} must be >= grid_size = {n_out}")
    return n_out, n_field


def _constrained_zeldovich_grid(n_field: int, n_out: int, box_mpc: float, seed: int, sigma8: float,
                                gamma_shape: float, h: float, spectral_index: float, peak_height: float | None,
                                peak_overdensity_z0: float | None, smoothing_radius_mpc: float, zero_gradient: bool,
                                mean_curvature: bool) -> ZeldovichGrid:
    """The field on the ``n_field`` lattice, its central peak imposed (unless both peak values are None),
    then Zel'dovich displacements, block-averaged down to ``n_out`` if the field lattice is finer."""
    field_ = gaussian_random_field(n_field, box_mpc, seed, sigma8, gamma_shape, h, spectral_index)
    if peak_height is not None or peak_overdensity_z0 is not None:
        field_ = constrain_peak(
            field_,
            peak_height,
            smoothing_radius_mpc,
            zero_gradient,
            peak_overdensity_z0=peak_overdensity_z0,
            mean_curvature=mean_curvature and zero_gradient,
        )
    grid = zeldovich_displacements(field_)
    del field_  # the displacements are three real fields: free the complex one before block-averaging
    if n_field != n_out:
        grid = degrade_by_block_average(grid, n_field // n_out)
    return grid


def make_santa_barbara_ics(
    grid_size: int = SB_DEFAULTS.grid_size,
    seed: int = SB_DEFAULTS.seed,
    z_start: float = SB_DEFAULTS.z_start,
    box_comoving_mpc: float = SB_DEFAULTS.box_comoving_mpc,
    sphere_radius_mpc: float = SB_DEFAULTS.sphere_radius_mpc,
    gamma_shape: float = SB_DEFAULTS.gamma_shape,
    sigma8: float = SB_DEFAULTS.sigma8,
    peak_height: float | None = SB_DEFAULTS.peak_height,
    smoothing_radius_mpc: float = SB_DEFAULTS.smoothing_radius_mpc,
    zero_gradient: bool = SB_DEFAULTS.zero_gradient,
    initial_temperature: float = SB_DEFAULTS.initial_temperature,
    mean_molecular_weight: float = SB_DEFAULTS.mean_molecular_weight,
    softening_dm: float | None = None,
    softening_gas: float | None = None,
    dm_fraction: float = SB_DEFAULTS.dm_fraction,
    *,
    h: float = SB_DEFAULTS.h,
    spectral_index: float = SB_DEFAULTS.spectral_index,
    parent_grid_size: int | None = None,
    peak_overdensity_z0: float | None = SB_DEFAULTS.peak_overdensity_z0,
    mean_curvature: bool = SB_DEFAULTS.mean_curvature,
) -> InitialConditions:
    """Santa Barbara cluster ICs (theory.md §8): constrained SCDM field, Zel'dovich, sphere, gas/DM split.

    Defaults come from :data:`SB_DEFAULTS`.  ``grid_size`` is the lattice of the output particles;
    every grid size of one seed is the same field (Fourier truncation, :func:`gaussian_random_field`).
    With ``parent_grid_size`` (e.g. 256 for ``grid_size=128``) the field is made on the finer
    lattice and block-averaged, as the seed's low-resolution set was.

    The central peak: give exactly one of ``peak_overdensity_z0`` (the 10 Mpc-smoothed overdensity
    at z = 0; default 1.31 = 2.35 sigma_G of the box) and ``peak_height`` (in units of sigma_G,
    the rms of the box's own smoothed modes, 0.558 for the defaults whatever N >= 16; 3.0 is a
    true 3 sigma peak, delta_G = 1.67).  Both None gives an unconstrained realisation.  With
    ``zero_gradient`` and ``mean_curvature`` (defaults) the centre is a maximum of the smoothed
    field (:func:`constrain_peak`).

    Softenings default to the seed's Table 1 scaled with the mean spacing (20/10 kpc at 128^3,
    10/5 at 256^3); set them for the "mixed" runs.  Positions: physical kpc about the sphere
    centre; velocities: physical km/s including the Hubble flow; masses: Msun; time: EdS cosmic
    time in kpc/(km/s).
    """
    started = _time.perf_counter()
    n_out, n_field = _checked_lattices(grid_size, parent_grid_size, peak_height, peak_overdensity_z0)
    _check_positive("box_comoving_mpc", box_comoving_mpc)
    grid = _constrained_zeldovich_grid(n_field, n_out, box_comoving_mpc, seed, sigma8, gamma_shape, h, spectral_index,
                                       peak_height, peak_overdensity_z0, smoothing_radius_mpc, zero_gradient,
                                       mean_curvature)
    ics = ics_from_zeldovich_grid(
        grid,
        z_start,
        sphere_radius_mpc,
        h=h,
        dm_fraction=dm_fraction,
        initial_temperature=initial_temperature,
        mean_molecular_weight=mean_molecular_weight,
        softening_dm=softening_dm,
        softening_gas=softening_gas,
        seed=seed,
    )
    ics.parameters.update(
        seed=seed,
        sigma8=sigma8,
        gamma_shape=gamma_shape,
        h=h,
        spectral_index=spectral_index,
        smoothing_radius_mpc=smoothing_radius_mpc,
        zero_gradient=zero_gradient,
        mean_curvature=mean_curvature and zero_gradient,
        field_grid_size=n_field,
        generation_seconds=round(_time.perf_counter() - started, 3),
    )
    ics.parameters.setdefault("peak_height", "none")
    return ics


def box_sigma_gaussian(smoothing_radius_mpc: float = SB_DEFAULTS.smoothing_radius_mpc, *,
                       box_mpc: float = SB_DEFAULTS.box_comoving_mpc, sigma8: float = SB_DEFAULTS.sigma8,
                       gamma_shape: float = SB_DEFAULTS.gamma_shape, h: float = SB_DEFAULTS.h,
                       spectral_index: float = SB_DEFAULTS.spectral_index) -> float:
    """sigma_G of the box's active modes at z = 0 (0.558 for the defaults; the same for every N >= 16)."""
    n = GRID_SIZE_MIN
    zero = DensityField(n, float(box_mpc), np.zeros((n, n, n // 2 + 1), complex), 0, sigma8, gamma_shape, h,
                        spectral_index)
    return gaussian_sigma_of_box(zero, smoothing_radius_mpc)


def describe_peak(peak_overdensity_z0: float | None = SB_DEFAULTS.peak_overdensity_z0,
                  peak_height: float | None = SB_DEFAULTS.peak_height,
                  zero_gradient: bool = SB_DEFAULTS.zero_gradient,
                  mean_curvature: bool = SB_DEFAULTS.mean_curvature,
                  smoothing_radius_mpc: float = SB_DEFAULTS.smoothing_radius_mpc) -> str:
    """One line saying which central peak these settings impose, in sigma of the box's own modes."""
    if peak_overdensity_z0 is None and peak_height is None:
        return "central peak: none (unconstrained realisation)"
    sigma = box_sigma_gaussian(smoothing_radius_mpc)
    value = peak_overdensity_z0 if peak_overdensity_z0 is not None else peak_height * sigma
    imposed = ("value, zero gradient and mean curvature" if zero_gradient and mean_curvature
               else "value and zero gradient" if zero_gradient else "value only")
    return (f"central peak: delta_G(z=0) = {value:.3g} on {smoothing_radius_mpc:g} Mpc = {value / sigma:.2f} "
            f"sigma_G of the box's modes (sigma_G = {sigma:.3f}); {imposed}")
