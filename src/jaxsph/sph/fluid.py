"""Weakly compressible SPH (WCSPH) fluid terms.

Equations (paper eqs. 1-3), for fluid particle i with neighbours j:

* Tait equation of state (eq. 1):  p = B [(rho / rho0)^gamma - 1] + p_background,
  B = rho0 c0^2 / gamma.
* Continuity (eq. 2):  d rho_i / dt = rho_i sum_j V_j (v_i - v_j) . grad_i W_ij,
  V_j = m_j / rho_j; optionally + delta-SPH density diffusion (Molteni & Colagrossi 2009)
  delta h c0 sum_j V_j 2 (rho_j - rho_i) (r_ji . grad_i W_ij) / (r_ij^2 + eta^2).
* Momentum (eq. 3), symmetric pressure gradient and Morris et al. (1997) laminar viscosity:
  dv_i/dt = - sum_j m_j (p_i / rho_i^2 + p_j / rho_j^2) grad_i W_ij
            + sum_j m_j (mu_i + mu_j) / (rho_i rho_j) (r_ij . grad_i W_ij) / (r_ij^2 + eta^2) v_ij
            + g,
  with mu = rho0 nu (constant dynamic viscosity), eta^2 = 0.01 h^2, v_ij = v_i - v_j.

* Optional volume conservation (``Static.conserve_volume``, for a fluid that fills a closed box):
  all densities are rescaled by one factor each step so that sum_i m_i / rho_i stays fixed
  (``conserve_volume``). The continuity equation alone lets it drift wherever the particle
  concentration is not uniform (next to bodies and walls), and the mean pressure with it.

Both pair terms are antisymmetric in (i, j), so fluid-fluid interactions conserve linear
momentum exactly (up to round-off). Wall particles enter as neighbours j with the pressure,
density and ghost velocity given by ``boundaries.wall_extrapolation``.

The pair pass works on jax-md's Dense neighbour format: an (n_rows, K) index array padded
with N; padded slots are masked.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxsph.sph.kernels import Kernel, grad_w
from jaxsph.sph.state import Params, Static

ETA2_FACTOR = 0.01  # eta^2 = 0.01 h^2 regularises 1/r^2 in the viscous and diffusion terms


def tait_pressure(rho, params: Params):
    """Pressure [Pa] from density [kg/m^3] (paper eq. 1)."""
    b = params.rho0 * params.c0**2 / params.gamma
    return b * ((rho / params.rho0) ** params.gamma - 1.0) + params.p_background


def tait_density(p, params: Params):
    """Inverse of ``tait_pressure``; pressures below -B are clipped (tension limit)."""
    b = params.rho0 * params.c0**2 / params.gamma
    x = jnp.maximum(1.0 + (p - params.p_background) / b, 1e-3)
    return params.rho0 * x ** (1.0 / params.gamma)


def minimum_image(dr, box):
    """Wrap displacements into the periodic box (all directions; see neighbors.py)."""
    return dr - box * jnp.round(dr / box)


def gather(x, idx):
    """x[idx] with out-of-range (padding) indices giving zeros."""
    return jnp.take(x, idx, axis=0, mode="fill", fill_value=0)


class PairGeometry(NamedTuple):
    mask: jnp.ndarray  # (n, K) True for a real neighbour inside the kernel support
    dr: jnp.ndarray  # (n, K, dim) r_i - r_j (minimum image)
    r2: jnp.ndarray  # (n, K) |dr|^2
    j: jnp.ndarray  # (n, K) neighbour indices (padding = N)
    gw: jnp.ndarray  # (n, K, dim) grad_i W_ij, zero outside the mask


def pair_geometry(r_rows, r_all, idx, box, cutoff, kernel: Kernel, h, dim) -> PairGeometry:
    """Displacements, masks and kernel gradients of the rows' neighbour pairs (computed once a step)."""
    n_all = r_all.shape[0]
    dr = minimum_image(r_rows[:, None, :] - gather(r_all, idx), box)
    r2 = jnp.sum(dr * dr, axis=-1)
    mask = (idx < n_all) & (r2 < cutoff**2) & (r2 > 0.0)
    gw = grad_w(kernel, dr, h, dim) * mask[..., None]
    return PairGeometry(mask, dr, r2, idx, gw)


def restrict(geo: PairGeometry, keep) -> PairGeometry:
    """The same pairs with only those where ``keep`` (n, K) is true (e.g. fluid neighbours)."""
    keep = geo.mask & keep
    return geo._replace(mask=keep, gw=geo.gw * keep[..., None])


