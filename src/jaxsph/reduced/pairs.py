"""Pair terms of the reduced model: one pass over the particle pairs per step.

``pair_pass`` returns, from the in-plane centres r (N, 2) and moment directions u (N, 3),
the in-plane forces, the matrices of the dipole field (linear in the moment directions, so
the rotational sub-steps re-apply them as the moments turn) and the pair-stiffness planes of
the linearly implicit translation step. Rollers and spinners share it (a spinner's moment is
u = (cos phi, sin phi, 0)). All centres lie in one plane, at height ``radius`` for rollers.

Pair i, j, e = (r_j - r_i)/|r_j - r_i|, a = e . u_i, b = e . u_j, p = 24 (steric power):

    F_i   = -sum_j { 3 mu0 m^2/(4 pi r^4) [b u_i + a u_j + (u_i . u_j - 5 a b) e] + p U_H(r)/r e }
            - 2 kappa r_i                                   (magnetics.dipole_forces, steric_forces)
    B(r_j) = mu0 m/(4 pi r^3) (3 e e^T - 1) u_i             (field of moment i at j)
    k_ij  = k_tan (1 - e e^T) + k_rad e e^T,  k_tan = 12 mu0 m^2/(4 pi r^5),
            k_rad = p (p + 1) U_H(r)/r^2 + 2 k_tan           (pair stiffness bound) [N/m]

U_H is magnetics' steric pair energy. The dipole cutoff (if any) applies to the force and the
field, not to the stiffness.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsph import units
from jaxsph.colloids import magnetics as mag

STERIC_POWER = 24


class PairPass(NamedTuple):
    """Per-step pair quantities (see module docstring).

    force (N, 2) [N]: in-plane dipole + steric + confinement forces.
    t_xy (2N, 2N) [T]: in-plane field matrix, components in blocks: B_xy = t_xy [u_x; u_y]
      (x of all particles, then y).
    w_z (N, N) [T]: vertical field matrix, B_z = w_z u_z.
    k_xx, k_xy, k_yy (N, N) [N/m]: planes of the pair-stiffness tensors
      k_ij = [[k_xx, k_xy], [k_xy, k_yy]]_ij (zero on the diagonal).
    """

    force: jax.Array
    t_xy: jax.Array
    w_z: jax.Array
    k_xx: jax.Array
    k_xy: jax.Array
    k_yy: jax.Array


def pair_pass(r, u, params, cutoff=None, power=STERIC_POWER) -> PairPass:
    """Forces, dipole-field matrices and pair stiffness from r (N, 2) [m] and u (N, 3) unit.

    Written on separate (N, N) x and y planes with shared powers of 1/r (no (N, N, 2)
    intermediates): about twice as fast on CPU as the per-pair tensor form it replaced.
    """
    n = r.shape[0]
    x, y = r[:, 0], r[:, 1]
    dx = x[None, :] - x[:, None]  # (i, j): r_j - r_i
    dy = y[None, :] - y[:, None]
    eye = jnp.eye(n, dtype=bool)
    r2 = jnp.where(eye, 1.0, dx * dx + dy * dy)  # no 1/0 (and no NaN gradient) on the diagonal
    inv = jnp.where(eye, 0.0, 1.0 / jnp.sqrt(r2))  # zero for i = j: every pair term below vanishes there
    ex, ey = dx * inv, dy * inv
    inv2 = inv * inv
    km = units.MU0 / (4.0 * math.pi)
    w = km * params.moment * inv2 * inv  # field scale mu0 m/(4 pi r^3)
    wd = w if cutoff is None else jnp.where(r2 < cutoff * cutoff, w, 0.0)
    u_h = mag.steric_energy_scale(params.moment, params.radius) * (2.0 * params.radius * inv) ** power
    ux, uy, uz = u[:, 0], u[:, 1], u[:, 2]
    a = ex * ux[:, None] + ey * uy[:, None]
    b = ex * ux[None, :] + ey * uy[None, :]
    uiuj = ux[:, None] * ux[None, :] + uy[:, None] * uy[None, :] + uz[:, None] * uz[None, :]
    pref = 3.0 * params.moment * wd * inv  # 3 mu0 m^2/(4 pi r^4)
    radial = pref * (uiuj - 5.0 * a * b) + power * u_h * inv
    fx = -jnp.sum(pref * (b * ux[:, None] + a * ux[None, :]) + radial * ex, axis=1)
    fy = -jnp.sum(pref * (b * uy[:, None] + a * uy[None, :]) + radial * ey, axis=1)
    force = jnp.stack([fx, fy], axis=-1) + mag.confinement_forces(r, params.kappa)
    # field of moment i at j: w (3 e e^T - 1) u_i, symmetric in (i, j)
    t_xx, t_xy, t_yy = wd * (3.0 * ex * ex - 1.0), 3.0 * wd * ex * ey, wd * (3.0 * ey * ey - 1.0)
    t = jnp.concatenate([jnp.concatenate([t_xx, t_xy], axis=1), jnp.concatenate([t_xy, t_yy], axis=1)], axis=0)
    k_tan = 12.0 * km * params.moment**2 * inv2 * inv2 * inv
    k_d = power * (power + 1) * u_h * inv2 + k_tan  # k_rad - k_tan
    return PairPass(force=force, t_xy=t, w_z=-wd, k_xx=k_tan + k_d * ex * ex, k_xy=k_d * ex * ey,
                    k_yy=k_tan + k_d * ey * ey)


def apply_field(t_xy, w_z, u):
    """Dipole field (N, 3) [T] at the particles from moment directions u (N, 3) (``PairPass`` matrices)."""
    n = u.shape[0]
    b_xy = t_xy @ jnp.concatenate([u[:, 0], u[:, 1]])
    return jnp.stack([b_xy[:n], b_xy[n:], w_z @ u[:, 2]], axis=-1)


def apply_inplane_field(t_xy, ux, uy):
    """In-plane dipole field (N, 2) [T] from in-plane moment components ux, uy (N,)."""
    n = ux.shape[0]
    b_xy = t_xy @ jnp.concatenate([ux, uy])
    return jnp.stack([b_xy[:n], b_xy[n:]], axis=-1)


def roller_positions3(r, radius):
    """Centres (N, 3) [m] at height ``radius`` above the wall z = 0."""
    return jnp.concatenate([r, jnp.full(r.shape[:-1] + (1,), radius, r.dtype)], axis=-1)


def spinner_moments(phi):
    """Moment directions (N, 3) of spinners at in-plane angles phi (N,) [rad]."""
    return jnp.stack([jnp.cos(phi), jnp.sin(phi), jnp.zeros_like(phi)], axis=-1)


def roller_inplane_forces(r, u, params, static):
    """Dipole + steric + confinement forces on rollers, in-plane part (N, 2) [N]."""
    return pair_pass(r, u, params, static.dipole_cutoff).force


def spinner_forces(r, phi, params, static):
    """Dipole + steric + confinement forces (N, 2) [N] on spinners at angles phi (N,) [rad]."""
    return pair_pass(r, spinner_moments(phi), params, static.dipole_cutoff).force
