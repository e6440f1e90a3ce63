"""Slow O(N^2) NumPy reference of the SPH density and force equations (theory.md §2–5),
written independently of the engine's loops for comparison."""

import numpy as np

from disph.kernels import kernel_derivative, kernel_dh, kernel_value


def reference_hydro(x, v, m, u, h, alpha, scheme, dim, gamma, box=None, beta=3.0, balsara=True,
                    conductivity=False, alpha_cond_max=1.0, cond_prefactor=4.0):
    n = len(m)
    dx = x[:, None, :dim] - x[None, :, :dim]
    if box is not None:
        L = np.asarray(box)[:dim]
        dx -= L * np.round(dx / L)
    r = np.sqrt((dx**2).sum(-1))
    W_i = kernel_value(r, h[:, None], dim)  # W(r_ij, H_i)
    rho = (m[None, :] * W_i).sum(1)
    nden = W_i.sum(1)
    dWdh = kernel_dh(r, h[:, None], dim)
    drho = (m[None, :] * dWdh).sum(1)
    dn = dWdh.sum(1)
    q = (m[None, :] * u[None, :] * W_i).sum(1)
    dq = (m[None, :] * u[None, :] * dWdh).sum(1)
    with np.errstate(invalid="ignore", divide="ignore"):
        rhat = np.where(r[..., None] > 0, dx / r[..., None], 0.0)
    gradWi = rhat * kernel_derivative(r, h[:, None], dim)[..., None]  # grad_i W(r_ij, H_i)
    gradWj = rhat * kernel_derivative(r, h[None, :], dim)[..., None]  # grad_i W(r_ij, H_j)
    vij = v[:, None, :dim] - v[None, :, :dim]
    divv = -(m[None, :] * (vij * gradWi).sum(-1)).sum(1) / rho
    if dim == 3:
        curl = np.linalg.norm((m[None, :, None] * np.cross(vij, gradWi)).sum(1), axis=1) / rho
    elif dim == 2:
        cz = vij[..., 0] * gradWi[..., 1] - vij[..., 1] * gradWi[..., 0]
        curl = np.abs((m[None, :] * cz).sum(1)) / rho
    else:
        curl = np.zeros(n)
    gradu = np.linalg.norm((m[None, :, None] * (u[None, :] - u[:, None])[..., None] * gradWi).sum(1), axis=1) / rho
    c = np.sqrt(gamma * (gamma - 1) * u)
    if balsara and dim > 1:
        F = np.abs(divv) / (np.abs(divv) + curl + 1e-4 * c / h)
    else:
        F = np.ones(n)
    if scheme == "ssph":
        P = (gamma - 1) * rho * u
        f = 1.0 / (1.0 + h / (dim * rho) * drho)
        A = np.broadcast_to((f * P / rho**2)[:, None], (n, n))
        B = np.broadcast_to((f * P / rho**2)[None, :], (n, n))
    else:
        P = (gamma - 1) * q
        s = h / (dim * nden)
        Fi = s * dq / (1 + s * dn)
        fij = 1 - Fi[:, None] / (m[None, :] * u[None, :])
        fji = 1 - Fi[None, :] / (m[:, None] * u[:, None])
        common = (gamma - 1) * u[:, None] * u[None, :]
        A = common * fij / q[:, None]
        B = common * fji / q[None, :]
    vdotr = (vij * dx).sum(-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        w = np.where(r > 0, vdotr / r, 0.0)
    vsig = c[:, None] + c[None, :] - beta * w
    Pi = np.where(w < 0, -0.5 * (alpha[:, None] + alpha[None, :]) / 2 * vsig * w / ((rho[:, None] + rho[None, :]) / 2)
                  * (F[:, None] + F[None, :]) / 2, 0.0)
    gbar = 0.5 * (gradWi + gradWj)
    acc = -(m[None, :, None] * (A[..., None] * gradWi + B[..., None] * gradWj + Pi[..., None] * gbar)).sum(1)
    dudt = (m[None, :] * A * (vij * gradWi).sum(-1)).sum(1) + 0.5 * (m[None, :] * Pi * (vij * gbar).sum(-1)).sum(1)
    if conductivity:
        aac = np.clip(h * gradu / (3 * np.abs(u)), 1e-5, alpha_cond_max)
        rbar = (rho[:, None] + rho[None, :]) / 2
        vu = np.sqrt(np.abs(P[:, None] - P[None, :]) / rbar)
        coef = cond_prefactor * aac[:, None] * aac[None, :] / (aac[:, None] + aac[None, :]) * vu / rbar
        dudt += (m[None, :] * coef * (u[:, None] - u[None, :]) * (rhat * gbar).sum(-1)).sum(1)
    alpha_cond = np.clip(h * gradu / (3 * np.abs(u)), 1e-5, alpha_cond_max)
    return dict(density=rho, pressure=P, div_v=divv, curl_v=curl, acc=acc, du_dt=dudt, alpha_cond=alpha_cond)
