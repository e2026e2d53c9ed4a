"""SPH smoothing kernels W(r, h) and their radial derivatives dW/dr, in 2D and 3D.

Every kernel is written as W(r, h) = sigma_d / h^d * f(q) with q = r / h, zero for
q >= support. The normalisation sigma_d makes the integral of W over space equal to one
(checked numerically in tests/sph/test_kernels.py).

| name       | support (in h) | f(q)                                                  | sigma_2D      | sigma_3D      |
|------------|----------------|-------------------------------------------------------|---------------|---------------|
| cubic      | 2              | 1 - 1.5 q^2 + 0.75 q^3 (q<1); 0.25 (2-q)^3 (1<=q<2)   | 10 / (7 pi)   | 1 / pi        |
| quintic    | 3              | (3-q)^5 - 6 (2-q)^5 + 15 (1-q)^5, each term where > 0 | 7 / (478 pi)  | 1 / (120 pi)  |
| wendland_c2| 2              | (1 - q/2)^4 (2 q + 1)                                 | 7 / (4 pi)    | 21 / (16 pi)  |

The gradient with respect to the position of particle i of W(|r_i - r_j|) is
dW/dr * (r_i - r_j) / |r_i - r_j| (see ``grad_w``); it is safe at r = 0 (returns 0).
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple

import jax.numpy as jnp


class Kernel(NamedTuple):
    name: str
    support: float  # support radius in units of h
    f: Callable  # f(q)
    df: Callable  # df/dq
    sigma: dict  # dim -> normalisation constant


def _pos(x):
    return jnp.maximum(x, 0.0)


def _cubic_f(q):
    inner = 1.0 - 1.5 * q**2 + 0.75 * q**3
    outer = 0.25 * _pos(2.0 - q) ** 3
    return jnp.where(q < 1.0, inner, outer)


def _cubic_df(q):
    inner = -3.0 * q + 2.25 * q**2
    outer = -0.75 * _pos(2.0 - q) ** 2
    return jnp.where(q < 1.0, inner, outer)


def _quintic_f(q):
    return _pos(3.0 - q) ** 5 - 6.0 * _pos(2.0 - q) ** 5 + 15.0 * _pos(1.0 - q) ** 5


def _quintic_df(q):
    return -5.0 * (_pos(3.0 - q) ** 4 - 6.0 * _pos(2.0 - q) ** 4 + 15.0 * _pos(1.0 - q) ** 4)


def _wendland_f(q):
    return _pos(1.0 - 0.5 * q) ** 4 * (2.0 * q + 1.0)


def _wendland_df(q):
    # d/dq [(1 - q/2)^4 (2q + 1)] = -5 q (1 - q/2)^3
    return -5.0 * q * _pos(1.0 - 0.5 * q) ** 3


KERNELS = {
    "cubic": Kernel("cubic", 2.0, _cubic_f, _cubic_df, {2: 10.0 / (7.0 * math.pi), 3: 1.0 / math.pi}),
    "quintic": Kernel("quintic", 3.0, _quintic_f, _quintic_df,
                      {2: 7.0 / (478.0 * math.pi), 3: 1.0 / (120.0 * math.pi)}),
    "wendland_c2": Kernel("wendland_c2", 2.0, _wendland_f, _wendland_df,
                          {2: 7.0 / (4.0 * math.pi), 3: 21.0 / (16.0 * math.pi)}),
}


def get_kernel(name: str) -> Kernel:
    try:
        return KERNELS[name]
    except KeyError:
        raise ValueError(f"unknown kernel {name!r}; allowed: {', '.join(sorted(KERNELS))}") from None


def w(kernel: Kernel, r, h, dim: int):
    """Kernel value W(r, h) [1/m^dim]; r >= 0 is the distance."""
    q = r / h
    return jnp.where(q < kernel.support, kernel.sigma[dim] / h**dim * kernel.f(q), 0.0)


def dw_dr(kernel: Kernel, r, h, dim: int):
    """Radial derivative dW/dr [1/m^(dim+1)] (non-positive)."""
    q = r / h
    return jnp.where(q < kernel.support, kernel.sigma[dim] / h ** (dim + 1) * kernel.df(q), 0.0)


def grad_w(kernel: Kernel, dr, h, dim: int):
    """Gradient of W(|dr|) with respect to dr, where dr = r_i - r_j (shape (..., dim))."""
    r2 = jnp.sum(dr * dr, axis=-1)
    safe = r2 > 0.0
    r = jnp.sqrt(jnp.where(safe, r2, 1.0))
    scale = jnp.where(safe, dw_dr(kernel, r, h, dim) / r, 0.0)
    return scale[..., None] * dr
