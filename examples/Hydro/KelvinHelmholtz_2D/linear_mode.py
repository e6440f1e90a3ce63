"""Linear-theory reference for the McNally Kelvin-Helmholtz run: the mode amplitude M(t)
of the *initial value problem* (the seed v_y = A sin(kx) is not an eigenmode, so M first
dips while sound waves leave, then grows at the eigenvalue rate 2.83).

The compressible Euler equations linearised about rho_0(y), U(y), P_0 = const, for
perturbations proportional to exp(ikx):

    d rho'/dt = -ikU rho' - rho_0 (ik u' + dv'/dy) - v' d rho_0/dy
    d u'/dt   = -ikU u' - v' dU/dy - ik p' / rho_0
    d v'/dt   = -ikU v' - (dp'/dy) / rho_0
    d p'/dt   = -ikU p' - gamma P_0 (ik u' + dv'/dy)

solved on a periodic grid in y (fourth-order centred differences, classical RK4) from
v'(y, 0) = -iA (i.e. v_y = A sin kx), everything else zero.  With v_y = Re(v' e^{ikx}),
the McNally amplitude (theory.md §11.3) is M = |sum v' d| / sum d.
Run as a script to print M every 0.05 up to t = 2 (about 15 s).
"""

from __future__ import annotations

import numpy as np

from disph.exact.kelvin_helmholtz import McNallyParameters, mcnally_profile


def linear_mode_amplitude(times, perturbation: float = 0.01, params: McNallyParameters | None = None,
                          wavenumber: float = 4.0 * np.pi, cells: int = 1000, courant: float = 0.2) -> np.ndarray:
    """M(t) at the (increasing, >= 0) ``times`` for the linearised McNally problem.

    ``params``: the profile (default: McNally et al.); ``cells``: grid points in 0 <= y < 1 (1000 resolve
    L = 0.025 by 25 points; 2000 change M by < 0.05 %).
    """
    params = McNallyParameters() if params is None else params
    times = np.asarray(times, dtype=float)
    if np.any(np.diff(times) < 0) or times.min() < 0:
        raise ValueError("times must be non-negative and increasing")
    k = wavenumber
    gamma, p0 = params.gamma, params.pressure
    y = (np.arange(cells) + 0.5) / cells
    dy = 1.0 / cells
    rho0, shear, drho0, dshear = mcnally_profile(y, params)
    weight = np.where(y < 0.5, np.exp(-k * np.abs(y - 0.25)), np.exp(-k * np.abs(1.0 - y - 0.25)))

    def derivative(f):
        return (-np.roll(f, -2) + 8.0 * np.roll(f, -1) - 8.0 * np.roll(f, 1) + np.roll(f, 2)) / (12.0 * dy)

    def rhs(state):
        rho, u, v, p = state
        divergence = 1j * k * u + derivative(v)
        return np.array([
            -1j * k * shear * rho - rho0 * divergence - v * drho0,
            -1j * k * shear * u - v * dshear - 1j * k * p / rho0,
            -1j * k * shear * v - derivative(p) / rho0,
            -1j * k * shear * p - gamma * p0 * divergence,
        ])

    state = np.zeros((4, cells), dtype=complex)
    state[2] = -1j * perturbation
    fastest = np.sqrt(gamma * p0 / rho0.min()) + np.abs(shear).max()
    dt_max = courant * dy / fastest
    t = 0.0
    out = np.empty(times.size)
    for index, target in enumerate(times):
        while t < target - 1e-14:
            h = min(dt_max, target - t)
            k1 = rhs(state)
            k2 = rhs(state + 0.5 * h * k1)
            k3 = rhs(state + 0.5 * h * k2)
            k4 = rhs(state + h * k3)
            state = state + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            t += h
        out[index] = abs(np.sum(state[2] * weight)) / np.sum(weight)
    return out


if __name__ == "__main__":
    sample_times = np.arange(0.0, 2.0 + 1e-9, 0.05)
    for time, amplitude in zip(sample_times, linear_mode_amplitude(sample_times)):
        print(f"{time:5.2f} {amplitude:.6f}")
