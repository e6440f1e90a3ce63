"""SPH kernels with compact support.

Convention (stated once for the whole package, theory.md §0): the
**smoothing length is the support radius H**; W(r, H) = 0 for r >= H.
Everywhere in disph ``smoothing_length`` means H.  Only snapshot files convert
(they store SWIFT's h = H / gamma_K, see :func:`kernel_gamma`).

A kernel is written W(r, H) = C_D / H^D * w_D(q) with q = r / H.  The scalar
functions below return the dimensionless pieces so that callers multiply by the
appropriate power of H once:

* :func:`kernel_w`   -> C_D w_D(q)                    (W * H^D)
* :func:`kernel_dw`  -> C_D w_D'(q)                   (dW/dr * H^(D+1))
* :func:`kernel_dwh` -> C_D [D w_D(q) + q w_D'(q)]    (-dW/dH * H^(D+1))

They are numba functions meant to be inlined into neighbour loops, where
``kernel_id`` and ``dim`` are compile-time constants.  :func:`kernel_value`,
:func:`kernel_derivative` and :func:`kernel_dh` are NumPy versions for analysis
and tests.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

WENDLAND_C4 = 0
CUBIC_SPLINE = 1

KERNEL_IDS = {"wendland_c4": WENDLAND_C4, "cubic_spline": CUBIC_SPLINE}
"""The kernel registry: name -> integer id (the one place kernel names are spelled)."""

DEFAULT_KERNEL = "wendland_c4"


def names() -> list[str]:
    """Every registered kernel name."""
    return list(KERNEL_IDS)

# Normalisations C_D (theory.md §1.1 for Wendland C4; cubic spline with support H).
_NORM = np.array(
    [
        [1.5, 9.0 / math.pi, 495.0 / (32.0 * math.pi)],  # Wendland C4, D = 1, 2, 3
        [4.0 / 3.0, 40.0 / (7.0 * math.pi), 8.0 / math.pi],  # cubic spline, D = 1, 2, 3
    ]
)

# H / h_DA with h_DA = 2 sigma (Dehnen & Aly 2012; SWIFT's kernel_gamma), theory.md §0.
_GAMMA = np.array(
    [
        [1.936492, 2.171239, 2.207940],
        [1.732051, 1.778002, 1.825742],
    ]
)

VOLUME_UNIT_SPHERE = (2.0, math.pi, 4.0 * math.pi / 3.0)
"""V_D such that the volume of a D-ball of radius H is V_D H^D."""


def kernel_id(name: str) -> int:
    """Integer id of a kernel given its name (``"wendland_c4"`` or ``"cubic_spline"``)."""
    try:
        return KERNEL_IDS[name]
    except KeyError:
        raise ValueError(f"unknown kernel {name!r}; choose one of {sorted(KERNEL_IDS)}") from None


def kernel_gamma(name: str, dim: int) -> float:
    """Ratio H / h of the support radius to SWIFT's smoothing length h = 2 sigma."""
    _check_dim(dim)
    return float(_GAMMA[kernel_id(name), dim - 1])


def kernel_norm(name: str, dim: int) -> float:
    """Normalisation C_D of the kernel in ``dim`` dimensions."""
    _check_dim(dim)
    return float(_NORM[kernel_id(name), dim - 1])


def _check_dim(dim: int) -> None:
    if dim not in (1, 2, 3):
        raise ValueError(f"dimension must be 1, 2 or 3, got {dim!r}")


@nb.njit(inline="always", cache=True)
def _norm(kid, dim):
    if kid == WENDLAND_C4:
        if dim == 1:
            return 1.5
        elif dim == 2:
            return 9.0 / math.pi
        return 495.0 / (32.0 * math.pi)
    if dim == 1:
        return 4.0 / 3.0
    elif dim == 2:
        return 40.0 / (7.0 * math.pi)
    return 8.0 / math.pi


