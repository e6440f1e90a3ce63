"""Compile the numba kernels of the common configurations once; numba caches them on disk."""

from __future__ import annotations

import numpy as np

from .hydro.engine import HydroConfig, HydroSolver
from .ics.lattice import cubic_lattice
from .particles import make_gas


def warm_up(verbose: bool = False) -> None:
    """Run one tiny hydro evaluation for every scheme in 1D, 2D, 3D (periodic) and 3D (open)."""
    from .hydro import schemes

    rng = np.random.default_rng(0)
    cases = [(1, True, 64), (2, True, 16), (3, True, 8), (3, False, 8)]
    for scheme in schemes.names():
        for dim, periodic, n in cases:
            x = cubic_lattice([n] * dim, [0] * dim, [1] * dim, jitter=0.3, rng=rng) % 1.0
            gas = make_gas(x, np.zeros_like(x), 1.0 / len(x), 1.0)
            config = HydroConfig(scheme=scheme, dim=dim, periodic=periodic, box_size=1.0)
            HydroSolver(config).compute(gas)
            if verbose:
                print(f"  {scheme} {dim}D {'periodic' if periodic else 'open'}: ok")
