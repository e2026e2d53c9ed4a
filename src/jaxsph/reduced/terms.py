"""Optional roller terms: heading alignment and the heading (wall-normal) rotational noise.

Both act on the rolling direction only: they turn a roller's moment (and angular velocity)
about the wall normal z, so the rocking plane turns while the rocking is untouched.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsph.colloids import magnetics as mag

HEADING_RANGE = 20.0  # radii: centre distance beyond which rollers do not align their headings
Z_AXIS = jnp.array([0.0, 0.0, 1.0])


def turn_about_z(v, angle):
    """Vectors v (N, 3) turned about the wall normal z by angle (N,) [rad]."""
    c, s = jnp.cos(angle), jnp.sin(angle)
    return jnp.stack([c * v[:, 0] - s * v[:, 1], s * v[:, 0] + c * v[:, 1], v[:, 2]], axis=-1)


def roller_heading_rate(r, vbar, params):
    """Turning rate of each roller's rolling direction about z (N,) [rad/s].

        dpsi_i/dt = (c_a/a) sum_j w(r_ij) (e_i x vbar_j) . z + c_s/(alpha_t a) (e_i x F_c,i) . z

    r (N, 2) [m]; vbar (N, 2) [m/s] the period-averaged rolling velocity
    (``RollerState.vbar``), e_i = vbar_i/|vbar_i|; c_a = params.align,
    c_s = params.selfalign; w = (2a/r_ij)^3 within HEADING_RANGE radii (the 1/r^3 decay of a
    roller's wall-bounded far flow), 0 beyond; F_c = -2 kappa r the confinement force.
    A phenomenological, calibrated term (polar alignment in the spirit of Bricard et al. 2013,
    plus a turn toward the trap force); see docs/model_reduced.md.
    """
    a = params.radius
    _, dist, inv, mask = mag.pair_vectors(r)
    near = mask & (dist < HEADING_RANGE * a)
    w = jnp.where(near, (2.0 * a * inv) ** 3, 0.0)
    speed = jnp.sqrt(jnp.sum(vbar * vbar, axis=-1) + 1e-18)  # floor 1 nm/s: finite derivative at rest
    e = vbar / speed[:, None]  # (0, 0) while vbar = 0: no turn
    toward_j = e[:, 0:1] * vbar[None, :, 1] - e[:, 1:2] * vbar[None, :, 0]  # (e_i x vbar_j) . z
    f_c = mag.confinement_forces(r, params.kappa)
    toward_trap = e[:, 0] * f_c[:, 1] - e[:, 1] * f_c[:, 0]
    return (params.align * jnp.sum(w * toward_j, axis=1) + params.selfalign * toward_trap / params.alpha_t) / a


def heading_alignment_update(u, omega, vbar, r, roll, dt, params):
    """One step of the heading alignment: (u, omega, vbar) after the turn.

    vbar relaxes toward the step's rolling velocity roll/dt (roll (N, 2) [m]) with time
    constant 1/f; then u and omega (N, 3) turn about z by dt * roller_heading_rate.
    """
    vbar = vbar + (roll / dt - vbar) * (1.0 - jnp.exp(-dt * params.f))
    turn = dt * roller_heading_rate(r, vbar, params)
    return turn_about_z(u, turn), turn_about_z(omega, turn), vbar


def rotational_noise(key, params, h, n_sub, shape, dtype, heading):
    """Rotation vectors of the rotational noise, (n_sub, N, 3), variance 2 D_r h per component.

    heading=False: isotropic (all three axes); True: about the wall normal z only (the
    rolling direction diffuses with D_r = params.noise).
    """
    if heading:
        kick = jnp.sqrt(2.0 * params.noise * h) * jax.random.normal(key, (n_sub, shape[0], 1), dtype)
        return kick * Z_AXIS
    return jnp.sqrt(2.0 * params.noise * h) * jax.random.normal(key, (n_sub,) + shape, dtype)
