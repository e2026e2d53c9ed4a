"""One step of the reduced rollers (see docs/model_reduced.md for the equations).

Per step of length dt: one pair pass (forces, dipole-field matrices, stiffness; positions
frozen over the step), ``n_sub`` rotational sub-steps (exponential-Euler drag, explicit
magnetic torque with the dipole field re-applied at every sub-step, Rodrigues rotation of u),
the optional heading terms, then one linearly implicit translation solve.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxsph.colloids import magnetics as mag
from jaxsph.reduced import terms
from jaxsph.reduced.pairs import apply_field, pair_pass
from jaxsph.reduced.params import ReducedParams, ReducedStatic, RollerState
from jaxsph.reduced.solve import implicit_solve
from jaxsph.reduced.timestep import decay

_Z = terms.Z_AXIS


def rotate(u, phi):
    """Rotate vectors u (N, 3) by rotation vectors phi (N, 3) (Rodrigues), NaN-free at phi = 0."""
    th2 = jnp.sum(phi * phi, axis=-1, keepdims=True)
    small = th2 < 1e-12
    th2s = jnp.where(small, 1.0, th2)
    th = jnp.sqrt(th2s)
    sinc = jnp.where(small, 1.0 - th2 / 6.0, jnp.sin(th) / th)
    cosc = jnp.where(small, 0.5 - th2 / 24.0, (1.0 - jnp.cos(th)) / th2s)
    cos = jnp.where(small, 1.0 - 0.5 * th2, jnp.cos(th))
    pu = jnp.sum(phi * u, axis=-1, keepdims=True)
    out = u * cos + sinc * jnp.cross(phi, u) + cosc * pu * phi
    return out / jnp.linalg.norm(out, axis=-1, keepdims=True)


def _rotational_scan(t_xy, w_z, u0, omega0, noise, t0, h, e, b0, f, moment, alpha_r, extra=None):
    """The ``n_sub`` rotational sub-steps: ((u, omega, theta), us).

    u, omega (N, 3): final directions and angular velocities [rad/s]; theta (N, 3) [rad] =
    sum of omega h over the sub-steps; us (n_sub, N, 3) the directions each sub-step's torque
    acted on. t_xy, w_z: ``PairPass`` field matrices; noise (n_sub, N, 3) rotation vectors;
    t0 [s] start of the step, h [s] sub-step, e the drag decay factor; ``extra``
    (n_sub, N, 3) [T] is added to each sub-step's dipole field (the derivative rule of
    ``rotational_substeps`` uses it).
    """
    def sub(carry, xs):
        u, omega, theta_acc, j = carry
        x, db = xs
        b_dip = apply_field(t_xy, w_z, u)
        if db is not None:
            b_dip = b_dip + db
        b = b_dip + mag.ac_field(t0 + (j + 0.5) * h, b0, f, _Z)
        torque = moment * jnp.cross(u, b)
        omega = e * omega + (1.0 - e) * torque / alpha_r
        u_new = rotate(u, omega * h + x)
        return (u_new, omega, theta_acc + omega * h, j + 1), u

    init = (u0, omega0, jnp.zeros_like(omega0), jnp.zeros((), t0.dtype))
    (u, omega, theta, _), us = jax.lax.scan(sub, init, (noise, extra))
    return (u, omega, theta), us


@jax.custom_jvp
def rotational_substeps(t_xy, w_z, u0, omega0, noise, t0, h, e, b0, f, moment, alpha_r):
    """``_rotational_scan``'s (u, omega, theta), with a derivative rule that keeps the field
    matrices out of the sub-step loop's derivative.

    Differentiated as a plain scan, reverse mode accumulates the cotangent of the loop-constant
    (2N x 2N) and (N x N) matrices inside the loop, one outer product per sub-step. Here the
    field's derivative with respect to the matrices, dB_s = dT u_s, is formed for all sub-steps
    at once from the primal directions u_s and enters the tangent loop as an added field, so
    its transpose is again one matrix product. Same derivative (tests/reduced/test_reduced_pass.py).
    """
    return _rotational_scan(t_xy, w_z, u0, omega0, noise, t0, h, e, b0, f, moment, alpha_r)[0]


@rotational_substeps.defjvp
def _rotational_substeps_jvp(primals, tangents):
    t_xy, w_z, *rest = primals
    dt_xy, dw_z, *drest = tangents
    _, us = _rotational_scan(t_xy, w_z, *rest)
    n = us.shape[-2]
    db_xy = jnp.concatenate([us[..., 0], us[..., 1]], axis=-1) @ dt_xy.T  # (n_sub, 2N): rows (dT u_s)^T
    db = jnp.stack([db_xy[:, :n], db_xy[:, n:], us[..., 2] @ dw_z.T], axis=-1)
    inner = lambda extra, *a: _rotational_scan(t_xy, w_z, *a, extra=extra)[0]
    return jax.jvp(inner, (jnp.zeros_like(db), *rest), (db, *drest))


def roller_step(state: RollerState, params: ReducedParams, static: ReducedStatic) -> RollerState:
    """Advance rollers by one step dt = static.step_size(params.f); returns the new state.

    Translation, linearly implicit for dr/dt = roll/dt + F(r)/alpha_t with roll the rolling
    displacement alpha_s a theta x z accumulated over the sub-steps:
    (alpha_t + dt (L + 2 kappa)) dr = alpha_t roll + dt F(r), L the pair-stiffness Laplacian.
    """
    dt = static.step_size(params.f)
    h = dt / static.n_sub
    key, k_noise = jax.random.split(state.key)
    pp = pair_pass(state.r, state.u, params, static.dipole_cutoff)
    e = decay(params, h, static.overdamped)
    align = terms.find(params.terms, terms.HeadingAlignment)
    heading_noise = terms.find(params.terms, terms.HeadingNoise)
    n = state.u.shape[0]
    if static.rotational_noise and heading_noise is not None:
        k_noise, k_heading = jax.random.split(k_noise)
    else:
        k_heading = k_noise
    kicks = []  # rotation vectors (n_sub, N, 3) of the rotational noise
    if static.rotational_noise:  # isotropic: about all three axes, D_r = params.noise
        kicks.append(jnp.sqrt(2.0 * params.noise * h) * jax.random.normal(
            k_noise, (static.n_sub,) + state.u.shape, state.u.dtype))
    if heading_noise is not None:
        kicks.append(heading_noise.kicks(k_heading, h, static.n_sub, n, state.u.dtype))
    noise = sum(kicks[1:], kicks[0]) if kicks else jnp.zeros((static.n_sub,) + state.u.shape, state.u.dtype)
    u, omega, theta = rotational_substeps(pp.t_xy, pp.w_z, state.u, state.omega, noise, state.t, h, e,
                                          params.b0, params.f, params.moment, params.alpha_r)
    roll = params.alpha_s * params.radius * jnp.cross(theta, _Z)[:, :2]
    vbar = state.vbar
    if align is not None:  # turn the rocking planes for the next step
        u, omega, vbar = align.update(u, omega, vbar, state.r, roll, dt, params)
    r = state.r + implicit_solve((pp.k_xx, pp.k_xy, pp.k_yy), params, dt, params.alpha_t * roll + dt * pp.force)
    return RollerState(r=r, u=u, omega=omega, t=state.t + dt, key=key, vbar=vbar)
