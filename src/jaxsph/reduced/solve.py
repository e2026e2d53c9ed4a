"""Linearly implicit translation solve of the reduced model.

    (drag + dt (L + 2 kappa)) dr = rhs

L is the pair-stiffness graph Laplacian (``pairs.PairPass`` planes): each pair adds k_ij to the
blocks (i, i), (j, j) and -k_ij to (i, j), (j, i), so it resists only *relative* motion. The
matrix is symmetric positive definite, assembled dense (2N x 2N, components in blocks) and
solved by Cholesky with an implicit derivative (``spd_solver``).

Solver choice (fixed in code, decided when a function is traced): on a CPU backend with more
than one device jaxlib's batched LAPACK Cholesky under ``vmap`` can deadlock (its kernels wait
on XLA's intra-op pool); there the factor and solve run unbatched, one LAPACK call per vmapped
member on each device's shard (:mod:`jaxsph.reduced.seq_linalg`). Everywhere else the plain
batched kernels are used.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jax.scipy.linalg  # noqa: F401  (cho_factor, cho_solve)
from jax.ad_checkpoint import checkpoint_name

IMPLICIT_FACTOR = "reduced_implicit_factor"  # checkpoint_name of the implicit step's Cholesky factor


def unbatched_cholesky() -> bool:
    """True where the Cholesky must stay unbatched under vmap: CPU backend with several devices."""
    return jax.default_backend() == "cpu" and jax.device_count() > 1


def spd_solver(a, name=None):
    """b -> a^-1 b for a symmetric positive definite ``a`` (n, n), factored once.

    The factor is taken of stop_gradient(a) and ``jax.lax.custom_linear_solve`` supplies the
    derivatives (dx = a^-1 (db - da x); reverse mode is one more solve with the same factor):
    differentiating through the factorisation itself was ~700x the forward cost on CPU.
    ``name``: a checkpoint_name for the factor (``simulate``'s per-step remat keeps it).
    """
    if unbatched_cholesky():
        from jaxsph.reduced import seq_linalg

        factor_of, solve_with = seq_linalg.cho_factor, seq_linalg.cho_solve
    else:
        factor_of = lambda m: jax.scipy.linalg.cho_factor(m, lower=True)[0]
        solve_with = lambda c, x: jax.scipy.linalg.cho_solve((c, True), x)
    c = factor_of(jax.lax.stop_gradient(a))
    c = c if name is None else checkpoint_name(c, name)
    return lambda b: jax.lax.custom_linear_solve(lambda x: a @ x, b, symmetric=True,
                                                 solve=lambda _, x: solve_with(c, x))


def implicit_solve(k, params, dt, rhs, drag=None):
    """Solve (drag + dt (L + 2 kappa)) dr = rhs for dr (N, 2).

    k = (k_xx, k_xy, k_yy) (N, N) [N/m] pair-stiffness planes; dt [s]; rhs (N, 2) [N s];
    drag [N s/m] defaults to params.alpha_t (rollers: dr is the step's displacement [m];
    spinners pass M/dt + alpha_t/2 and solve for a velocity change). The system is scaled to
    O(1) (matrix / drag, unknown / radius) before the Cholesky solve.
    """
    k_xx, k_xy, k_yy = k
    n = rhs.shape[0]
    drag = params.alpha_t if drag is None else drag
    c = dt / drag
    d0 = 1.0 + 2.0 * c * params.kappa
    d_xx, d_xy, d_yy = d0 + c * jnp.sum(k_xx, axis=1), c * jnp.sum(k_xy, axis=1), d0 + c * jnp.sum(k_yy, axis=1)
    eye = jnp.eye(n, dtype=bool)
    a_xx = jnp.where(eye, d_xx[:, None], -c * k_xx)  # k_ii = 0: the diagonal holds the row sums
    a_xy = jnp.where(eye, d_xy[:, None], -c * k_xy)
    a_yy = jnp.where(eye, d_yy[:, None], -c * k_yy)
    a = jnp.concatenate([jnp.concatenate([a_xx, a_xy], axis=1), jnp.concatenate([a_xy, a_yy], axis=1)], axis=0)
    bb = rhs / (drag * params.radius)
    b = jnp.concatenate([bb[:, 0], bb[:, 1]])
    x = spd_solver(a, name=IMPLICIT_FACTOR)(b)
    return jnp.stack([x[:n], x[n:]], axis=-1) * params.radius
