"""Hydro schemes: the contract a scheme fulfils and the registry that names them.

A scheme is a module (or any namespace) that declares what it adds to the engine's
common neighbour loops (:mod:`disph.hydro.engine`); it never loops over particles
and never imports the engine.  The contract (docs/schemes.md has a worked example):

Declarations
    ``NAME``: registry name; ``CITATION``: the paper(s);
    ``Params``: a ``NamedTuple`` of floats with defaults, the scheme's parameters
    (``HydroConfig.scheme_parameters`` overrides them); the kernels receive them as
    a plain tuple of floats in field order;
    ``ACCUMULATORS``: names of the scheme's sums in the density pass (may be empty);
    ``STATE``: names of the per-particle force-state slots, the columns of the
    particle field ``force_state`` (at least one).

Inlined numba functions (``@nb.njit(inline="always", cache=True)``), fixed signatures
    ``density_init() -> acc``: the zero sums, a tuple of ``len(ACCUMULATORS)`` floats;
    ``density_pair(acc, mass_j, u_j, w, dwh, params) -> acc``: add one neighbour, with
    ``w`` = C_D w(q) and ``dwh`` = C_D [D w(q) + q w'(q)], both without H powers
    (multiply by H^-D, resp. -H^-(D+1), for the sum and its H derivative);
    ``density_finish(acc, local, gamma, params) -> (pressure, density_scheme, state)``:
    the particle's pressure, the density the scheme evolves with and its force
    state (a tuple of ``len(STATE)`` floats); ``local`` is a :class:`DensityLocal`;
    ``force_pair(state_i, state_j, mass_i, mass_j, u_i, u_j, gamma, params) -> (A_ij, B_ij)``:
    coefficients of the generic equations (theory.md §2–§3), plain arithmetic (the force pass
    evaluates it for non-pair candidates too and discards those values):
    dv_i/dt = -sum_j m_j [A_ij grad_i W(H_i) + B_ij grad_i W(H_j)] + AV,
    du_i/dt =  sum_j m_j A_ij v_ij . grad_i W(H_i) + AV + AC;
    ``predict_state(state, density, u, density_ratio, energy_ratio, gamma, params)
    -> (state, pressure, density_scheme)``: the state of a particle between its own
    density evaluations (inactive neighbours under block time steps, theory.md §7.1);
    getters ``pressure``, ``soundspeed``, ``entropy`` with the signature
    ``(density_scheme, u, gamma, params)``: written with arithmetic and NumPy ufuncs
    only, so that the same function serves one particle inside the loops and whole
    arrays outside them (:func:`thermodynamics`).

The engine's loops are specialised per scheme by a closure constant, the scheme's
:func:`key`; the dispatchers below resolve that constant at compile time to the
scheme's own functions, so no run-time branch remains and the compiled loops are
cached on disk.  The key carries a hash of the scheme's function sources, so an
edited scheme compiles afresh instead of reusing a stale cache entry.

Registry: :func:`names`, :func:`get`, :func:`register`, :func:`unregister`.
"""

from __future__ import annotations

import hashlib
import inspect
from types import ModuleType
from typing import Any, NamedTuple

import numpy as np
from numba import types
from numba.core.registry import CPUDispatcher
from numba.extending import overload

from . import disph, ssph

FUNCTIONS = ("density_init", "density_pair", "density_finish", "force_pair", "predict_state",
             "pressure", "soundspeed", "entropy")
"""The numba functions every scheme supplies (see the module docstring)."""

DECLARATIONS = ("NAME", "CITATION", "Params", "ACCUMULATORS", "STATE")


class DensityLocal(NamedTuple):
    """What the engine knows of particle i at the end of its density pass.

    ``h``: support radius H; ``dim``: D; ``mass``, ``u``: m_i, u_i; ``rho``, ``number_density``:
    sum_j m_j W_ij and sum_j W_ij (mass / length^D, 1 / length^D); ``drho_dh``, ``dn_dh``: their
    H derivatives; ``h_inv_d`` = H^-D and ``h_inv_d1`` = H^-(D+1), the factors that turn the
    scheme's raw sums into densities and (with a minus sign) H derivatives."""

    h: float
    dim: int
    mass: float
    u: float
    rho: float
    number_density: float
    drho_dh: float
    dn_dh: float
    h_inv_d: float
    h_inv_d1: float


