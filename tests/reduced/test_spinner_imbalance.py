"""Spinner imbalance I = (N+ - N-)/(N+ + N-) of the reduced 2D spinners (fig3).

The ensemble mean of I vanishes by mirror symmetry (y -> -y maps clockwise onto
counter-clockwise spinning; the field is along x). Here: the model keeps that symmetry exactly,
and the mechanism that makes a single run's time mean converge slowly -- touching spinners
lock to co-rotation, so a cluster spins as one, and I counts clusters rather than particles
(experiments/spinners/spinner_imbalance.py measures it).
"""

import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.analysis import observables as obs
from jaxsph import reduced as R


def _mean_spin(tr, fpp, n):
    return np.asarray(tr.spin).reshape(-1, fpp, n).mean(axis=1)


def test_spinner_dynamics_is_mirror_symmetric(x64):
    """Mirroring the start (y -> -y, moment angle phi -> -phi) mirrors the run: every spin
    changes sign and the velocities' y components too, so I(t) -> -I(t). (Spinners are chaotic,
    so the check is over 3 periods, float64, before round-off has grown.)"""
    n, fpp, f = 24, 8, 50.0
    s0, p, st = R.spinners_scene(n, f=f, n_periods=3, steps_per_period=320, record_every=40, seed=3,
                                 dtype=jnp.float64)
    mirror = s0._replace(r=s0.r * jnp.array([1.0, -1.0]), phi=-s0.phi)
    _, tr = R.simulate_jit(s0, p, st)
    _, trm = R.simulate_jit(mirror, p, st)
    w = 2 * math.pi * f
    spin, spin_m = np.asarray(tr.spin), np.asarray(trm.spin)
    assert np.mean(np.abs(spin)) > 0.05 * w  # something happens (the moments turn)
    np.testing.assert_allclose(spin_m, -spin, atol=1e-6 * w)
    np.testing.assert_allclose(np.asarray(trm.v), np.asarray(tr.v) * np.array([1.0, -1.0]), atol=1e-9)
    om, om_m = _mean_spin(tr, fpp, n), _mean_spin(trm, fpp, n)
    thr = 0.01 * w
    i, i_m = (np.asarray(obs.spinner_imbalance(x, threshold=thr)) for x in (om, om_m))
    np.testing.assert_allclose(i_m, -i, atol=1e-12)


def test_touching_spinners_lock_to_co_rotation():
    """Two spinners started at contact spinning in opposite senses (50 Hz, 25 Oe, random bond
    and moment angles) end up co-rotating at one turn per period, or fly apart; none keeps
    counter-rotating (measured: 15 of 16 starts co-rotate after 60 periods, 1 separates;
    started co-rotating, 16 of 16 co-rotate, half of them having swapped sense;
    ``experiments/spinners/spinner_imbalance.py pair``). The 6 starts here (30 periods): all 6 stay bound
    (centres 1.01 x 2a apart) and co-rotate at 0.9999 turns per period; the assertion
    allows one of them to fly apart, as 1 of the benchmark's 16 did."""
    f, periods, n_start, fpp = 50.0, 30, 6, 8
    s0, p, st = R.spinners_scene(2, f=f, n_periods=periods, steps_per_period=320, record_every=40, seed=0)
    a, w = float(p.radius), 2 * math.pi * f
    rng = np.random.default_rng(7)
    dt = s0.r.dtype

    def one(bond, phi):
        e = jnp.stack([jnp.cos(bond), jnp.sin(bond)])
        s = s0._replace(r=(jnp.stack([-e, e]) * 1.05 * a).astype(dt), phi=phi.astype(dt),
                        omega=jnp.array([w, -w], dt))
        tr = R.simulate(s, p, st)[1]
        return tr.spin, tr.r[-1]

    spin, r_end = jax.jit(jax.vmap(one))(jnp.asarray(rng.uniform(0, math.pi, n_start), dt),
                                        jnp.asarray(rng.uniform(0, 2 * math.pi, (n_start, 2)), dt))
    om = np.asarray(spin).reshape(n_start, periods, fpp, 2).mean(axis=2)[:, -periods // 3:].mean(axis=1) / w
    dist = np.linalg.norm(np.asarray(r_end[:, 1] - r_end[:, 0]), axis=-1) / (2 * a)
    bound = dist < 1.25
    assert bound.sum() >= n_start - 1, dist
    # every bound pair co-rotates at one turn per period
    np.testing.assert_allclose(np.abs(om[bound]), 1.0, atol=0.05)
    assert np.all(np.sign(om[bound, 0]) == np.sign(om[bound, 1]))
