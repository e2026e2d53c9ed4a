"""Heading alignment of reduced rollers (reduced.roller_heading_rate, the reduced.HeadingAlignment term).

The turning rate against hand-computed values for a pair and for a roller in the trap, the
sign conventions (a roller turns toward its neighbour's rolling and toward the lens force),
that the option is off by default and zero strengths reproduce the model, differentiability
and vmap, and the config plumbing. Float64 unless stated. The 4x4 phase order it gives is
tests/workflows/test_sweep.py::test_rollers_phase_order_heading_4x4.
"""

import dataclasses
import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import reduced as R
from jaxsph import sweep as S
from jaxsph.errors import ConfigError

A = 60e-6
Z = jnp.array([0.0, 0.0, 1.0])
HEADING_CFG = os.path.join(os.path.dirname(__file__), "..", "..", "calibrate", "sweep_rollers_heading.toml")


@pytest.fixture(autouse=True)
def _float64(x64):
    yield


def _params(align, selfalign, kappa):
    _, p, _ = R.rollers_scene(n=2, dtype=jnp.float64)
    return p._replace(kappa=jnp.asarray(kappa, jnp.float64),
                      terms=(R.heading_alignment(align, selfalign, dtype=jnp.float64),))


def _rate(r, vbar, p):
    (term,) = p.terms
    return R.roller_heading_rate(r, vbar, p, term.align, term.selfalign)


