"""Santa Barbara cluster analysis: centre, R200, profiles, entropy core, maps, clumps, report.

Works on plain arrays (:class:`Snapshot`) read from SWIFT-layout snapshots with
:func:`load_snapshot`; imports nothing from the simulation engine.  Units: physical
kpc, Msun, km/s; entropy s = ln(T[K] / rho[Msun Mpc^-3]^(2/3)) (seed Eq. 7).
"""

from ..cosmology import background_density
from ..thermo import entropy, temperature
from .clumps import (
                     ClumpCatalogue,
                     ClumpTrack,
                     cumulative_mass_function,
                     find_clumps,
                     select_tracking_clump,
                     stack_gas_mass_distance,
                     substructure_mass_functions,
                     track_clump,
)
from .command import add_analyze_arguments, main_analyze, run_analyze
from .halo import AnalysisWarning, ClusterInfo, find_cluster
from .maps import MapSet, make_maps
from .profiles import EntropyCore, EntropyDistribution, Profiles, entropy_core, entropy_distribution, radial_profiles
from .reference import REFERENCE_VALUES
from .report import analyze_runs
from .snapshot import GasParticles, ParticleSpecies, Snapshot, find_snapshots, load_snapshot

__all__ = [
    "REFERENCE_VALUES",
    "AnalysisWarning",
    "ClumpCatalogue",
    "ClumpTrack",
    "ClusterInfo",
    "EntropyCore",
    "EntropyDistribution",
    "GasParticles",
    "MapSet",
    "ParticleSpecies",
    "Profiles",
    "Snapshot",
    "add_analyze_arguments",
    "analyze_runs",
    "background_density",
    "cumulative_mass_function",
    "entropy",
    "entropy_core",
    "entropy_distribution",
    "find_clumps",
    "find_cluster",
    "find_snapshots",
    "load_snapshot",
    "main_analyze",
    "make_maps",
    "radial_profiles",
    "run_analyze",
    "select_tracking_clump",
    "stack_gas_mass_distance",
    "substructure_mass_functions",
    "temperature",
    "track_clump",
]
