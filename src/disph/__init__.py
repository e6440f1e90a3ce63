"""disph: cosmological N-body + SPH with standard SPH and density-independent SPH.

Reproduces the numerical system of Saitoh & Makino (2016), "Santa Barbara
cluster comparison test with DISPH".
"""

from pathlib import Path as _Path

from .numba_cache import invalidate_stale_kernels as _invalidate_stale_kernels

__version__ = "0.1.0"

# Compiled kernels cached for other sources would run stale code (disph.numba_cache).
_invalidate_stale_kernels(_Path(__file__).parent)

__all__ = ["__version__"]
