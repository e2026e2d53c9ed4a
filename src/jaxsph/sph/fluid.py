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

The pair terms are sums over the rows' neighbour lists (jax-md's Dense format: an (n_rows, K)
index array padded with N), evaluated by ``pair_pass``: rows are taken in blocks of
``block_rows()`` (``lax.map``) and each block's geometry (minimum-image displacements, distances,
kernel values and gradients) is computed there, from per-component neighbour gathers, and summed
at once. Nothing of size (rows, K, dim) is kept in memory, so a block's per-pair arrays stay in
the processor cache (benchmarks/bench_fluid.py times this pass against the former one, which
materialised every pair's displacement and kernel gradient as (rows, K, dim) arrays once a step).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxsph.sph.kernels import Kernel, dw_dr, w
from jaxsph.sph.state import Params, Static

ETA2_FACTOR = 0.01  # eta^2 = 0.01 h^2 regularises 1/r^2 in the viscous and diffusion terms
# rows per lax.map step of pair_pass on a CPU: 3.0-3.5x faster than one block of all rows on the 39,304-particle
# 3D box (2 cores); 256-1,024 are within the noise of each other (docs/notes/2026-12-24-sph-pair-pass.md)
PAIR_BLOCK = 512
# on an accelerator the blocks are run one after the other too, so they must be large enough to fill
# it: 1,000,000 particles are 16 blocks (not measured on a GPU yet; benchmarks/gpu_check.sh)
PAIR_BLOCK_ACCELERATOR = 65536


def block_rows() -> int:
    """Rows per block of ``pair_pass`` (and of the neighbour search) on the default JAX backend."""
    return PAIR_BLOCK if jax.default_backend() == "cpu" else PAIR_BLOCK_ACCELERATOR


def tait_pressure(rho, params: Params):
    """Pressure [Pa] from density [kg/m^3] (paper eq. 1)."""
    b = params.rho0 * params.c0**2 / params.gamma
    return b * ((rho / params.rho0) ** params.gamma - 1.0) + params.p_background


def tait_density(p, params: Params):
    """Inverse of ``tait_pressure``; pressures below -B are clipped (tension limit)."""
    b = params.rho0 * params.c0**2 / params.gamma
    x = jnp.maximum(1.0 + (p - params.p_background) / b, 1e-3)
    return params.rho0 * x ** (1.0 / params.gamma)


@dataclasses.dataclass(frozen=True)
class Pairs:
    """The neighbour pairs of some rows, evaluated block by block by ``pair_pass``.

    r_rows (n_rows, dim) positions of the rows [m]; r (N, dim) positions of all particles [m];
    idx (n_rows, K) the rows' neighbour indices (padding = N); box: periodic lengths [m];
    cutoff [m]: pairs at or beyond it are left out; h: smoothing length [m]; neighbours j >= max_j
    are left out (N: all kept; n_fluid: fluid neighbours only, see ``fluid_neighbours``).
    """

    r_rows: jax.Array
    r: jax.Array
    idx: jax.Array
    box: tuple
    cutoff: float
    kernel: Kernel
    h: jax.Array
    max_j: int

    def fluid_neighbours(self, n_fluid: int) -> "Pairs":
        """The same rows with only their neighbours j < n_fluid (fluid particles come first)."""
        return dataclasses.replace(self, max_j=min(self.max_j, n_fluid))


class BlockPairs(NamedTuple):
    """The pairs of one block of rows, (B, K) arrays; all zero outside ``mask``."""

    mask: jax.Array  # a real neighbour inside the cutoff (and not the particle itself)
    j: jax.Array  # neighbour indices (padding = N)
    dr: tuple  # dim arrays: r_i - r_j, minimum image [m]
    r2: jax.Array  # |r_i - r_j|^2 [m^2]
    gs: jax.Array  # (dW/dr) / r [1/m^(dim+2)]: grad_i W_ij = gs (r_i - r_j)
    w: jax.Array  # W(r) [1/m^dim]


def components(x) -> tuple:
    """The columns x[:, a] of an (N, dim) array, as ``pair_pass`` takes vector fields."""
    return tuple(x[:, a] for a in range(x.shape[1]))


def pair_pass(pairs: Pairs, fn, rows: tuple, cols: tuple, block: int | None = None):
    """Row sums over neighbour pairs, ``block`` rows at a time (default ``block_rows()``).

    fn(g, i, j) -> a pytree of (B, ...) arrays for one block: g is its ``BlockPairs``, i the block's
    slices of ``rows`` (a tuple of (n_rows, ...) arrays), j the tuple of ``cols`` ((N,) per-particle
    arrays) gathered at the block's neighbours, (B, K) each (0 at padding). Returns fn's pytree
    for all rows, (n_rows, ...).

    Under a context mesh with a ``"particles"`` axis of S devices (``sharding.ShardedSimulator``)
    the blocks are laid out (S, blocks per device, block) and the block loop is vmapped over S,
    so that XLA can give each device its own blocks (a loop's iterations it cannot split).
    """
    n_rows, _ = pairs.idx.shape
    n_all, dim = pairs.r.shape
    mesh = jax.sharding.get_abstract_mesh()
    splits = 1 if mesh.empty else mesh.shape.get("particles", 1)
    per_split = -(-n_rows // splits)
    size = max(1, min(block or block_rows(), per_split))
    n_blocks = splits * -(-per_split // size)
    extra = n_blocks * size - n_rows

    def by_block(x, fill=None):
        # padded rows: no neighbours (fill = N) and copies of row 0's data, whose terms are then zero
        # (zeros as row data would divide by zero and make the gradients NaN)
        pad = jnp.full((extra,) + x.shape[1:], fill, x.dtype) if fill is not None else jnp.broadcast_to(
            x[:1], (extra,) + x.shape[1:])
        x = jnp.concatenate([x, pad]) if extra else x
        return x.reshape((splits, n_blocks // splits, size) + x.shape[1:])

    # one zero row at index N: padded list slots gather zeros without a bounds check
    tables = tuple(jnp.concatenate([c, jnp.zeros((1,), c.dtype)]) for c in components(pairs.r) + tuple(cols))
    box, cut2 = pairs.box, pairs.cutoff**2

    def one(args):
        idx, r_i, i = args
        gathered = [t.at[idx].get(mode="promise_in_bounds") for t in tables]
        dr = []
        for a in range(dim):
            d = r_i[:, a][:, None] - gathered[a]
            dr.append(d - box[a] * jnp.round(d / box[a]))
        r2 = sum(d * d for d in dr)
        mask = (idx < pairs.max_j) & (r2 < cut2) & (r2 > 0.0)
        r = jnp.sqrt(jnp.where(mask, r2, 1.0))
        gs = jnp.where(mask, dw_dr(pairs.kernel, r, pairs.h, dim) / r, 0.0)
        wv = jnp.where(mask, w(pairs.kernel, r, pairs.h, dim), 0.0)
        return fn(BlockPairs(mask, idx, tuple(dr), r2, gs, wv), i, tuple(gathered[dim:]))

    # reverse mode recomputes a block's pairs instead of storing them for every block
    block = jax.checkpoint(one)
    blocks = (by_block(pairs.idx, n_all), by_block(pairs.r_rows), tuple(by_block(x) for x in rows))
    if splits == 1:  # a vmap over one split batches every gather in the loop: 3x slower on CPU
        out = jax.tree.map(lambda o: o[None], jax.lax.map(block, jax.tree.map(lambda x: x[0], blocks)))
    else:
        out = jax.vmap(lambda xs: jax.lax.map(block, xs))(blocks)
    return jax.tree.map(lambda o: o.reshape((n_blocks * size,) + o.shape[3:])[:n_rows], out)


def _sum_k(x):
    return jnp.sum(x, axis=1)


def continuity_rate(pairs: Pairs, rows: slice, v, rho, mass, params: Params, static: Static):
    """d rho_i / dt for the particles in ``rows`` (paper eq. 2, + optional delta-SPH diffusion).

    v: velocities seen by the continuity equation (walls: their prescribed velocity) [m/s];
    rho [kg/m^3], mass [kg] of all particles.
    """
    dim = v.shape[1]
    eta2 = ETA2_FACTOR * params.h**2
    diffusion = static.density_diffusion > 0.0

    def fn(g, i, j):
        v_i, rho_i = i
        v_j, vol_j, rho_j = j[:dim], j[dim], j[dim + 1]
        vdr = sum((v_i[:, a][:, None] - v_j[a]) * g.dr[a] for a in range(dim))
        drho = rho_i * _sum_k(vol_j * g.gs * vdr)
        if diffusion:
            fluid_j = g.mask & (g.j < static.n_fluid)
            psi = 2.0 * (rho_j - rho_i[:, None]) * (-g.gs * g.r2) / (g.r2 + eta2)
            drho = drho + static.density_diffusion * params.h * params.c0 * _sum_k(jnp.where(fluid_j, vol_j * psi, 0.0))
        return drho

    return pair_pass(pairs, fn, (v[rows], rho[rows]), components(v) + (mass / rho, rho))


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


def shifting_displacement(grad_c, params: Params, static: Static):
    """Fickian particle shifting (Lind et al. 2012): dr_i = -beta h^2 grad C_i [m], with the
    particle concentration C_i = sum_j V_j W_ij, grad C_i = sum_j V_j grad_i W_ij [1/m]
    (``momentum_rate`` with ``shift_volume``).

    It keeps particles near a uniform distribution in strongly strained flows (the
    Taylor-Green saddle points), where plain SPH particles align into lines and the
    continuity estimate degrades. Velocities are not corrected (low-Re flows); total
    momentum is unchanged since only positions move. Not for free surfaces.
    """
    return -static.shifting * params.h**2 * grad_c


def momentum_rate(pairs: Pairs, rows: slice, v_visc, rho, p, mass, params: Params, *, shift_volume=None):
    """Pressure + viscous acceleration [m/s^2] of the particles in ``rows`` (no body force).

    v_visc: velocities seen by the viscous term (walls: no-slip ghost velocity) [m/s];
    rho [kg/m^3], p [Pa], mass [kg]: of all particles (walls: extrapolated values).
    With ``shift_volume`` (N,) [m^dim], the same pass also returns the concentration gradient
    grad C_i = sum_j shift_volume_j grad_i W_ij [1/m] of particle shifting: (acc, grad_c).
    """
    dim = v_visc.shape[1]
    eta2 = ETA2_FACTOR * params.h**2
    two_mu = 2.0 * params.rho0 * params.nu
    extra = () if shift_volume is None else (shift_volume,)

    def fn(g, i, j):
        v_i, rho_i, p_i = i
        v_j, m_j, pr_j, mrho_j = j[:dim], j[dim], j[dim + 1], j[dim + 2]
        pterm = m_j * ((p_i / rho_i**2)[:, None] + pr_j) * g.gs
        visc = mrho_j * (two_mu / rho_i)[:, None] * g.gs * g.r2 / (g.r2 + eta2)
        acc = jnp.stack([_sum_k(visc * (v_i[:, a][:, None] - v_j[a]) - pterm * g.dr[a]) for a in range(dim)], -1)
        if shift_volume is None:
            return acc
        vs = j[dim + 3] * g.gs
        return acc, jnp.stack([_sum_k(vs * g.dr[a]) for a in range(dim)], -1)

    cols = components(v_visc) + (mass, p / rho**2, mass / rho) + extra
    return pair_pass(pairs, fn, (v_visc[rows], rho[rows], p[rows]), cols)