@nb.njit(inline="always", cache=True)
def kernel_w(kid, dim, q):
    """C_D w_D(q); zero for q >= 1."""
    if kid == WENDLAND_C4:
        om = max(1.0 - q, 0.0)  # branch-free: the polynomial vanishes with om beyond the support
        if dim == 1:
            om2 = om * om
            return 1.5 * om2 * om2 * om * (1.0 + 5.0 * q + 8.0 * q * q)
        om3 = om * om * om
        return _norm(kid, dim) * om3 * om3 * (1.0 + 6.0 * q + (35.0 / 3.0) * q * q)
    if q >= 1.0:
        return 0.0
    om = 1.0 - q
    if q < 0.5:
        return _norm(kid, dim) * (1.0 - 6.0 * q * q + 6.0 * q * q * q)
    return _norm(kid, dim) * 2.0 * om * om * om


@nb.njit(inline="always", cache=True)
def kernel_dw(kid, dim, q):
    """C_D w_D'(q) (derivative with respect to q); zero for q >= 1, always <= 0."""
    if kid == WENDLAND_C4:
        om = max(1.0 - q, 0.0)
        if dim == 1:
            om2 = om * om
            return -21.0 * q * om2 * om2 * (1.0 + 4.0 * q)
        om2 = om * om
        return _norm(kid, dim) * (-56.0 / 3.0) * q * om2 * om2 * om * (1.0 + 5.0 * q)
    if q >= 1.0:
        return 0.0
    om = 1.0 - q
    if q < 0.5:
        return _norm(kid, dim) * (-12.0 * q + 18.0 * q * q)
    return _norm(kid, dim) * (-6.0) * om * om


@nb.njit(inline="always", cache=True)
def kernel_dw_over_q(kid, dim, q):
    """C_D w_D'(q) / q, finite at q = 0; zero for q >= 1.

    The pair loops need grad W = dx w'(q) / (q H^(D+2)); for the Wendland kernel this
    factor is a polynomial, so no division by r is needed."""
    if kid == WENDLAND_C4:
        om = max(1.0 - q, 0.0)
        if dim == 1:
            om2 = om * om
            return -21.0 * om2 * om2 * (1.0 + 4.0 * q)
        om2 = om * om
        return _norm(kid, dim) * (-56.0 / 3.0) * om2 * om2 * om * (1.0 + 5.0 * q)
    if q >= 1.0:
        return 0.0
    if q < 0.5:
        return _norm(kid, dim) * (-12.0 + 18.0 * q)
    om = 1.0 - q
    return _norm(kid, dim) * (-6.0) * om * om / q


@nb.njit(inline="always", cache=True)
def kernel_dwh(kid, dim, q):
    """C_D [D w_D(q) + q w_D'(q)], so that dW/dH = -kernel_dwh / H^(D+1) (theory.md §1.2)."""
    return dim * kernel_w(kid, dim, q) + q * kernel_dw(kid, dim, q)


@nb.njit(cache=True)
def _vector_eval(kid, dim, q, which):
    out = np.empty(q.size)
    for i in range(q.size):
        if which == 0:
            out[i] = kernel_w(kid, dim, q[i])
        elif which == 1:
            out[i] = kernel_dw(kid, dim, q[i])
        else:
            out[i] = kernel_dwh(kid, dim, q[i])
    return out


def _evaluate(r, support, dim, kernel, which, power):
    _check_dim(dim)
    r = np.asarray(r, dtype=np.float64)
    support = np.asarray(support, dtype=np.float64)
    q = np.ascontiguousarray((r / support).ravel())
    shape = np.broadcast(r, support).shape
    values = _vector_eval(kernel_id(kernel), dim, q, which).reshape(shape)
    return values / support ** (dim + power)


def kernel_value(r, support, dim: int = 3, kernel: str = "wendland_c4") -> np.ndarray:
    """W(r, H) for arrays ``r`` and support radius ``support`` (same units as r); units length^-D."""
    return _evaluate(r, support, dim, kernel, 0, 0)


def kernel_derivative(r, support, dim: int = 3, kernel: str = "wendland_c4") -> np.ndarray:
    """dW/dr at (r, H); units length^-(D+1)."""
    return _evaluate(r, support, dim, kernel, 1, 1)


def kernel_dh(r, support, dim: int = 3, kernel: str = "wendland_c4") -> np.ndarray:
    """dW/dH at (r, H); units length^-(D+1)."""
    return -_evaluate(r, support, dim, kernel, 2, 1)
