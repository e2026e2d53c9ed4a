"""Kernels: lattice normalisation, symmetry, gradient against finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.sph.kernels import KERNELS, grad_w, w
from jaxsph.sph.kernels import get_kernel

# (kernel, h/dx) at which the lattice sum is within 1e-3 of one; Wendland C2 needs a wider
# support than the splines to sample its normalisation that well.
LATTICE_H = {"cubic": 1.2, "quintic": 1.0, "wendland_c2": 2.2}


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", sorted(KERNELS))
def test_lattice_normalisation(name, dim):
    k, hf = KERNELS[name], LATTICE_H[name]
    n = int(np.ceil(k.support * hf)) + 1
    ax = np.arange(-n, n + 1, dtype=float)
    grid = np.stack(np.meshgrid(*[ax] * dim, indexing="ij"), -1).reshape(-1, dim)
    dx = 0.37  # arbitrary spacing: the sum sum_j W dx^d must not depend on it
    r = np.sqrt((grid**2).sum(-1)) * dx
    total = float(jnp.sum(w(k, jnp.asarray(r), hf * dx, dim))) * dx**dim
    assert abs(total - 1.0) < 1e-3


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", sorted(KERNELS))
def test_continuum_normalisation(name, dim):
    """Radial quadrature of W over its support gives 1 (checks sigma_d itself)."""
    k = KERNELS[name]
    q = np.linspace(0, k.support, 200001)
    shell = 2 * np.pi * q if dim == 2 else 4 * np.pi * q**2
    vals = np.asarray(w(k, jnp.asarray(q), 1.0, dim), dtype=np.float64)
    assert abs(np.trapezoid(vals * shell, q) - 1.0) < 1e-4


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("name", sorted(KERNELS))
def test_gradient_symmetry_and_finite_differences(name, dim, x64):
    k = KERNELS[name]
    rng = np.random.default_rng(1)
    h = 0.8
    dr = jnp.asarray(rng.uniform(-1.2, 1.2, size=(64, dim)) * h)
    g = grad_w(k, dr, h, dim)
    # antisymmetric in r_i - r_j, so pair forces are equal and opposite
    np.testing.assert_array_equal(np.asarray(grad_w(k, -dr, h, dim)), -np.asarray(g))
    # W is radially symmetric
    np.testing.assert_allclose(w(k, jnp.linalg.norm(dr, axis=-1), h, dim),
                               w(k, jnp.linalg.norm(-dr, axis=-1), h, dim))
    # central finite differences of W(|dr|)
    f = lambda x: w(k, jnp.linalg.norm(x), h, dim)
    eps = 1e-6
    for i in range(16):
        fd = [(f(dr[i].at[d].add(eps)) - f(dr[i].at[d].add(-eps))) / (2 * eps) for d in range(dim)]
        np.testing.assert_allclose(np.asarray(g[i]), np.asarray(fd), rtol=1e-6, atol=1e-9)
    # gradient at r = 0 is finite (zero)
    assert np.all(np.asarray(grad_w(k, jnp.zeros((1, dim)), h, dim)) == 0.0)
    # and jax.grad agrees too
    np.testing.assert_allclose(np.asarray(jax.grad(f)(dr[0])), np.asarray(g[0]), rtol=1e-10)


def test_unknown_kernel_is_a_clear_error():
    with pytest.raises(ValueError, match="allowed: cubic, quintic, wendland_c2"):
        get_kernel("gaussian")
