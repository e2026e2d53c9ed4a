"""The fused per-step pair pass (reduced.pair_pass) and the block-ordered implicit solve
(reduced.implicit_solve) against the pair sums of magnetics and the per-pair tensor forms
written out below (``_pair_blocks``, ``_field_matrices``: the interleaved matrices the pass
replaced), in float64; and one roller step against a reference step assembled from those."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import units
from jaxsph.colloids import magnetics as mag
from jaxsph import reduced as R
from jaxsph.reduced.rollers import rotate
from jaxsph.reduced.timestep import decay

Z = jnp.array([0.0, 0.0, 1.0])


def _pairs(r, cutoff=None):
    rv, dist, inv, mask = mag.pair_vectors(r)
    dmask = mask if cutoff is None else mask & (dist < cutoff)
    return rv * inv[..., None], inv, mask, dmask


def _pair_blocks(r, params, power=24):
    """Pair stiffness tensors k_ij (N, N, 2, 2) [N/m]: k_rad e e^T + k_tan (1 - e e^T) with
    k_tan = 12 mu0 m^2/(4 pi r^5), k_rad = p (p + 1) U_H/r^2 + 2 k_tan (no cutoff)."""
    rhat, inv, mask, _ = _pairs(r)
    km2 = (units.MU0 / (4.0 * math.pi)) * params.moment**2
    u = mag.steric_energy_scale(params.moment, params.radius) * (2.0 * params.radius * inv) ** power
    k_tan = jnp.where(mask, 12.0 * km2 * inv**5, 0.0)
    k_rad = jnp.where(mask, power * (power + 1) * u * inv**2, 0.0) + 2.0 * k_tan
    proj = rhat[..., :, None] * rhat[..., None, :]
    return k_tan[..., None, None] * jnp.eye(2) + (k_rad - k_tan)[..., None, None] * proj


def _field_matrices(r, params, cutoff=None):
    """Interleaved field matrices: B_xy = T (u_xy flattened per particle), B_z = W u_z."""
    rhat, inv, _, dmask = _pairs(r, cutoff)
    n = inv.shape[0]
    w = jnp.where(dmask, (units.MU0 / (4.0 * math.pi)) * params.moment * inv**3, 0.0)
    txy = w[..., None, None] * (3.0 * rhat[..., :, None] * rhat[..., None, :] - jnp.eye(2))
    return jnp.transpose(txy, (1, 2, 0, 3)).reshape(2 * n, 2 * n), -w.T


def _apply_field_matrices(t_xy, w_z, u):
    b_xy = (t_xy @ u[:, :2].reshape(-1)).reshape(-1, 2)
    return jnp.concatenate([b_xy, (w_z @ u[:, 2])[:, None]], axis=-1)


def _planes(blocks):
    return blocks[..., 0, 0], blocks[..., 0, 1], blocks[..., 1, 1]


def _scene(n=14, seed=3):
    # a tight disc so that several pairs are near contact (steric and stiffness terms matter)
    s0, p, st = R.rollers_scene(n=n, disc_radius=4.5e-4, seed=seed, dtype=jnp.float64)
    return s0, p, st


@pytest.mark.parametrize("cutoff", [None, 3.0e-4])
def test_pass_matches_pair_sums(x64, cutoff):
    s0, p, _ = _scene()
    pos3 = R.roller_positions3(s0.r, p.radius)
    pp = jax.jit(lambda r, u: R.pair_pass(r, u, p, cutoff))(s0.r, s0.u)
    f_ref = (mag.dipole_forces(pos3, p.moment * s0.u, cutoff)[:, :2] + mag.steric_forces(s0.r, p.moment, p.radius)
             + mag.confinement_forces(s0.r, p.kappa))
    np.testing.assert_allclose(pp.force, f_ref, rtol=1e-11, atol=1e-12 * float(jnp.max(jnp.abs(f_ref))))
    b = R.apply_field(pp.t_xy, pp.w_z, s0.u)
    b_ref = mag.dipole_fields(pos3, p.moment * s0.u, cutoff)
    np.testing.assert_allclose(b, b_ref, rtol=1e-11, atol=1e-12 * float(jnp.max(jnp.abs(b_ref))))
    blocks = _pair_blocks(s0.r, p)  # the stiffness ignores the cutoff
    for got, ref in ((pp.k_xx, blocks[..., 0, 0]), (pp.k_xy, blocks[..., 0, 1]), (pp.k_yy, blocks[..., 1, 1])):
        np.testing.assert_allclose(got, ref, rtol=1e-11, atol=1e-12 * float(jnp.max(jnp.abs(blocks))))
    np.testing.assert_allclose(blocks[..., 1, 0], blocks[..., 0, 1], rtol=0, atol=0)  # symmetric tensors


def test_block_ordered_solve_matches_interleaved_dense_solve(x64):
    """(alpha_t + dt (L + 2 kappa)) dr = rhs solved by implicit_solve equals a dense LU solve of
    the interleaved matrix built from _pair_blocks, values and d/d alpha_t."""
    s0, p, _ = _scene()
    pp = R.pair_pass(s0.r, s0.u, p)
    dt = 1.0 / (40 * 40.0)
    rhs = dt * pp.force
    n = s0.r.shape[0]

    def dense(alpha_t):
        q = p._replace(alpha_t=alpha_t)
        c = dt / alpha_t
        blocks = c * _pair_blocks(s0.r, q)
        diag = (1 + 2 * c * q.kappa) * jnp.eye(2) + jnp.sum(blocks, axis=1)
        a = jnp.einsum("ij,iab->iajb", jnp.eye(n), diag) - jnp.transpose(blocks, (0, 2, 1, 3))
        x = jnp.linalg.solve(a.reshape(2 * n, 2 * n), (rhs / (alpha_t * q.radius)).reshape(-1))
        return jnp.sum(jnp.sin(1e4 * x.reshape(n, 2) * q.radius))

    def blocked(alpha_t):
        k = (pp.k_xx, pp.k_xy, pp.k_yy)
        return jnp.sum(jnp.sin(1e4 * R.implicit_solve(k, p._replace(alpha_t=alpha_t), dt, rhs)))

    vd, gd = jax.value_and_grad(dense)(p.alpha_t)
    vb, gb = jax.value_and_grad(blocked)(p.alpha_t)
    assert float(vb) == pytest.approx(float(vd), rel=1e-12)
    assert float(gb) == pytest.approx(float(gd), rel=1e-9)


def _reference_step(state, p, st):
    """The roller step written with the interleaved per-pair helpers (the form before the fused pass)."""
    dt = st.step_size(p.f)
    h = dt / st.n_sub
    t_xy, w_z = _field_matrices(state.r, p)
    pos3 = R.roller_positions3(state.r, p.radius)
    force = (mag.dipole_forces(pos3, p.moment * state.u)[:, :2] + mag.steric_forces(state.r, p.moment, p.radius)
             + mag.confinement_forces(state.r, p.kappa))
    e = decay(p, h, False)
    u, omega, theta = state.u, state.omega, jnp.zeros_like(state.omega)
    for j in range(st.n_sub):
        b = _apply_field_matrices(t_xy, w_z, u) + mag.ac_field(state.t + (j + 0.5) * h, p.b0, p.f, Z)
        omega = e * omega + (1.0 - e) * p.moment * jnp.cross(u, b) / p.alpha_r
        u = rotate(u, omega * h)
        theta = theta + omega * h
    roll = p.alpha_s * p.radius * jnp.cross(theta, Z)[:, :2]
    r = state.r + R.implicit_solve(_planes(_pair_blocks(state.r, p)), p, dt, p.alpha_t * roll + dt * force)
    return r, u, omega


def test_roller_step_matches_reference_step(x64):
    s0, p, st = _scene()
    s0 = s0._replace(omega=jnp.asarray(np.random.default_rng(0).normal(size=s0.omega.shape) * 300.0))
    st = R.ReducedStatic(**{**st.__dict__, "rotational_noise": False})
    new = jax.jit(lambda s: R.roller_step(s, p, st))(s0)
    r, u, omega = jax.jit(lambda s: _reference_step(s, p, st))(s0)
    np.testing.assert_allclose(new.r - s0.r, r - s0.r, rtol=1e-9, atol=1e-12 * float(jnp.max(jnp.abs(r - s0.r))))
    np.testing.assert_allclose(new.u, u, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(new.omega, omega, rtol=1e-10, atol=1e-9)


def test_roller_step_derivatives_match_reference_step(x64):
    """The custom derivative rule of the rotational sub-steps (reduced.rollers.rotational_substeps):
    reverse- and forward-mode derivatives of one step with respect to parameters and state
    equal those of the plain reference step."""
    s0, p, st = _scene(n=10, seed=5)
    st = R.ReducedStatic(**{**st.__dict__, "rotational_noise": False})
    rng = np.random.default_rng(1)
    w_r, w_u, w_o = (jnp.asarray(rng.normal(size=s0.u.shape[:1] + (k,))) for k in (2, 3, 3))
    om0 = jnp.asarray(rng.normal(size=s0.omega.shape) * 300.0)
    names = ("alpha_s", "alpha_t", "alpha_r", "b0", "moment", "f")

    def loss(step, theta, r0):
        q = p._replace(**theta)
        r, u, omega = step(s0._replace(r=r0, omega=om0), q)
        return (jnp.sum(w_r * (r - r0)) / q.radius + jnp.sum(w_u * u) + 1e-3 * jnp.sum(w_o * omega))

    new = lambda s, q: (lambda o: (o.r, o.u, o.omega))(R.roller_step(s, q, st))
    ref = lambda s, q: _reference_step(s, q, st)
    theta = {k: getattr(p, k) for k in names}
    g_new = jax.jit(jax.grad(lambda th, r0: loss(new, th, r0), argnums=(0, 1)))(theta, s0.r)
    g_ref = jax.jit(jax.grad(lambda th, r0: loss(ref, th, r0), argnums=(0, 1)))(theta, s0.r)
    for k in names:
        assert float(g_new[0][k]) == pytest.approx(float(g_ref[0][k]), rel=1e-8), k
    np.testing.assert_allclose(g_new[1], g_ref[1], rtol=1e-8, atol=1e-8 * float(jnp.max(jnp.abs(g_ref[1]))))
    # forward mode (calibration.gauss_newton uses jacfwd)
    j_new = jax.jit(jax.jacfwd(lambda th: loss(new, th, s0.r)))(theta)
    for k in names:
        assert float(j_new[k]) == pytest.approx(float(g_ref[0][k]), rel=1e-8), k


def test_checkpointed_gradient_equals_plain(x64):
    """simulate's remat (per record interval, and per step keeping the Cholesky factor) leaves
    the gradient unchanged."""
    s0, p, st = _scene(n=8, seed=2)
    st = R.ReducedStatic(**{**st.__dict__, "n_steps": 12, "record_every": 4, "rotational_noise": False})

    def loss(alpha, static):
        _, v = R.simulate_window_average(s0, p._replace(alpha_s=alpha[0], alpha_t=alpha[1]), static, 2)
        return jnp.sum(v * v)

    alpha = jnp.stack([p.alpha_s, p.alpha_t])
    g_plain = jax.jit(jax.grad(lambda a: loss(a, st)))(alpha)
    for steps in (False, True):
        st_ck = R.ReducedStatic(**{**st.__dict__, "checkpoint": True, "checkpoint_steps": steps})
        g_ck = jax.jit(jax.grad(lambda a: loss(a, st_ck)))(alpha)
        np.testing.assert_allclose(g_ck, g_plain, rtol=1e-10, err_msg=f"checkpoint_steps={steps}")
