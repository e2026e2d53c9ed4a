"""No-slip walls from wall particles: the generalized wall boundary condition of
Adami, Hu & Adams, J. Comput. Phys. 231 (2012) 7057.

Several layers of wall particles (at least the kernel support deep) sit behind each wall.
Before each force evaluation their state is extrapolated from the fluid around them
(Shepard-weighted sums over fluid neighbours f of wall particle w):

* pressure  p_w = [sum_f p_f W_wf + (g - a_w) . sum_f rho_f r_wf W_wf] / sum_f W_wf,
  with r_wf = r_w - r_f; the second term keeps hydrostatic equilibrium at the wall;
* density   rho_w from p_w through the inverse Tait equation; wall particles keep their
  lattice volume dx^d, so their mass is m_w = rho_w dx^d (a fixed mass rho0 dx^d would
  make the wall 1 % too weak at rho g H / (rho0 c0^2) = 1 % and left a 1.4 % pressure
  deficit in the first fluid layer of the hydrostatic tank);
* velocity  for the viscous term, the ghost velocity v_ghost = 2 v_w - v~_w with
  v~_w = sum_f v_f W_wf / sum_f W_wf (no slip at the wall surface); the continuity
  equation uses the prescribed wall velocity v_w itself.

Wall particles with no fluid neighbour get p_w = p_background, rho_w = rho0, v_ghost = v_w.
Walls move with their prescribed velocity (a_w = 0 here).
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from jaxsph.sph.fluid import Pairs, components, pair_pass, tait_density
from jaxsph.sph.kernels import w
from jaxsph.sph.state import Params, Static


# A wall particle whose fluid neighbours' kernel weights sum to less than this fraction of W(0)
# counts as having none (it takes the background pressure). Its fluid then sits at the very edge
# of the kernel's support, where a pair's force is ~1e-7 of its largest; at an exact zero instead,
# float32 reverse mode overflowed (d(1/sum_w) = -1/sum_w^2 for a sum of ~1e-30) and every
# gradient through a walled scene came out NaN.
EMPTY_WEIGHT = 1e-9


class WallState(NamedTuple):
    p: jnp.ndarray  # (n_wall,) pressure [Pa]
    rho: jnp.ndarray  # (n_wall,) density [kg/m^3]
    v_ghost: jnp.ndarray  # (n_wall, dim) velocity for the viscous term [m/s]
    mean_dr: jnp.ndarray  # (n_wall, dim) r_w - r~_w, r~_w the Shepard mean of the fluid neighbours' positions [m]


def wall_extrapolation(pairs: Pairs, v_wall, v_all, rho_all, p_all, params: Params, static: Static) -> WallState:
    """Adami et al. (2012) wall state from the wall rows' pairs (r_w - r_f); only fluid neighbours count.

    v_wall (n_wall, dim): prescribed wall velocities [m/s]; v_all, rho_all, p_all: velocities [m/s],
    densities [kg/m^3] and pressures [Pa] of all particles.
    """
    dim = v_wall.shape[1]

    def fn(g, i, j):
        p_f, rho_f, v_f = j[0], j[1], j[2:]
        wr = g.w * rho_f
        vec = lambda f: jnp.stack([jnp.sum(f(a), axis=1) for a in range(dim)], -1)
        return (jnp.sum(g.w, axis=1), jnp.sum(g.w * p_f, axis=1), vec(lambda a: wr * g.dr[a]),
                vec(lambda a: g.w * v_f[a]), vec(lambda a: g.w * g.dr[a]))

    sum_w, sum_wp, sum_wrdr, sum_wv, sum_wdr = pair_pass(
        pairs.fluid_neighbours(static.n_fluid), fn, (), (p_all, rho_all) + components(v_all))
    has_fluid = sum_w > EMPTY_WEIGHT * w(pairs.kernel, 0.0, pairs.h, dim)
    inv = jnp.where(has_fluid, 1.0 / jnp.where(has_fluid, sum_w, 1.0), 0.0)
    p_w = (sum_wp + sum_wrdr @ params.body_force) * inv
    p_w = jnp.where(has_fluid, p_w, params.p_background)
    v_ghost = jnp.where(has_fluid[:, None], 2.0 * v_wall - sum_wv * inv[:, None], v_wall)
    return WallState(p=p_w, rho=tait_density(p_w, params), v_ghost=v_ghost, mean_dr=sum_wdr * inv[:, None])