def continuity_rate(rows: slice, v, rho, mass, geo: PairGeometry, params: Params, static: Static):
    """d rho_i / dt for the particles in ``rows`` (paper eq. 2, + optional delta-SPH diffusion).

    v: velocities seen by the continuity equation (walls: their prescribed velocity).
    """
    j, m = geo.j, geo.mask
    rho_i = rho[rows]
    rho_j = jnp.where(m, gather(rho, j), 1.0)
    vol_j = gather(mass, j) / rho_j
    v_ij = v[rows][:, None, :] - gather(v, j)
    drho = rho_i * jnp.sum(vol_j * jnp.sum(v_ij * geo.gw, axis=-1), axis=1)
    if static.density_diffusion > 0.0:
        eta2 = ETA2_FACTOR * params.h**2
        rdotg = jnp.sum(geo.dr * geo.gw, axis=-1)
        fluid_j = m & (j < static.n_fluid)
        psi = 2.0 * (rho_j - rho_i[:, None]) * (-rdotg) / (geo.r2 + eta2)
        diff = jnp.sum(jnp.where(fluid_j, vol_j * psi, 0.0), axis=1)
        drho = drho + static.density_diffusion * params.h * params.c0 * diff
    return drho


def conserve_volume(rho_old, rho_new, mass):
    """``rho_new`` scaled by one factor so that the SPH volume sum_i m_i / rho_i of these particles
    equals its value at ``rho_old`` (``Static.conserve_volume``; for a fluid filling a closed container).

    The continuity equation does not conserve sum_i V_i: its rate is -2 sum_i V_i v_i . grad C_i
    (C_i = sum_j V_j W_ij, pairs with solids add their own terms), which vanishes in the continuum but
    not next to a body or wall, where the particle concentration is not uniform. A fluid that fills a
    fixed volume cannot change its mean density, so the part of d rho / dt that changes the total
    volume is spurious; this removes it each step by one relative change of all densities
    (~1e-6 a step on average in the roller scenes: a uniform pressure shift, the gradients scaled by ~1 + 7e-6).
    The factor is 1 + (sum m / rho_new - sum m / rho_old) / sum m / rho_old, the difference summed
    from the per-particle changes so that float32 keeps its small size (float64: the volume is held
    to round-off; float32: within 1e-6 over 1,000 steps of the spun-disk test).
    """
    d_vol = jnp.sum(mass * (rho_old - rho_new) / (rho_old * rho_new))
    # rho (d_vol / vol) is added, not rho multiplied by (1 + d_vol / vol): in float32 that factor would be
    # rounded to a multiple of 1.2e-7, the same way for every particle, and the volume would creep
    return rho_new + rho_new * (d_vol / jnp.sum(mass / rho_old))


def shifting_displacement(rows: slice, rho, mass, geo: PairGeometry, params: Params, static: Static):
    """Fickian particle shifting (Lind et al. 2012): dr_i = -beta h^2 grad C_i, with the
    particle concentration C_i = sum_j V_j W_ij, grad C_i = sum_j V_j grad_i W_ij.

    It keeps particles near a uniform distribution in strongly strained flows (the
    Taylor-Green saddle points), where plain SPH particles align into lines and the
    continuity estimate degrades. Velocities are not corrected (low-Re flows); total
    momentum is unchanged since only positions move. Not for free surfaces.
    """
    rho_j = jnp.where(geo.mask, gather(rho, geo.j), 1.0)
    vol_j = gather(mass, geo.j) / rho_j
    grad_c = jnp.sum(vol_j[..., None] * geo.gw, axis=1)
    return -static.shifting * params.h**2 * grad_c


def momentum_rate(rows: slice, v_visc, rho, p, mass, geo: PairGeometry, params: Params):
    """Pressure + viscous acceleration of the particles in ``rows`` (no body force).

    v_visc: velocities seen by the viscous term (walls: no-slip ghost velocity);
    rho, p: densities and pressures of all particles (walls: extrapolated values).
    """
    j, m = geo.j, geo.mask
    rho_i, p_i = rho[rows], p[rows]
    rho_j = jnp.where(m, gather(rho, j), 1.0)
    m_j, p_j = gather(mass, j), gather(p, j)
    pterm = m_j * ((p_i / rho_i**2)[:, None] + p_j / rho_j**2)
    acc = -jnp.sum(pterm[..., None] * geo.gw, axis=1)
    eta2 = ETA2_FACTOR * params.h**2
    mu = params.rho0 * params.nu
    rdotg = jnp.sum(geo.dr * geo.gw, axis=-1)
    visc = m_j * (2.0 * mu) / (rho_i[:, None] * rho_j) * rdotg / (geo.r2 + eta2)
    vv_ij = v_visc[rows][:, None, :] - gather(v_visc, j)
    return acc + jnp.sum(visc[..., None] * vv_ij, axis=1)
