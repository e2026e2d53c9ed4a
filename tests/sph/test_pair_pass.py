"""The blocked pair pass against brute-force sums of the documented equations, and its gradients."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import scenes
from jaxsph.sph import fluid, neighbors
from jaxsph.sph.boundaries import EMPTY_WEIGHT
from jaxsph.sph.fluid import ETA2_FACTOR, Pairs, pair_pass, tait_pressure
from jaxsph.sph.integrate import make_rollout, make_terms
from jaxsph.sph.kernels import dw_dr, get_kernel, w
from jaxsph.sph.timestep import time_step_limits


def _perturbed(sc, seed=1, jitter=0.15):
    """The scene's fluid particles moved off the lattice by up to jitter dx, densities perturbed 1 %."""
    rng = np.random.default_rng(seed)
    P = sc.state.particles
    nf = sc.static.n_fluid
    r = np.asarray(P.r).copy()
    r[:nf] += jitter * sc.static.dx * rng.uniform(-1, 1, size=(nf, sc.static.dim))
    rho = np.asarray(P.rho).copy()
    rho[:nf] *= 1.0 + 0.01 * rng.uniform(-1, 1, size=nf)
    v = np.asarray(P.v) + 0.1 * rng.normal(size=P.v.shape) * (np.arange(sc.static.n) < nf)[:, None]
    return P._replace(r=jnp.asarray(np.mod(r, sc.static.box)), rho=jnp.asarray(rho), v=jnp.asarray(v))


def _all_pairs(sc, r):
    """Minimum-image r_i - r_j (N, N, dim), distances, and the pairs inside the cutoff (numpy, float64)."""
    box = np.asarray(sc.static.box)
    dr = r[:, None, :] - r[None, :, :]
    dr -= box * np.round(dr / box)
    d = np.sqrt(np.sum(dr * dr, -1))
    return dr, d, (d < sc.static.cutoff) & (d > 0)


def _kernel_np(sc, d, inside):
    kern, h, dim = get_kernel(sc.static.kernel), float(sc.params.h), sc.static.dim
    safe = np.where(inside, d, 1.0)
    wv = np.where(inside, np.asarray(w(kern, jnp.asarray(safe), h, dim)), 0.0)
    gs = np.where(inside, np.asarray(dw_dr(kern, jnp.asarray(safe), h, dim)) / safe, 0.0)
    return wv, gs


def test_fluid_rates_match_brute_force_sums(x64):
    """3D periodic box off its lattice, 729 particles in two blocks of rows (the second one padded):
    continuity (with delta-SPH diffusion), pressure + viscous acceleration and the shifting gradient
    agree with all-pairs sums of the module's equations to 1e-12 relative."""
    import dataclasses

    sc = scenes.periodic_box(dim=3, n=9, kernel="cubic", h_factor=1.2, re=50.0, dtype="float64")
    st = dataclasses.replace(sc.static, density_diffusion=0.1, shifting=0.5)
    P = _perturbed(sc)
    nbrs = neighbors.make_neighbor_fn(st, neighbors.default_settings(st)).allocate(P.r, extra_capacity=8)
    assert st.n > fluid.block_rows() and st.n % fluid.block_rows()  # several blocks, the last one padded
    geometry, continuity, forces = make_terms(st)
    prm = sc.params
    drho = np.asarray(continuity(geometry(P.r, nbrs.idx, prm), P.v, P.rho, P.mass, prm))
    f = forces(geometry(P.r, nbrs.idx, prm), P.v, P.rho, P.mass, prm)

    r, v, rho, m = (np.asarray(x, np.float64) for x in (P.r, P.v, P.rho, P.mass))
    h, c0, mu = float(prm.h), float(prm.c0), float(prm.rho0 * prm.nu)
    p = np.asarray(tait_pressure(jnp.asarray(rho), prm))
    dr, d, inside = _all_pairs(sc, r)
    _, gs = _kernel_np(sc, d, inside)
    grad = gs[..., None] * dr  # grad_i W_ij
    vij = v[:, None, :] - v[None, :, :]
    vol = m / rho
    eta2 = ETA2_FACTOR * h**2
    rdotg = gs * d**2
    want_drho = rho * np.sum(vol[None] * np.sum(vij * grad, -1), 1)
    want_drho += 0.1 * h * c0 * np.sum(vol[None] * 2 * (rho[None] - rho[:, None]) * (-rdotg) / (d**2 + eta2), 1)
    pterm = m[None] * (p / rho**2)[:, None] + m[None] * (p / rho**2)[None]
    visc = m[None] * 2 * mu / (rho[:, None] * rho[None]) * rdotg / (d**2 + eta2)
    want_acc = -np.sum(pterm[..., None] * grad, 1) + np.sum(visc[..., None] * vij, 1)
    want_shift = -0.5 * h**2 * np.sum(vol[None, :, None] * grad, 1)

    for got, want in ((drho, want_drho), (np.asarray(f.acc), want_acc), (np.asarray(f.shift), want_shift)):
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12 * np.abs(want).max())
    assert np.abs(want_acc).max() > 1e-3 and np.abs(want_drho).max() > 1e-3  # nothing trivially zero


