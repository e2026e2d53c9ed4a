"""Stokes flow of point forces and torques above a no-slip wall: the fluid field of the reduced rollers.

The reduced model (:mod:`jaxsph.reduced`) has no fluid, so its vortex has no fluid velocity field
to draw (paper Figs. 6, 9b, 9c). This module gives an approximate one: every roller is replaced by
point singularities at its centre, a force F and a torque L that it exerts on the fluid, and the
flow is their Stokes flow above the no-slip plane z = 0 with Blake's image system (Blake 1971;
torques as the antisymmetric source derivative of the force solution, Blake & Chwang 1974).

Green's function (velocity at x per unit force at y, times 8 pi mu), y at height h = y_z > 0,
r = x - y, R = x - y* with the image point y* = (y_x, y_y, -h), M = diag(1, 1, -1):

    G_ij = (d_ij / r + r_i r_j / r^3) - (d_ij / R + R_i R_j / R^3) + 2 h D_ik M_kj,
    D_ik = h (d_ik / R^3 - 3 R_i R_k / R^5) + d_i3 R_k / R^3 - (d_ik R_3 + R_i d_k3) / R^3
           + 3 R_i R_3 R_k / R^5.

G vanishes on the wall and tends to the free Oseen tensor far above it. A point torque L gives
u_i = -1/2 eps_jkm L_m dG_ij/dy_k / (8 pi mu) (here by autodiff of the closed form), which far from
the wall is the free rotlet L x r / (8 pi mu r^3).

``roller_flow`` applies it to rollers with in-plane velocities v (their period means): each pushes
the fluid with the bulk Stokes drag F = 6 pi mu a v and turns it with the bulk Stokes torque
L = 8 pi mu a^3 Omega of its mean rolling rate Omega = z x v / (alpha_s a) (the reduced model's
rolling kinematics v = alpha_s a Omega x z, inverted). Both prefactors carry mu, which cancels in
u. Inside a roller it returns NaN. What this leaves out: the spheres' finite size (near a centre, within a few radii, the point
field is not the flow around a sphere), the wall's corrections to the drags, the spin about the
wall normal, and the fluid's inertia. It is a far-field picture of the flow the rollers drive,
not the SPH solution; a full-model 220-roller vortex (``scenes.roller_cases.roller_ensemble``)
would give that. Units: SI (positions in m, velocities in m/s).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

_M = jnp.array([1.0, 1.0, -1.0])  # reflection in the wall z = 0
# Levi-Civita symbol eps_ijk
_EPS = jnp.array([[[(i - j) * (j - k) * (k - i) / 2.0 for k in range(3)] for j in range(3)] for i in range(3)])


def blake_tensor(x, y):
    """8 pi mu G (3, 3): velocity at x (3,) per unit point force at y (3,), y_z > 0, no slip at z = 0 [1/m]."""
    eye = jnp.eye(3, dtype=x.dtype)
    e3 = eye[2]
    h = y[2]
    r = x - y
    big = x - y * _M.astype(x.dtype)
    rn, bn = jnp.linalg.norm(r), jnp.linalg.norm(big)
    oseen = eye / rn + jnp.outer(r, r) / rn**3
    image = eye / bn + jnp.outer(big, big) / bn**3
    b3 = big[2]
    d = (h * (eye / bn**3 - 3.0 * jnp.outer(big, big) / bn**5) + jnp.outer(e3, big) / bn**3
         - (eye * b3 + jnp.outer(big, e3)) / bn**3 + 3.0 * b3 * jnp.outer(big, big) / bn**5)
    return oseen - image + 2.0 * h * d * _M.astype(x.dtype)[None, :]


def point_flow(x, y, force_over_8pimu, torque_over_8pimu):
    """Velocity (3,) at x (3,) of a point force F and torque L at y (3,) above the wall, each given
    divided by 8 pi mu ([m^2/s] and [m^3/s])."""
    dg = jax.jacfwd(blake_tensor, argnums=1)(x, y)  # dG_ij / dy_k, (3, 3, 3)
    a = -0.5 * jnp.einsum("jkm,m->jk", _EPS.astype(x.dtype), torque_over_8pimu)
    return blake_tensor(x, y) @ force_over_8pimu + jnp.einsum("jk,ijk->i", a, dg)


def roller_flow(points, r, v, radius, alpha_s, height=None):
    """Fluid velocity (M, 3) [m/s] at points (M, 3) [m] of rollers at in-plane positions r (N, 2) [m]
    moving with in-plane velocities v (N, 2) [m/s], centres at ``height`` (default: the radius) above
    the wall z = 0; NaN at points inside a roller (closer than a radius to its centre). See the module
    docstring for the model and what it leaves out.

    Evaluated with lengths in radii (float32 keeps 1 / d^7 of the torque's gradient in range there):
    with x' = x / a, G = G' / a and dG/dy = dG'/dy' / a^2, so the force 6 pi mu a v gives 0.75 G' v and
    the torque 8 pi mu a^3 Omega the rotlet of a Omega = z x v / alpha_s in those units.
    """
    dtype = points.dtype
    h = (radius if height is None else height) / radius
    n = r.shape[0]
    centres = jnp.concatenate([r / radius, jnp.full((n, 1), h, dtype)], axis=1)
    v3 = jnp.concatenate([v, jnp.zeros((n, 1), dtype)], axis=1)
    force = 0.75 * v3
    torque = jnp.cross(jnp.array([0.0, 0.0, 1.0], dtype), v3) / alpha_s
    one_source = jax.vmap(point_flow, in_axes=(None, 0, 0, 0))

    def at_point(x):
        inside = jnp.any(jnp.sum((centres - x) ** 2, axis=1) < 1.0)
        return jnp.where(inside, jnp.nan, jnp.sum(one_source(x, centres, force, torque), axis=0))

    return jax.lax.map(at_point, points / radius, batch_size=256)


def azimuthal_component(points, u, centre):
    """In-plane azimuthal velocity (M,) of u (M, 3) at points (M, 3) about the vertical axis through
    centre (2,), positive anticlockwise seen from above, and the in-plane radius (M,)."""
    d = points[:, :2] - centre
    rho = jnp.linalg.norm(d, axis=1)
    e_theta = jnp.stack([-d[:, 1], d[:, 0]], axis=1) / jnp.where(rho > 0, rho, 1.0)[:, None]
    return jnp.sum(u[:, :2] * e_theta, axis=1), rho
