"""Synthetic particle sets with known answers, for verifying and timing the analysis.

* NFW haloes (Navarro, Frenk & White 1997) with analytic R200 and M200;
* Plummer spheres with velocities drawn from their isotropic distribution function
  (rejection method of Aarseth, Hénon & Wielen 1974);
* :func:`synthetic_cluster`: an NFW cluster with gas, cold subclumps and a diffuse
  background, sized like a 2 x 64^3 Santa Barbara snapshot.

Units: kpc, Msun, km/s.
"""

from __future__ import annotations

import math

import numpy as np

from ..constants import DEFAULT_H
from ..cosmology import background_density
from ..thermo import internal_energy_from_entropy
from ..units import ASTRO_UNITS
from .snapshot import GasParticles, ParticleSpecies, Snapshot

G = ASTRO_UNITS.gravitational_constant


def random_directions(n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) unit vectors distributed isotropically."""
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1)[:, None]


def nfw_mass_function(x):
    """m(x) = ln(1 + x) - x / (1 + x), the NFW enclosed mass in units of 4 pi rho_s r_s^3."""
    x = np.asarray(x, dtype=np.float64)
    return np.log1p(x) - x / (1.0 + x)


def nfw_r200(m200: float, redshift: float = 0.0, h: float = DEFAULT_H, omega_matter: float = 1.0,
             overdensity: float = 200.0) -> float:
    """R200 (kpc) of a halo of mass M200 (Msun): M200 = overdensity * rho_bg * 4/3 pi R200^3."""
    rho = overdensity * background_density(redshift, h, omega_matter)
    return (3.0 * m200 / (4.0 * math.pi * rho)) ** (1.0 / 3.0)


def nfw_enclosed_mass(r, m200: float, concentration: float, r200: float):
    """M(<r) (Msun) of an NFW halo normalised to M200 at R200."""
    return m200 * nfw_mass_function(np.asarray(r) * concentration / r200) / nfw_mass_function(concentration)


def sample_nfw_radii(n: int, concentration: float, r200: float, r_max: float, rng: np.random.Generator):
    """Radii (kpc) of ``n`` particles following an NFW profile truncated at ``r_max``."""
    x_max = concentration * r_max / r200
    x = np.concatenate([[0.0], np.geomspace(1e-6, x_max, 4096)])
    cdf = nfw_mass_function(x) / nfw_mass_function(x_max)
    return np.interp(rng.random(n), cdf, x) * r200 / concentration


def sample_radii(n: int, density, r_max: float, rng: np.random.Generator, r_min: float = 1e-3) -> np.ndarray:
    """Radii (kpc) of ``n`` particles drawn from a spherical ``density(r)`` (any normalisation) inside ``r_max``."""
    r = np.concatenate([[0.0], np.geomspace(r_min, r_max, 4096)])
    shell = 4.0 * math.pi * r**2 * density(np.maximum(r, r_min))
    cdf = np.concatenate([[0.0], np.cumsum(0.5 * (shell[1:] + shell[:-1]) * np.diff(r))])
    return np.interp(rng.random(n), cdf / cdf[-1], r)


def sample_plummer(n: int, mass: float, scale: float, rng: np.random.Generator, r_max: float | None = None,
                   velocity_scale: float = 1.0):
    """Positions (kpc, about 0) and velocities (km/s) of a Plummer sphere of total ``mass``.

    Radii are drawn from M(<r) = M r^3 / (r^2 + a^2)^(3/2), truncated at ``r_max``;
    speeds from the isotropic distribution function, q = v / v_esc with density
    q^2 (1 - q^2)^(7/2), v_esc^2 = 2 G M / sqrt(r^2 + a^2), scaled by ``velocity_scale``.
    """
    f_max = 1.0 if r_max is None else (r_max**3 / (r_max**2 + scale**2) ** 1.5)
    u = rng.random(n) * f_max
    u = np.clip(u, 1e-12, 1.0 - 1e-12)
    r = scale / np.sqrt(u ** (-2.0 / 3.0) - 1.0)
    positions = r[:, None] * random_directions(n, rng)
    q = np.empty(n)
    filled = 0
    while filled < n:  # rejection sampling; g(q) <= 0.1 on [0, 1]
        trial = rng.random(2 * (n - filled) + 16)
        accept = rng.random(trial.size) * 0.1 < trial**2 * (1.0 - trial**2) ** 3.5
        take = trial[accept][: n - filled]
        q[filled:filled + take.size] = take
        filled += take.size
    v_esc = np.sqrt(2.0 * G * mass) * (r * r + scale * scale) ** -0.25
    velocities = (velocity_scale * q * v_esc)[:, None] * random_directions(n, rng)
    return positions, velocities


def plummer_potential(r, mass: float, scale: float):
    """phi(r) = -G M / sqrt(r^2 + a^2) in (km/s)^2."""
    return -G * mass / np.sqrt(np.asarray(r) ** 2 + scale * scale)


SYNTHETIC_SOFTENING_GAS = 10.0
SYNTHETIC_SOFTENING_DM = 20.0
"""Softenings (kpc) synthetic snapshots carry unless given: the seed's Table 1 values."""