_BY_NAME: dict[str, Any] = {}
_BY_KEY: dict[str, Any] = {}


def names() -> list[str]:
    """Registered scheme names, sorted."""
    return sorted(_BY_NAME)


def get(name: str):
    """The scheme registered as ``name``; ValueError naming the choices otherwise."""
    try:
        return _BY_NAME[name]
    except KeyError:
        raise ValueError(f"unknown hydro scheme {name!r}; choose one of {names()}") from None


def register(scheme: ModuleType | Any):
    """Add ``scheme`` (checked against the contract) under ``scheme.NAME`` and return it.

    Registering the same object again is a no-op; another scheme under a taken name is an error."""
    check_contract(scheme)
    name = scheme.NAME
    if name in _BY_NAME and _BY_NAME[name] is not scheme:
        raise ValueError(f"hydro scheme name {name!r} is taken by {_BY_NAME[name]!r}")
    _BY_NAME[name] = scheme
    _BY_KEY[key(scheme)] = scheme
    return scheme


def unregister(name: str) -> None:
    """Remove the scheme registered as ``name`` (test-only schemes clean up with this)."""
    scheme = get(name)
    del _BY_NAME[name]
    _BY_KEY.pop(key(scheme), None)


def check_contract(scheme) -> None:
    """Raise TypeError naming the first missing or malformed part of the contract."""
    label = getattr(scheme, "__name__", repr(scheme))
    for attr in DECLARATIONS + FUNCTIONS:
        if not hasattr(scheme, attr):
            raise TypeError(f"hydro scheme {label}: missing {attr!r} (see disph.hydro.schemes)")
    for attr in FUNCTIONS:
        if not isinstance(getattr(scheme, attr), CPUDispatcher):
            raise TypeError(f"hydro scheme {label}: {attr} must be a numba @njit function")
    if not (isinstance(scheme.NAME, str) and scheme.NAME.isidentifier()):
        raise TypeError(f"hydro scheme {label}: NAME must be an identifier string, got {scheme.NAME!r}")
    if not (isinstance(scheme.Params, type) and issubclass(scheme.Params, tuple) and hasattr(scheme.Params, "_fields")):
        raise TypeError(f"hydro scheme {label}: Params must be a NamedTuple class")
    for attr in ("ACCUMULATORS", "STATE"):
        value = getattr(scheme, attr)
        if not (isinstance(value, tuple) and all(isinstance(v, str) for v in value)):
            raise TypeError(f"hydro scheme {label}: {attr} must be a tuple of names, got {value!r}")
    if not scheme.STATE:
        raise TypeError(f"hydro scheme {label}: STATE needs at least one slot")


def key(scheme) -> str:
    """Closure constant that specialises the engine's loops: name + hash of the function sources."""
    cached = getattr(scheme, "_disph_scheme_key", None)
    if cached is not None:
        return cached
    digest = hashlib.sha1()
    for attr in FUNCTIONS:
        digest.update(inspect.getsource(getattr(scheme, attr).py_func).encode())
    value = f"{scheme.NAME}-{digest.hexdigest()[:16]}"
    try:
        scheme._disph_scheme_key = value
    except (AttributeError, TypeError):
        pass
    return value


def parameters(scheme, given: dict | None = None) -> tuple:
    """The scheme's parameters as the kernels see them: ``Params(**given)`` as a tuple of floats.

    Unknown names or non-finite values are errors naming the scheme and the parameter."""
    given = dict(given or {})
    unknown = sorted(set(given) - set(scheme.Params._fields))
    if unknown:
        raise ValueError(f"hydro scheme {scheme.NAME!r} has no parameter(s) {unknown}; "
                         f"it takes {list(scheme.Params._fields)}")
    values = scheme.Params(**given)
    out = []
    for name, value in zip(scheme.Params._fields, values):
        value = float(value)
        if not np.isfinite(value):
            raise ValueError(f"hydro scheme {scheme.NAME!r}: parameter {name} must be finite, got {value!r}")
        out.append(value)
    return tuple(out)


