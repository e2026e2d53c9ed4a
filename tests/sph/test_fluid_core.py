"""Fluid core: momentum conservation, neighbour-list overflow recovery, gradients, vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.sph import neighbors

from jaxsph import scenes
from jaxsph.sph.integrate import Simulator, make_rollout
from jaxsph.sph.timestep import time_step_limits
from jaxsph.errors import ConfigError
from jaxsph.sph.timestep import choose_dt
from jaxsph.sph.fluid import conserve_volume


def _momentum(state):
    P = state.particles
    return np.asarray(jnp.sum(P.mass[:, None] * P.v, axis=0), np.float64)


@pytest.mark.parametrize("dim,n", [(2, 24), (3, 10)])
def test_periodic_box_conserves_momentum(dim, n):
    sc = scenes.periodic_box(dim=dim, n=n, re=50.0)
    dt = time_step_limits(sc.state, sc.params, sc.static)["dt"]
    sim = Simulator(sc.static, sc.params, dt)
    nbrs = sim.allocate(sc.state)
    p0 = _momentum(sc.state)
    scale = float(jnp.sum(sc.state.particles.mass * jnp.linalg.norm(sc.state.particles.v, axis=-1)))
    state, nbrs, info = sim.advance(sc.state, nbrs, 1000)
    drift = np.abs(_momentum(state) - p0).max() / scale
    # float32 round-off: ~1e-7 per operation accumulated over 1000 steps of N-term sums
    assert drift < 2e-5, drift
    assert info["n_rebuilds"] > 0  # the particles really moved through the lists
    # and the flow did change (the test is not trivially satisfied by a frozen state)
    assert float(jnp.abs(state.particles.v - sc.state.particles.v).max()) > 1e-2


def test_forced_overflow_is_recovered_and_matches_ample_capacity():
    sc = scenes.periodic_box(dim=2, n=24, re=50.0)
    dt = time_step_limits(sc.state, sc.params, sc.static)["dt"]
    ample = Simulator(sc.static, sc.params, dt)
    ample.extra_capacity = 40
    ref, nb_ref, _ = ample.advance(sc.state, ample.allocate(sc.state), 300)
    # a list with half the slots it needs overflows at the first update
    import dataclasses

    tight = dataclasses.replace(neighbors.default_settings(sc.static), capacity_multiplier=0.5)
    small = Simulator(sc.static, sc.params, dt, settings=tight)
    sparse = small.allocate(sc.state)
    assert sparse.idx.shape[1] < nb_ref.idx.shape[1]
    assert bool(sparse.update(sc.state.particles.r).did_buffer_overflow)
    out, nb, info = small.advance(sc.state, sparse, 300)
    assert info["n_reallocations"] >= 1
    assert not bool(nb.did_buffer_overflow)
    np.testing.assert_allclose(np.asarray(out.particles.r), np.asarray(ref.particles.r), rtol=0, atol=1e-6)
    np.testing.assert_allclose(np.asarray(out.particles.v), np.asarray(ref.particles.v), rtol=0, atol=1e-5)


def _poiseuille_rollout(n_steps):
    sc = scenes.poiseuille(dim=2, n=10, n_periodic=8, dtype="float64")
    dt = time_step_limits(sc.state, sc.params, sc.static)["dt"]
    nbr_fn = neighbors.make_neighbor_fn(sc.static, neighbors.default_settings(sc.static))
    nbrs = neighbors.allocate(nbr_fn, sc.state.particles.r, extra_capacity=8)
    rollout = make_rollout(sc.static, n_steps)

    def observable(params):
        state, _, overflow = rollout(sc.state, nbrs, params, dt)
        return jnp.mean(state.particles.v[: sc.static.n_fluid, 0]), overflow

    return sc, observable


def test_grad_viscosity_matches_finite_differences(x64):
    sc, obs = _poiseuille_rollout(120)
    f = lambda nu: obs(sc.params._replace(nu=nu))[0]
    nu0 = sc.params.nu
    (val, overflow) = obs(sc.params)
    assert not bool(overflow)
    g = float(jax.jit(jax.grad(f))(nu0))
    eps = 1e-4 * float(nu0)
    fd = (float(f(nu0 + eps)) - float(f(nu0 - eps))) / (2 * eps)
    assert g != 0.0
    assert abs(g - fd) / abs(fd) < 1e-4, (g, fd)


def test_vmap_over_viscosity_equals_separate_runs():
    sc = scenes.poiseuille(dim=2, n=10, n_periodic=8)
    dt = time_step_limits(sc.state, sc.params, sc.static)["dt"]
    nbr_fn = neighbors.make_neighbor_fn(sc.static, neighbors.default_settings(sc.static))
    nbrs = neighbors.allocate(nbr_fn, sc.state.particles.r, extra_capacity=8)
    rollout = jax.jit(make_rollout(sc.static, 100))
    nus = jnp.asarray([1e-6, 2e-6], jnp.float32)
    batched = jax.vmap(lambda nu: rollout(sc.state, nbrs, sc.params._replace(nu=nu), dt)[0].particles.v)(nus)
    for k in range(2):
        single = rollout(sc.state, nbrs, sc.params._replace(nu=nus[k]), dt)[0].particles.v
        np.testing.assert_allclose(np.asarray(batched[k]), np.asarray(single), rtol=1e-5, atol=1e-12)
    assert float(jnp.abs(batched[0] - batched[1]).max()) > 0  # the two viscosities differ


def test_user_dt_above_limit_is_refused():
    sc = scenes.taylor_green(n=16)
    lim = time_step_limits(sc.state, sc.params, sc.static)
    with pytest.raises(ConfigError, match="exceeds the stable step"):
        choose_dt(lim, 2 * lim["dt"])
    assert choose_dt(lim, 2 * lim["dt"], force=True) == 2 * lim["dt"]
    assert choose_dt(lim) == lim["dt"]


def _sph_volume(state, nf):
    P = state.particles
    return float(np.sum(np.asarray(P.mass[:nf], np.float64) / np.asarray(P.rho[:nf], np.float64)))


def test_conserve_volume_rescales_all_densities_by_one_factor(x64):
    """fluid.conserve_volume: sum m / rho comes back to its old value, and every density is
    changed by the same relative amount (so the local pressure differences are not reshaped)."""

    rng = np.random.default_rng(3)
    mass = jnp.asarray(rng.uniform(0.5, 1.5, 500))
    rho_old = jnp.asarray(rng.uniform(0.98, 1.02, 500))
    rho_new = rho_old * (1.0 + jnp.asarray(rng.normal(2e-4, 1e-4, 500)))  # a net compression
    out = conserve_volume(rho_old, rho_new, mass)
    v_old, v_new, v_out = (float(jnp.sum(mass / r)) for r in (rho_old, rho_new, out))
    assert abs(v_new / v_old - 1) > 1e-4  # the input really changed the volume
    assert abs(v_out / v_old - 1) < 1e-13
    ratio = np.asarray(out / rho_new)
    assert np.ptp(ratio) < 1e-14 and abs(ratio[0] - v_new / v_old) < 1e-12


def test_conserve_volume_holds_the_volume_of_a_periodic_fluid(x64):
    """A periodic box (nothing enters or leaves) stirred by a random field, float64, 300 steps:
    plain continuity lets sum m / rho fall by 0.55 % (mean density +0.86 % after 100 steps, from
    the start's acoustic transient); with Static.conserve_volume it stays at its start to
    round-off. The flow is not the same particle by particle (a uniform pressure offset exerts a
    force on a disordered particle set), but it decays alike: kinetic energy within 10 % of the
    plain run's after 300 steps (measured 2 %), both below a tenth of the start's."""
    import dataclasses

    sc = scenes.periodic_box(dim=2, n=24, re=50.0, dtype="float64")
    dt = time_step_limits(sc.state, sc.params, sc.static)["dt"]
    nf, runs = sc.static.n_fluid, {}
    for on in (False, True):
        static = dataclasses.replace(sc.static, conserve_volume=on)
        sim = Simulator(static, sc.params, dt)
        runs[on], _, _ = sim.advance(sc.state, sim.allocate(sc.state), 300)
    v0 = _sph_volume(sc.state, nf)
    plain, held = (abs(_sph_volume(runs[on], nf) / v0 - 1) for on in (False, True))
    assert plain > 1e-3, plain
    assert held < 1e-12, held
    ke = {k: float(np.sum(np.asarray(s.particles.mass) * np.sum(np.asarray(s.particles.v) ** 2, -1)))
          for k, s in [("start", sc.state), *runs.items()]}
    assert abs(ke[True] / ke[False] - 1) < 0.10, ke
    assert max(ke[True], ke[False]) < 0.1 * ke["start"], ke