def make_snapshot(gas: dict | None, dm: dict | None, **kwargs) -> Snapshot:
    """Snapshot from dicts of arrays (keys as in GasParticles / ParticleSpecies).

    Species without ``softening`` get SYNTHETIC_SOFTENING_GAS / SYNTHETIC_SOFTENING_DM, as a run's
    snapshot would store them.
    """
    species = []
    for fields, cls, softening in ((gas, GasParticles, SYNTHETIC_SOFTENING_GAS),
                                   (dm, ParticleSpecies, SYNTHETIC_SOFTENING_DM)):
        if fields is None:
            species.append(None)
            continue
        fields = dict(fields)
        fields.setdefault("softening", np.full(len(fields["masses"]), softening))
        species.append(cls(**fields))
    return Snapshot(gas=species[0], dm=species[1], **kwargs)


SYNTHETIC_PAIR_MASS = 1.819e16 / 64**3
"""Msun per gas + DM pair: the Santa Barbara box at 64^3 (10 % gas)."""


def _cluster_species(species: str, rng: np.random.Generator, n_halo: int, n_background: int, concentration: float,
                     r200: float, v200: float, clumps: dict, background_radius: float):
    """(positions, velocities, kind) of one species of :func:`synthetic_cluster`.

    kind: 0 halo, k >= 1 the k-th clump, -1 background.  DM follows NFW with a dispersion of v200,
    gas an NFW profile with a 100 kpc core and a tenth of it; clump gas is twice as extended and colder.
    """
    parts_pos, parts_vel, parts_kind = [], [], []
    if species == "dm":
        r = sample_nfw_radii(n_halo, concentration, r200, 2.0 * r200, rng)
    else:  # gas: NFW with a 100 kpc core
        r_s = r200 / concentration
        r = sample_radii(n_halo, lambda x, r_s=r_s: 1.0 / ((x + 100.0) * (x + r_s) ** 2), 2.0 * r200, rng)
    parts_pos.append(r[:, None] * random_directions(n_halo, rng))
    sigma = v200 if species == "dm" else 0.1 * v200
    parts_vel.append(rng.normal(scale=sigma / math.sqrt(3.0), size=(n_halo, 3)))
    parts_kind.append(np.zeros(n_halo, int))
    clump_n, clump_masses = clumps["n"], clumps["masses"]
    for k in range(len(clump_n)):
        scale = 0.02 * r200 * (clump_masses[k] / 1e13) ** (1.0 / 3.0) * (1.0 if species == "dm" else 2.0)
        pos, vel = sample_plummer(clump_n[k], clump_n[k] * SYNTHETIC_PAIR_MASS, scale, rng, r_max=5.0 * scale,
                                  velocity_scale=0.8 if species == "dm" else 0.2)
        parts_pos.append(pos + clumps["centres"][k])
        parts_vel.append(vel + clumps["bulk"][k])
        parts_kind.append(np.full(clump_n[k], k + 1))
    rb = background_radius * rng.random(n_background) ** (1.0 / 3.0)
    pos = rb[:, None] * random_directions(n_background, rng)
    parts_pos.append(pos)
    parts_vel.append(0.05 * pos + rng.normal(scale=100.0, size=(n_background, 3)))  # H0 = 0.05 km/s/kpc
    parts_kind.append(np.full(n_background, -1))
    return np.concatenate(parts_pos), np.concatenate(parts_vel), np.concatenate(parts_kind)


