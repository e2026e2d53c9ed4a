"""One step of the reduced 2D spinners (see docs/model_reduced.md for the equations).

    M d^2 r_i/dt^2   = F_i - alpha_t (dr_i/dt - V(r_i, t)) - squeeze-film pair drag
    I d^2 phi_i/dt^2 = (m_i x B)_z - alpha_r dphi_i/dt + rotational noise

The rotation is sub-cycled like the rollers' (dipole field re-applied at every sub-step); the
translation takes a linearly implicit trapezoidal step (contacts are underdamped, and an
implicit Euler step made collisions numerically inelastic).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

from jaxsph.colloids import magnetics as mag
from jaxsph.reduced.pairs import apply_inplane_field, pair_pass, spinner_moments
from jaxsph.reduced.params import ReducedParams, ReducedStatic, SpinnerState
from jaxsph.reduced.solve import implicit_solve
from jaxsph.reduced.timestep import decay

LUBRICATION_GAP_FLOOR = 0.01  # smooth floor of the gap the squeeze-film drag sees, in radii
LUBRICATION_CUTOFF = 1.0  # gap [radii] beyond which the squeeze-film drag is zero


def spinner_lubrication(r, params):
    """Normal squeeze-film pair drag of spinners as planes (z_xx, z_xy, z_yy) (N, N) [N s/m].

    Two spheres of radius a whose surfaces are a gap h apart and approach along their line of
    centres n feel F_i = -F_j = zeta(h) (n . (v_j - v_i)) n, the leading-order lubrication
    force with the reduced radius a/2 (Jeffrey & Onishi 1984; Kim & Karrila ch. 9):

        zeta(h) = (3/2) pi mu a^2 (1/h_f - 1/h_c) for h < h_c, 0 beyond,
        h_f = h_min (1 + softplus((h - h_min)/h_min)),

    mu = params.lubrication, h_min = LUBRICATION_GAP_FLOOR a (a smooth floor that keeps the
    drag finite and differentiable where the soft steric repulsion lets surfaces overlap),
    h_c = LUBRICATION_CUTOFF a. The blocks zeta n n^T form a graph Laplacian acting on
    relative velocities only. The tangential (log) resistance is left out.
    """
    a = params.radius
    rv, dist, inv, mask = mag.pair_vectors(r)
    ex, ey = rv[..., 0] * inv, rv[..., 1] * inv
    h_c = LUBRICATION_CUTOFF * a
    h_min = LUBRICATION_GAP_FLOOR * a
    gap = h_min * (1.0 + jax.nn.softplus((dist - 2.0 * a - h_min) / h_min))
    near = mask & (dist - 2.0 * a < h_c)
    zeta = jnp.where(near, 1.5 * math.pi * params.lubrication * a * a * (1.0 / gap - 1.0 / h_c), 0.0)
    return zeta * ex * ex, zeta * ex * ey, zeta * ey * ey


def _laplacian_apply(k, v):
    """(L v)_i = sum_j k_ij (v_i - v_j) for planes k = (k_xx, k_xy, k_yy) (N, N), v (N, 2)."""
    k_xx, k_xy, k_yy = k
    vx, vy = v[:, 0], v[:, 1]
    lx = jnp.sum(k_xx * (vx[:, None] - vx[None, :]) + k_xy * (vy[:, None] - vy[None, :]), axis=1)
    ly = jnp.sum(k_xy * (vx[:, None] - vx[None, :]) + k_yy * (vy[:, None] - vy[None, :]), axis=1)
    return jnp.stack([lx, ly], axis=-1)


def spinner_step(state: SpinnerState, params: ReducedParams, static: ReducedStatic) -> SpinnerState:
    """Advance 2D spinners by one step dt = static.step_size(params.f); returns the new state.

    Translation with inertia, for dv = v - v_old, D = alpha_t + Z (Z the squeeze-film
    Laplacian, L the pair-stiffness Laplacian, both at the start of the step):
        (M/dt + D/2 + dt/4 (L + 2 kappa)) dv = F + alpha_t V - D v_old - dt/2 (L + 2 kappa) v_old,
    r += dt (v_old + v)/2 (trapezoidal: a linear contact spring keeps its energy at any dt).
    Overdamped: (alpha_t + Z + dt (L + 2 kappa)) v = F + alpha_t V, r += v dt.
    """
    dt = static.step_size(params.f)
    h = dt / static.n_sub
    key, k_noise = jax.random.split(state.key)
    pp = pair_pass(state.r, spinner_moments(state.phi), params, static.dipole_cutoff)
    field_of = lambda phi: apply_inplane_field(pp.t_xy, jnp.cos(phi), jnp.sin(phi))
    e = decay(params, h, static.overdamped)
    if static.rotational_noise:
        noise = jnp.sqrt(2.0 * params.noise * h) * jax.random.normal(
            k_noise, (static.n_sub,) + state.phi.shape, state.phi.dtype)
    else:
        noise = jnp.zeros((static.n_sub,) + state.phi.shape, state.phi.dtype)
    axis = jnp.array([1.0, 0.0])

    def sub(carry, xs):
        phi, omega, j = carry
        b = field_of(phi) + mag.ac_field(state.t + (j + 0.5) * h, params.b0, params.f, axis)
        torque = params.moment * (jnp.cos(phi) * b[:, 1] - jnp.sin(phi) * b[:, 0])
        omega = e * omega + (1.0 - e) * torque / params.alpha_r
        return (phi + omega * h + xs, omega, j + 1), None

    (phi, omega, _), _ = jax.lax.scan(sub, (state.phi, state.omega, jnp.zeros((), state.t.dtype)), noise)
    v_fluid = jnp.zeros_like(state.v) if static.flow is None else static.flow(state.r, state.t)
    k = (pp.k_xx, pp.k_xy, pp.k_yy)
    lub = spinner_lubrication(state.r, params)
    if static.overdamped:
        rhs = params.alpha_t * v_fluid + pp.force
        kb = tuple(ki + zi / dt for ki, zi in zip(k, lub))
        v = implicit_solve(kb, params, dt, rhs, drag=params.alpha_t)
        r = state.r + v * dt
    else:
        kb = tuple(ki + (2.0 / dt) * zi for ki, zi in zip(k, lub))
        lap_v = _laplacian_apply(kb, state.v) + 2.0 * params.kappa * state.v
        rhs = pp.force + params.alpha_t * (v_fluid - state.v) - 0.5 * dt * lap_v
        dv = implicit_solve(kb, params, 0.25 * dt, rhs, drag=params.mass / dt + 0.5 * params.alpha_t)
        v = state.v + dv
        r = state.r + 0.5 * dt * (state.v + v)
    return SpinnerState(r=r, v=v, phi=phi, omega=omega, t=state.t + dt, key=key)