def thermodynamics(name: str, density_scheme, u, gamma: float, given: dict | None = None) -> dict:
    """Pressure, sound speed and entropy function A (P = A rho^gamma) of particles from the
    scheme's getters, as arrays; units those of ``density_scheme`` and ``u``."""
    scheme = get(name)
    params = parameters(scheme, given)
    rho = np.ascontiguousarray(density_scheme, dtype=np.float64)
    u = np.ascontiguousarray(u, dtype=np.float64)
    gamma = float(gamma)
    return {"pressure": scheme.pressure(rho, u, gamma, params),
            "soundspeed": scheme.soundspeed(rho, u, gamma, params),
            "entropy": scheme.entropy(rho, u, gamma, params)}


# --- compile-time dispatchers: the engine calls these with its closure key --------------------

def _scheme_of(scheme_key):
    if not isinstance(scheme_key, types.StringLiteral):
        return None
    return _BY_KEY[scheme_key.literal_value]


def density_init(scheme_key):
    """Dispatcher: the scheme's ``density_init``."""


def density_pair(scheme_key, acc, mass_j, u_j, w, dwh, params):
    """Dispatcher: the scheme's ``density_pair``."""


def density_finish(scheme_key, acc, local, gamma, params):
    """Dispatcher: the scheme's ``density_finish``."""


def force_pair(scheme_key, state_i, state_j, mass_i, mass_j, u_i, u_j, gamma, params):
    """Dispatcher: the scheme's ``force_pair``."""


def predict_state(scheme_key, state, density, u, density_ratio, energy_ratio, gamma, params):
    """Dispatcher: the scheme's ``predict_state``."""


def soundspeed(scheme_key, density_scheme, u, gamma, params):
    """Dispatcher: the scheme's ``soundspeed`` getter."""


@overload(density_init, prefer_literal=True)
def _density_init(scheme_key):
    scheme = _scheme_of(scheme_key)
    if scheme is None:
        return None
    fn = scheme.density_init

    def impl(scheme_key):
        return fn()
    return impl


@overload(density_pair, prefer_literal=True)
def _density_pair(scheme_key, acc, mass_j, u_j, w, dwh, params):
    scheme = _scheme_of(scheme_key)
    if scheme is None:
        return None
    fn = scheme.density_pair

    def impl(scheme_key, acc, mass_j, u_j, w, dwh, params):
        return fn(acc, mass_j, u_j, w, dwh, params)
    return impl


@overload(density_finish, prefer_literal=True)
def _density_finish(scheme_key, acc, local, gamma, params):
    scheme = _scheme_of(scheme_key)
    if scheme is None:
        return None
    fn = scheme.density_finish

    def impl(scheme_key, acc, local, gamma, params):
        return fn(acc, local, gamma, params)
    return impl


@overload(force_pair, prefer_literal=True)
def _force_pair(scheme_key, state_i, state_j, mass_i, mass_j, u_i, u_j, gamma, params):
    scheme = _scheme_of(scheme_key)
    if scheme is None:
        return None
    fn = scheme.force_pair

    def impl(scheme_key, state_i, state_j, mass_i, mass_j, u_i, u_j, gamma, params):
        return fn(state_i, state_j, mass_i, mass_j, u_i, u_j, gamma, params)
    return impl


@overload(predict_state, prefer_literal=True)
def _predict_state(scheme_key, state, density, u, density_ratio, energy_ratio, gamma, params):
    scheme = _scheme_of(scheme_key)
    if scheme is None:
        return None
    fn = scheme.predict_state

    def impl(scheme_key, state, density, u, density_ratio, energy_ratio, gamma, params):
        return fn(state, density, u, density_ratio, energy_ratio, gamma, params)
    return impl


@overload(soundspeed, prefer_literal=True)
def _soundspeed(scheme_key, density_scheme, u, gamma, params):
    scheme = _scheme_of(scheme_key)
    if scheme is None:
        return None
    fn = scheme.soundspeed

    def impl(scheme_key, density_scheme, u, gamma, params):
        return fn(density_scheme, u, gamma, params)
    return impl


register(ssph)
register(disph)

DEFAULT_SCHEME = disph.NAME
"""The scheme of a HydroConfig that names none."""