def _gas_with_entropy_profile(gas: dict, dm: dict, gas_kind: np.ndarray, with_density: bool) -> Snapshot:
    """Set u so that the gas has s(r) = -4 + ln(1 + (r / 150 kpc)^1.1) (clumps: s = -7) at its SSPH density."""
    from .sph import gas_density, gas_support

    snap = make_snapshot(gas, dm, redshift=0.0, label="synthetic")
    rho = gas_density(snap)  # computed from 128 neighbours (a real snapshot stores both)
    support = gas_support(snap)
    radius = np.sqrt((gas["positions"] ** 2).sum(axis=1))
    target_s = -4.0 + np.log1p((radius / 150.0) ** 1.1)
    target_s[gas_kind > 0] = -7.0  # cold clumps
    gas["internal_energy"] = internal_energy_from_entropy(target_s, rho)
    gas["density"] = rho if with_density else None
    gas["smoothing_length"] = support if with_density else None
    return make_snapshot(gas, dm, redshift=0.0, label="synthetic")


def synthetic_cluster(n_per_species: int = 64**3, seed: int = 2016, m200: float = 1.2e15,
                      concentration: float = 5.0, n_clumps: int = 12, background_radius: float = 32000.0,
                      with_density: bool = True, background: bool = True) -> tuple[Snapshot, dict]:
    """A z = 0 cluster snapshot sized like the 2 x 64^3 Santa Barbara run, with its true parameters.

    Particle masses follow the Santa Barbara box at 64^3 (6.94e10 Msun per pair, 10 % gas).
    Dark matter and gas each hold: an NFW halo out to 2 R200 (isotropic Gaussian
    velocities with the circular speed at R200 as 3D dispersion), ``n_clumps``
    Plummer subclumps inside R200 (cold gas, bound), and a uniform background sphere
    of radius ``background_radius`` expanding with the Hubble flow.  Halo gas follows an
    NFW profile with a 100 kpc core and has the entropy profile
    s(r) = -4 + ln(1 + (r / 150 kpc)^1.1) built from its SSPH density; clump gas has s = -7.
    Returns (snapshot, truth) where truth holds r200, m200, clump masses and positions.
    With ``background=False`` there is no background: M200 is raised so that the halo holds
    every particle not in a clump (a stress test, ~60 % of the particles inside R200).
    """
    rng = np.random.default_rng(seed)
    pair_mass = SYNTHETIC_PAIR_MASS
    m_dm, m_gas = 0.9 * pair_mass, 0.1 * pair_mass
    clump_masses = np.geomspace(2e12, 4e13, n_clumps)
    clump_n = np.maximum(64, np.round(clump_masses / pair_mass).astype(int))
    if not background:
        halo_mass = (n_per_species - clump_n.sum()) * pair_mass
        m200 = halo_mass * nfw_mass_function(concentration) / nfw_mass_function(2.0 * concentration)
    r200 = nfw_r200(m200)
    v200 = math.sqrt(G * m200 / r200)
    n_halo = int(round(nfw_enclosed_mass(2.0 * r200, m200, concentration, r200) / pair_mass))
    if not background:
        n_halo = n_per_species - int(clump_n.sum())
    n_background = n_per_species - n_halo - clump_n.sum()
    if n_background < 0:
        raise ValueError("n_per_species too small for the halo and clumps")
    clump_centres = random_directions(n_clumps, rng) * rng.uniform(0.3, 0.9, n_clumps)[:, None] * r200
    clump_bulk = random_directions(n_clumps, rng) * 0.7 * v200
    clumps = dict(n=clump_n, masses=clump_masses, centres=clump_centres, bulk=clump_bulk)
    dm_pos, dm_vel, _ = _cluster_species("dm", rng, n_halo, n_background, concentration, r200, v200, clumps,
                                         background_radius)
    gas_pos, gas_vel, gas_kind = _cluster_species("gas", rng, n_halo, n_background, concentration, r200, v200,
                                                  clumps, background_radius)
    n = n_per_species
    ids = np.arange(n, dtype=np.int64)
    dm = dict(positions=dm_pos, velocities=dm_vel, masses=np.full(n, m_dm), particle_ids=ids + n)
    gas = dict(positions=gas_pos, velocities=gas_vel, masses=np.full(n, m_gas), particle_ids=ids,
               internal_energy=np.ones(n))
    snap = _gas_with_entropy_profile(gas, dm, gas_kind, with_density)
    truth = dict(r200=r200, m200=m200, clump_centres=clump_centres, clump_masses=clump_n * pair_mass,
                 n_halo=n_halo, n_background=n_background)
    return snap, truth