def test_pair_turns_toward_each_others_rolling():
    """Roller 0 rolls along +x at V, roller 1 (4 a away along y) along +y at 2 V: roller 0
    turns counter-clockwise at c_a (2a/4a)^3 (2 V)/a, roller 1 clockwise at c_a (1/8) V/a."""
    v = 1e-3
    p = _params(align=0.7, selfalign=0.0, kappa=0.0)
    r = jnp.asarray([[0.0, 0.0], [0.0, 4 * A]])
    vbar = jnp.asarray([[v, 0.0], [0.0, 2 * v]])
    rate = np.asarray(_rate(r, vbar, p))
    np.testing.assert_allclose(rate, [0.7 * 2 * v / (8 * A), -0.7 * v / (8 * A)], rtol=1e-12)
    # parallel rolling: no turn; beyond HEADING_RANGE: no turn
    np.testing.assert_allclose(_rate(r, jnp.asarray([[v, 0.0], [3 * v, 0.0]]), p), 0.0, atol=1e-12)
    far = jnp.asarray([[0.0, 0.0], [0.0, (R.HEADING_RANGE + 0.5) * A]])
    np.testing.assert_allclose(_rate(far, vbar, p), 0.0, atol=0)
    # a roller at rest (vbar = 0) neither turns nor turns the others (finite, no NaN)
    rest = jnp.asarray([[v, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(_rate(r, rest, p), 0.0, atol=1e-12)


def test_trap_turns_the_heading_toward_the_lens_force():
    """A roller at (R, 0) rolling tangentially (+y) in the trap U = kappa r^2 turns toward the
    force -2 kappa R x, i.e. counter-clockwise, at c_s 2 kappa R/(alpha_t a); rolling straight
    outward (+x) or inward it does not turn."""
    kappa, rr = 2e-6, 1e-3
    p = _params(align=0.0, selfalign=1.3, kappa=kappa)
    r = jnp.asarray([[rr, 0.0], [-0.5, 0.0]])  # the second roller far away (no pair term anyway)
    rate = np.asarray(_rate(r, jnp.asarray([[0.0, 2e-3], [0.0, 0.0]]), p))
    np.testing.assert_allclose(rate[0], 1.3 * 2 * kappa * rr / (float(p.alpha_t) * A), rtol=1e-12)
    for vb in ([2e-3, 0.0], [-2e-3, 0.0]):
        out = _rate(r, jnp.asarray([vb, [0.0, 0.0]]), p)
        assert abs(float(out[0])) < 1e-12 * abs(rate[0])


def test_turn_about_z_rotates_the_rolling_direction():
    """Turning u and Omega about z by psi turns the rolling direction Omega x z by psi and keeps
    the vertical components and the lengths."""
    rng = np.random.default_rng(0)
    om = jnp.asarray(rng.normal(size=(5, 3)))
    psi = jnp.asarray(rng.uniform(-3, 3, 5))
    out = R.turn_about_z(om, psi)
    np.testing.assert_allclose(np.asarray(out[:, 2]), np.asarray(om[:, 2]), rtol=0, atol=0)
    np.testing.assert_allclose(np.linalg.norm(out, axis=1), np.linalg.norm(om, axis=1), rtol=1e-13)
    roll0, roll1 = jnp.cross(om, Z)[:, :2], jnp.cross(out, Z)[:, :2]
    ang = np.arctan2(roll1[:, 1], roll1[:, 0]) - np.arctan2(roll0[:, 1], roll0[:, 0])
    np.testing.assert_allclose(np.angle(np.exp(1j * (ang - np.asarray(psi)))), 0.0, atol=1e-12)


def test_off_by_default_and_zero_strengths_reproduce_the_model():
    """The scene has no terms (and no vbar); the term with zero strengths gives the same
    trajectory to round-off; vbar starts at zero and becomes the period-averaged rolling velocity."""
    s0, p, st = R.rollers_scene(n=12, f=40.0, h0_oe=50.0, n_periods=2, steps_per_period=20, n_sub=8,
                                dtype=jnp.float64)
    assert p.terms == () and s0.vbar is None
    base, _ = R.simulate_jit(s0, p, st)
    on, _ = R.simulate_jit(s0, p._replace(terms=(R.heading_alignment(0.0, 0.0, dtype=jnp.float64),)), st)
    np.testing.assert_allclose(np.asarray(on.r), np.asarray(base.r), rtol=1e-12, atol=0)
    np.testing.assert_allclose(np.asarray(on.u), np.asarray(base.u), rtol=0, atol=1e-12)
    assert on.vbar.shape == (12, 2) and np.all(np.isfinite(np.asarray(on.vbar)))
    assert float(jnp.max(jnp.abs(on.vbar))) > 0


def test_heading_alignment_is_differentiable_and_vmappable():
    """d loss/d align and d loss/d selfalign by reverse mode match central differences (8 rollers,
    one field period at the heading config's effective inertia and drag), and a vmap over the
    strengths equals the loop."""
    s0, p, st = R.rollers_scene(n=8, f=60.0, h0_oe=50.0, n_periods=1, steps_per_period=40, n_sub=10,
                                disc_radius=8 * A, kappa=2e-6, dtype=jnp.float64)
    p = p._replace(inertia=35 * p.inertia, alpha_r=13.3 * p.alpha_r)
    # start rolling: a period-mean rolling velocity and tilted moments, so both terms act
    rng = np.random.default_rng(3)
    s0 = s0._replace(vbar=jnp.asarray(rng.normal(size=(8, 2)) * 2e-3), u=jnp.asarray(
        rng.normal(size=(8, 3)) * [1, 1, 0.3] + [0, 0, 1]) / 1.2)
    s0 = s0._replace(u=s0.u / jnp.linalg.norm(s0.u, axis=1, keepdims=True))

    def loss(c):
        fin, _ = R.simulate(s0, p._replace(terms=(R.HeadingAlignment(align=c[0], selfalign=c[1]),)), st)
        return jnp.sum(fin.u[:, :2] ** 2) + jnp.sum((fin.r - s0.r) ** 2) / A**2

    c0 = jnp.asarray([1.0, 1.0])
    g = np.asarray(jax.jit(jax.grad(loss))(c0))
    eps = 1e-4
    pts = jnp.asarray([[1 + eps, 1.0], [1 - eps, 1.0], [1.0, 1 + eps], [1.0, 1 - eps]])
    vm = np.asarray(jax.jit(jax.vmap(loss))(pts))
    fd = np.array([vm[0] - vm[1], vm[2] - vm[3]]) / (2 * eps)
    assert np.all(np.abs(fd) > 1e-8), fd
    np.testing.assert_allclose(g, fd, rtol=1e-5)
    one = jax.jit(loss)
    np.testing.assert_allclose(vm, [float(one(c)) for c in pts], rtol=1e-12)


def test_self_alignment_keeps_a_lone_roller_from_stalling_at_the_trap_rim():
    """A lone roller started rolling along x in the trap (heading config: I x 35, alpha_r x 13.3,
    60 Hz, 50 Oe, no noise). Without the self-alignment nothing turns its heading: it climbs the
    trap to where the force balances its rolling, r = V alpha_t/(2 kappa) (V its free rolling
    speed), and stays there (speed over the last 100 periods < 0.2 V). With it, the lens force
    turns the heading back: it keeps rolling (> 0.8 V) and stays well inside (mean radius < 0.5
    of the rim's). Float32, as the sweep."""
    with jax.enable_x64(False):
        s0, p, st = R.rollers_scene(n=1, f=60.0, h0_oe=50.0, n_periods=200, steps_per_period=40, n_sub=8,
                                    noise=0.0, seed=0)
        p = p._replace(inertia=35 * p.inertia, alpha_r=13.3 * p.alpha_r)
        st = dataclasses.replace(st, record_every=40)
        # moment tilted in the x-z plane: it rocks in that plane and rolls along +-x, started off
        # the x axis (on it, the trap force lies along the heading and cannot turn it)
        s0 = s0._replace(r=jnp.asarray([[0.0, 3 * A]]), u=jnp.asarray([[math.sin(0.3), 0.0, math.cos(0.3)]]))
        out = {}
        for c_s in (0.0, 1.0):
            _, tr = R.simulate_jit(s0, p._replace(terms=(R.heading_alignment(0.0, c_s, dtype=p.f.dtype),)), st)
            r, v = np.asarray(tr.r[-100:, 0]), np.asarray(tr.v[-100:, 0])
            out[c_s] = dict(speed=float(np.mean(np.linalg.norm(v, axis=1))),
                            radius=float(np.mean(np.linalg.norm(r, axis=1))))
        free = out[1.0]["speed"]
        rim = free * float(p.alpha_t) / (2 * float(p.kappa))
    assert free > 1e-3, out  # rolling at > 1 mm/s
    assert out[0.0]["speed"] < 0.2 * free, out
    assert 0.8 * rim < out[0.0]["radius"] < 1.2 * rim, (out, rim)
    assert out[1.0]["radius"] < 0.5 * rim, (out, rim)


def test_config_errors():
    """Negative strengths, spinners with the term, and a spinners sweep config with align are
    one-line ConfigErrors; the heading config adds the term (and the heading noise) for rollers."""
    with pytest.raises(ConfigError, match="align"):
        R.heading_alignment(align=-1.0)
    with pytest.raises(ConfigError, match="selfalign"):
        R.heading_alignment(align=1.0, selfalign=float("nan"))
    s0, p, st = R.spinners_scene(2, n_periods=1, steps_per_period=10)
    with pytest.raises(ConfigError, match="rollers terms"):
        R.simulate(s0, p._replace(terms=(R.heading_alignment(1.0),)), st)
    with pytest.raises(ConfigError, match="selfalign"):
        S.config_from_dict({"params": {"selfalign": -0.5}})
    cfg = S.load_config(HEADING_CFG)
    small = dataclasses.replace(cfg, n=4, n_periods=2, window_periods=1, f=(40.0,), H0=(50.0,))
    _, p, st = S.build_model(small)
    (term,) = [t for t in p.terms if isinstance(t, R.HeadingAlignment)]
    assert float(term.align) == cfg.align > 0 and float(term.selfalign) == cfg.selfalign > 0
    (noise,) = [t for t in p.terms if isinstance(t, R.HeadingNoise)]
    assert float(noise.strength) == pytest.approx(cfg.noise) and cfg.noise > 0
    assert float(p.noise) == 0.0 and not st.rotational_noise  # the noise is the term's, about z only
    with pytest.raises(ConfigError, match="align"):
        S.build_model(dataclasses.replace(small, kind="spinners", noise_mode="isotropic"))