def test_walls_and_fluid_next_to_them_match_brute_force_sums(x64):
    """2D hydrostatic tank off its lattice: the Adami wall pressure and ghost velocity (fluid
    neighbours only) and the fluid accelerations they feed agree with all-pairs sums. A wall
    particle whose fluid weights sum to at most EMPTY_WEIGHT W(0) counts as having no fluid;
    the jitter puts some there (between 0 and the threshold), so that rule is checked too."""
    sc = scenes.hydrostatic(dim=2, n=12, nu=1e-2, dtype="float64")
    st, prm = sc.static, sc.params
    P = _perturbed(sc, jitter=0.05)
    nbrs = neighbors.make_neighbor_fn(st, neighbors.default_settings(st)).allocate(P.r, extra_capacity=8)
    geometry, _, forces = make_terms(st)
    f = forces(geometry(P.r, nbrs.idx, prm), P.v, P.rho, P.mass, prm)

    r, v, rho = (np.asarray(x, np.float64) for x in (P.r, P.v, P.rho))
    nf, g = st.n_fluid, np.asarray(prm.body_force)
    p = np.asarray(tait_pressure(jnp.asarray(rho), prm))
    dr, d, inside = _all_pairs(sc, r)
    wv, gs = _kernel_np(sc, d, inside)
    wf = wv[nf:, :nf]  # wall rows, fluid columns
    sw = wf.sum(1)
    w0 = float(w(get_kernel(st.kernel), 0.0, float(prm.h), st.dim))
    wet = sw > EMPTY_WEIGHT * w0
    assert wet.sum() > 10 and (~wet).sum() > 10  # both kinds of wall particle are present
    assert np.sum((sw > 0) & ~wet) > 0  # and some at the edge of their fluid's reach
    p_w = np.where(wet, (wf @ p[:nf] + np.einsum("wf,f,wfd->wd", wf, rho[:nf], dr[nf:, :nf]) @ g)
                   / np.where(wet, sw, 1), float(prm.p_background))
    v_w = np.where(wet[:, None], 2 * v[nf:] - (wf @ v[:nf]) / np.where(wet, sw, 1)[:, None], v[nf:])
    np.testing.assert_allclose(np.asarray(f.p[nf:]), p_w, rtol=0, atol=1e-12 * np.abs(p_w).max())
    np.testing.assert_allclose(np.asarray(f.v_visc[nf:]), v_w, rtol=0, atol=1e-12 * np.abs(v_w).max())

    rho_f, p_f, m_f, v_f = (np.asarray(x, np.float64) for x in (f.rho, f.p, f.mass, f.v_visc))
    grad = gs[..., None] * dr
    mu, eta2 = float(prm.rho0 * prm.nu), ETA2_FACTOR * float(prm.h) ** 2
    pterm = m_f[None] * ((p_f / rho_f**2)[:, None] + (p_f / rho_f**2)[None])
    visc = m_f[None] * 2 * mu / (rho_f[:, None] * rho_f[None]) * gs * d**2 / (d**2 + eta2)
    acc = -np.sum(pterm[..., None] * grad, 1) + np.sum(visc[..., None] * (v_f[:, None] - v_f[None]), 1) + g
    np.testing.assert_allclose(np.asarray(f.acc[:nf]), acc[:nf], rtol=0, atol=1e-11 * np.abs(acc[:nf]).max())


@pytest.mark.parametrize("block", [1, 5, 64])
def test_pair_pass_sums_do_not_depend_on_the_block_size(block):
    """The same row sums (neighbour counts and sum_j W_ij) whatever the block size, 64 rows."""
    sc = scenes.periodic_box(dim=2, n=8, kernel="wendland_c2")
    st = sc.static
    P = _perturbed(sc)
    nbrs = neighbors.make_neighbor_fn(st, neighbors.default_settings(st)).allocate(P.r)
    pairs = Pairs(P.r, P.r, nbrs.idx, st.box, st.cutoff, get_kernel(st.kernel), sc.params.h, st.n)
    fn = lambda g, i, j: (jnp.sum(g.mask, 1), jnp.sum(g.w * j[0], 1))
    count, shepard = pair_pass(pairs, fn, (), (jnp.ones(st.n),), block=block)
    _, d, inside = _all_pairs(sc, np.asarray(P.r, np.float64))
    wv, _ = _kernel_np(sc, d, inside)
    np.testing.assert_array_equal(np.asarray(count), inside.sum(1))
    np.testing.assert_allclose(np.asarray(shepard), wv.sum(1), rtol=2e-6)


def test_gradient_through_blocked_steps_matches_finite_differences(x64):
    """d/d(nu, c0, h) of the kinetic energy after 6 steps of a 3D box (729 particles, two blocks of
    rows): jax.grad against central differences, 1e-6 relative."""
    sc = scenes.periodic_box(dim=3, n=9, kernel="cubic", h_factor=1.2, re=50.0, dtype="float64")
    st = sc.static
    dt = time_step_limits(sc.state, sc.params, st)["dt"]
    nbrs = neighbors.make_neighbor_fn(st, neighbors.default_settings(st)).allocate(sc.state.particles.r,
                                                                                   extra_capacity=8)
    rollout = make_rollout(st, 6)

    def energy(x):
        prm = sc.params._replace(nu=x[0], c0=x[1], h=x[2])
        s, _, overflow = rollout(sc.state, nbrs, prm, dt)
        return jnp.sum(s.particles.mass * jnp.sum(s.particles.v**2, -1)), overflow

    x0 = jnp.stack([sc.params.nu, sc.params.c0, sc.params.h])
    val, overflow = jax.jit(energy)(x0)
    assert not bool(overflow)
    grad = np.asarray(jax.jit(jax.grad(lambda x: energy(x)[0]))(x0))
    e = jax.jit(lambda x: energy(x)[0])
    for k in range(3):
        step = 1e-5 * float(x0[k])
        up, down = x0.at[k].add(step), x0.at[k].add(-step)
        fd = (float(e(up)) - float(e(down))) / (2 * step)
        assert abs(grad[k] - fd) <= 1e-6 * abs(fd) + 1e-12 * float(val), (k, grad[k], fd)
        assert abs(fd) > 1e-6 * float(val)  # each parameter really moves the energy
