"""Reduced (drag-equivalent) model: kinematics, signs, gradients, vmap (see reduced.py)."""

import inspect
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import reduced as R
from jaxsph.errors import ConfigError


def _single_roller(omega0, *, b0=0.0, alpha_s=0.3, inertia_scale=1.0, **kw):
    s0, p, st = R.rollers_scene(n=1, f=40.0, h0_oe=0.0, n_periods=4, steps_per_period=20, n_sub=4, kappa=0.0, **kw)
    p = p._replace(b0=jnp.asarray(b0, p.b0.dtype), alpha_s=jnp.asarray(alpha_s, p.b0.dtype),
                   inertia=p.inertia * inertia_scale)
    s0 = s0._replace(r=jnp.zeros((1, 2)), u=jnp.array([[1.0, 0.0, 0.0]]),
                     omega=jnp.asarray([omega0], s0.omega.dtype))
    return s0, p, st


def test_alpha_s_sets_rolling_speed_and_sign(x64):
    """A roller spinning at Omega about +y (no field, negligible drag decay) rolls towards +x
    at alpha_s a |Omega| (no-slip contact point at the bottom: V = a Omega x z)."""
    w = 2 * math.pi * 40.0
    for alpha_s in (0.25, 0.5):
        s0, p, st = _single_roller([0.0, w, 0.0], alpha_s=alpha_s, inertia_scale=1e12)
        _, tr = R.simulate_jit(s0, p, st)
        v = np.asarray(tr.v[-1, 0])
        np.testing.assert_allclose(v, [alpha_s * 60e-6 * w, 0.0], rtol=1e-6, atol=1e-12)
    # rotating about +x rolls towards -y
    s0, p, st = _single_roller([w, 0.0, 0.0], inertia_scale=1e12)
    _, tr = R.simulate_jit(s0, p, st)
    np.testing.assert_allclose(np.asarray(tr.v[-1, 0]), [0.0, -0.3 * 60e-6 * w], rtol=1e-6, atol=1e-12)


def test_rotation_decays_with_alpha_r_over_inertia(x64):
    w = 100.0
    s0, p, st = _single_roller([0.0, w, 0.0])
    fin, _ = R.simulate_jit(s0, p, st)
    t = float(fin.t)
    expected = w * math.exp(-float(p.alpha_r / p.inertia) * t)
    assert float(fin.omega[0, 1]) == pytest.approx(expected, rel=1e-9)  # exponential Euler is exact here


def test_moment_turns_towards_static_field(x64):
    """Sign test: with a static vertical field (f tiny) a tilted moment relaxes onto +z."""
    s0, p, st = R.rollers_scene(n=1, f=1e-3, h0_oe=10.0, n_periods=1, steps_per_period=2000, n_sub=10)
    # field = b0 sin(2 pi f t) ~ b0 (2 pi f t): make it static by shifting time to a quarter period
    s0 = s0._replace(u=jnp.array([[math.sin(1.0), 0.0, math.cos(1.0)]]), t=jnp.asarray(0.25 / 1e-3))
    st = R.ReducedStatic(kind="rollers", n=1, n_steps=400, dt=1e-5, n_sub=10, record_every=400)
    fin, _ = R.simulate_jit(s0, p, st)
    assert float(fin.u[0, 2]) > 0.999


def test_overdamped_roller_does_not_roll(x64):
    """Overdamped limit: ln tan(theta/2) is periodic, the moment rocks back and forth and the
    net displacement over whole periods vanishes -- why inertia is kept by default. The
    explicit torque breaks exact periodicity at O(k h) (k = m B0/alpha_r, here k h ~ 0.02), a
    residual drift that decays; tolerance: 1 % of the rolling speed alpha_s a omega."""
    s0, p, st = R.rollers_scene(n=1, f=40.0, h0_oe=5.0, n_periods=6, steps_per_period=40, n_sub=20, kappa=0.0)
    st = R.ReducedStatic(kind="rollers", n=1, n_steps=st.n_steps, steps_per_period=40, n_sub=20,
                         record_every=40, overdamped=True)
    s0 = s0._replace(u=jnp.array([[math.sin(0.5), 0.0, math.cos(0.5)]]), r=jnp.zeros((1, 2)))
    _, tr = R.simulate_jit(s0, p, st)
    v_roll = 0.3 * 60e-6 * 2 * math.pi * 40.0
    speed = np.linalg.norm(np.asarray(tr.v[3:, 0]), axis=-1)
    assert speed.max() < 1e-2 * v_roll
    # ... while within a period it does move: in the first half period the moment turns from
    # theta = 0.5 onto the field axis, a roll of alpha_s a 0.5 (rocking, not rolling)
    s_half = R.ReducedStatic(kind="rollers", n=1, n_steps=20, steps_per_period=40, n_sub=20, overdamped=True)
    _, tr_half = R.simulate_jit(s0, p, s_half)
    assert np.linalg.norm(np.asarray(tr_half.r[-1, 0])) == pytest.approx(0.3 * 60e-6 * 0.5, rel=1e-3)


def _small_system(seed=0):
    s0, p, st = R.rollers_scene(n=4, f=40.0, h0_oe=20.0, n_periods=2, steps_per_period=20, n_sub=4,
                                disc_radius=400e-6, seed=seed, record_every=10)
    return s0, p, st


def _loss(params, s0, st):
    _, tr = R.simulate(s0, params, st)
    r_mean, v_mean = R.window_average(tr, 2)
    return jnp.sum(r_mean[:, 0] * 1e3) + jnp.sum(v_mean * jnp.array([1.0, 2.0]) * 1e3)


_grad_loss = jax.jit(jax.grad(_loss), static_argnums=2)


def test_gradient_matches_finite_differences(x64):
    s0, p, st = _small_system()
    g = _grad_loss(p, s0, st)
    loss = jax.jit(_loss, static_argnums=2)
    for name in ("alpha_s", "alpha_t", "alpha_r"):
        x = getattr(p, name)
        hstep = 1e-5 * x
        lp = loss(p._replace(**{name: x + hstep}), s0, st)
        lm = loss(p._replace(**{name: x - hstep}), s0, st)
        fd = float((lp - lm) / (2 * hstep))
        ad = float(getattr(g, name))
        assert abs(ad) > 0, name
        assert ad == pytest.approx(fd, rel=1e-3), name


def test_checkpointed_gradient_equals_plain(x64):
    s0, p, st = _small_system()
    st_ck = R.ReducedStatic(**{**st.__dict__, "checkpoint": True})
    g1 = _grad_loss(p, s0, st)
    g2 = _grad_loss(p, s0, st_ck)
    for a, b in zip(jax.tree_util.tree_leaves(g1), jax.tree_util.tree_leaves(g2), strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=0)


def _stack(ps):
    return jax.tree_util.tree_map(lambda *x: jnp.stack(x), *ps)


def test_vmap_over_params_equals_separate_runs():
    s0, p, st = _small_system()
    p2 = p._replace(f=p.f * 1.5, alpha_s=p.alpha_s * 0.8)
    run = jax.jit(R.simulate, static_argnums=2)
    batched = jax.jit(jax.vmap(R.simulate, in_axes=(None, 0, None)), static_argnums=2)(s0, _stack([p, p2]), st)
    for k, pk in enumerate((p, p2)):
        single = run(s0, pk, st)
        for a, b in zip(jax.tree_util.tree_leaves(single), jax.tree_util.tree_leaves(batched)):
            np.testing.assert_allclose(np.asarray(a, float), np.asarray(b[k], float), rtol=2e-4,
                                       atol=1e-6 * float(np.abs(np.asarray(a, float)).max() + 1e-30))


def test_grad_of_vmapped_loss_equals_per_member_grads(x64):
    s0, p, st = _small_system()
    p2 = p._replace(f=p.f * 1.25, alpha_t=p.alpha_t * 2.0)
    pb = _stack([p, p2])
    g_b = jax.jit(jax.grad(lambda q: jnp.sum(jax.vmap(_loss, in_axes=(0, None, None))(q, s0, st))))(pb)
    for k, pk in enumerate((p, p2)):
        gk = _grad_loss(pk, s0, st)
        for a, b in zip(jax.tree_util.tree_leaves(gk), jax.tree_util.tree_leaves(g_b), strict=True):
            np.testing.assert_allclose(np.asarray(b[k]), np.asarray(a), rtol=1e-9, atol=0)


def test_default_scene_stays_finite_and_apart():
    s0, p, st = R.rollers_scene(n=40, f=40.0, h0_oe=50.0, n_periods=5, seed=3)
    fin, tr = R.simulate_jit(s0, p, st)
    r = np.asarray(fin.r)
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(np.asarray(tr.v)))
    d = np.linalg.norm(r[:, None] - r[None], axis=-1) + np.eye(len(r))
    assert d.min() > 1.5 * 60e-6  # steric keeps centres apart (contact = 2a = 120 um)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(fin.u), axis=-1), 1.0, rtol=1e-5)


def test_spinner_moment_follows_in_plane_field_axis():
    """A lone overdamped spinner in a slow in-plane AC field aligns with +-x (sign test)."""
    s0, p, _ = R.spinners_scene(n=1, f=5.0, h0_oe=25.0)
    st = R.ReducedStatic(kind="spinners", n=1, n_steps=50, steps_per_period=200, n_sub=20,
                         record_every=50, overdamped=True)  # a quarter period: field along +x
    s0 = s0._replace(phi=jnp.array([1.2]))
    fin, tr = R.simulate_jit(s0, p, st)
    assert float(jnp.cos(fin.phi[0])) > 0.999
    assert tr.u.shape == (1, 1, 2) and tr.omega.shape == (1, 1)


def test_spinner_spin_is_the_interval_mean_rotation():
    """traj.spin is the net rotation over each record interval / its duration, so its mean
    over whole periods is the true spin rate. A lone spinner in a uniaxial AC field
    (Table I, 50 Hz, 25 Oe) that keeps turning one way can only lock at one turn per period
    (the drive's mean torque vanishes at any other rate): |period-mean spin| = 2 pi f.
    The instantaneous omega samples (8 per period) do not average to it (the bug this
    replaces: they read ~1.5 x 2 pi f)."""
    f = 50.0
    s0, p, st = R.spinners_scene(1, f=f, h0_oe=25.0, moment_emu=2e-5, n_periods=60, steps_per_period=40,
                                 record_every=5, seed=0)
    fin, tr = R.simulate_jit(s0, p, st)
    spin = np.asarray(tr.spin)[:, 0]
    duration = float(fin.t - s0.t)
    assert np.mean(spin) * duration == pytest.approx(float(fin.phi[0] - s0.phi[0]), rel=1e-4)
    late = spin[len(spin) // 2:]  # whole periods (8 frames each) after the transient
    assert abs(np.mean(late)) / (2 * math.pi * f) == pytest.approx(1.0, abs=0.01)
    sampled = abs(np.mean(np.asarray(tr.omega)[len(spin) // 2:, 0])) / (2 * math.pi * f)
    assert abs(sampled - 1.0) > 0.1  # the aliased estimate is measurably off


def test_spinner_contacts_hold_at_150_hz():
    """48 spinners (2e-5 emu: stiff contacts) at 150 Hz, 25 Oe for 100 periods: centres never come
    closer than 0.8 of contact (2a). The former exponential-Euler step with a per-particle
    implicit drag reached 0.67 of contact by period 40 and NaN in period 85 (seed 0). Measured
    closest approach with the step-grid clock, seeds 0-5: 0.856-0.891 (0.888 for seed 0; the
    summed float32 clock gave 0.916 for seed 0, the same to 1e-6 for seeds 1-5: a chaotic run)."""
    s0, p, st = R.spinners_scene(48, f=150.0, h0_oe=25.0, moment_emu=2e-5, n_periods=100, steps_per_period=40,
                                 record_every=5, seed=0)
    st = R.ReducedStatic(**{**st.__dict__, "n_sub": 16})  # required_n_sub at 50-150 Hz, 25 Oe
    _, tr = R.simulate_jit(s0, p, st)
    r = np.asarray(tr.r)
    assert np.isfinite(r).all()
    d = np.linalg.norm(r[:, :, None] - r[:, None, :], axis=-1) + np.eye(48) * 1e9
    assert d.min() / (2 * float(p.radius)) > 0.8


def test_spinner_field_matrix_matches_the_pair_sum(x64):
    """The pair pass the spinner step uses (moments u = (cos phi, sin phi, 0)): its in-plane field
    matrix equals magnetics.dipole_fields and its forces magnetics' dipole + steric + confinement
    forces of the 2D moments."""
    rng = np.random.default_rng(4)
    s0, p, st = R.spinners_scene(12, seed=4, kappa=1e-6)
    phi = jnp.asarray(rng.uniform(0, 2 * np.pi, 12))
    u = jnp.stack([jnp.cos(phi), jnp.sin(phi)], axis=-1)
    pp = R.pair_pass(s0.r, jnp.concatenate([u, jnp.zeros((12, 1))], axis=-1), p)
    b = R.apply_field(pp.t_xy, pp.w_z, jnp.concatenate([u, jnp.zeros((12, 1))], axis=-1))
    from jaxsph.colloids import magnetics as mag
    np.testing.assert_allclose(np.asarray(b[:, :2]), np.asarray(mag.dipole_fields(s0.r, p.moment * u)), rtol=1e-12)
    f_ref = (mag.dipole_forces(s0.r, p.moment * u) + mag.steric_forces(s0.r, p.moment, p.radius)
             + mag.confinement_forces(s0.r, p.kappa))
    f = R.spinner_forces(s0.r, phi, p, st)
    np.testing.assert_allclose(np.asarray(f), np.asarray(f_ref), rtol=1e-11, atol=1e-12 * float(jnp.max(jnp.abs(f_ref))))


def test_spinner_spin_does_not_depend_on_the_step():
    """48 spinners (2e-5 emu), 50 Hz, 25 Oe, 100 periods: the mean |period-mean spin| is the same at 40 x 16
    and 80 x 8 (steps x sub-steps per period) once the neighbours' field follows the moments
    within a step. With the field frozen over each step it read 1.87 and 1.39 x 2 pi f (and
    0.18 at 160 x 4): the stale field pumped energy into the spins."""
    f, out = 50.0, []
    for spp, n_sub in ((40, 16), (80, 8)):
        s0, p, st = R.spinners_scene(48, f=f, h0_oe=25.0, moment_emu=2e-5, n_periods=100, steps_per_period=spp,
                                     record_every=spp // 8, seed=0)
        st = R.ReducedStatic(**{**st.__dict__, "n_sub": n_sub})
        _, tr = R.simulate_jit(s0, p, st)
        spin = np.asarray(tr.spin).reshape(100, 8, 48).mean(axis=1)[50:] / (2 * math.pi * f)
        out.append(np.abs(spin).mean())
    assert abs(out[0] - out[1]) < 0.05, out
    # and at the default moment (2e-6 emu) they do spin, at ~one turn per period (0.97 measured)
    s0, p, st = R.spinners_scene(48, f=f, h0_oe=25.0, n_periods=100, steps_per_period=40, record_every=5, seed=0)
    _, tr = R.simulate_jit(s0, p, R.ReducedStatic(**{**st.__dict__, "n_sub": 16}))
    spin = np.asarray(tr.spin).reshape(100, 8, 48).mean(axis=1)[50:] / (2 * math.pi * f)
    assert 0.9 < np.abs(spin).mean() < 1.05


def _uniform_flow(r, t):
    return jnp.broadcast_to(jnp.array([1e-3, 0.0], r.dtype), r.shape)


def test_spinner_pair_in_contact_is_advected_by_a_uniform_flow(x64):
    """The contact stiffness acts on relative motion only: a bound head-to-tail pair in a
    uniform flow V = 1 mm/s (no field) moves at V once its inertia has relaxed (M/alpha_t
    ~ 4 ms; 50 ms run), and keeps its separation."""
    s0, p, st = R.spinners_scene(2, f=50.0, h0_oe=0.0, n_periods=2, steps_per_period=100, seed=0)
    a = float(p.radius)
    s0 = s0._replace(r=jnp.array([[0.0, 0.0], [2.0 * a, 0.0]]), phi=jnp.zeros(2))
    st = R.ReducedStatic(**{**st.__dict__, "flow": _uniform_flow, "record_every": 20})
    fin, tr = R.simulate_jit(s0, p, st)
    np.testing.assert_allclose(np.asarray(tr.v[-1]), [[1e-3, 0.0], [1e-3, 0.0]], rtol=0, atol=2e-6)
    sep = float(fin.r[1, 0] - fin.r[0, 0]) / (2 * a)
    assert 0.97 < sep < 1.03


def _converging_flow(r, t):
    return -20.0 * r  # [1/s] x [m]: towards the origin


def test_spinner_pair_at_rest_in_a_converging_flow(x64):
    """Two spinners, head to tail along x (no field), pressed together by the converging flow
    V = -20 r /s come to rest where the contact force balances the drag,
    F = alpha_t V, whatever dt: the gap is the same at dt = 4e-4, 1e-4 and 2.5e-5 s. (Solving
    for v - V instead gave a force (alpha_t + dt k)/alpha_t too large: 16x at 4e-4 s.)"""
    from jaxsph.colloids import magnetics as mag

    gaps = []
    for spp in (25, 100, 400):  # f = 100 Hz: dt = 4e-4, 1e-4, 2.5e-5 s
        s0, p, st = R.spinners_scene(2, f=100.0, h0_oe=0.0, n_periods=40, steps_per_period=spp, seed=0)
        a = float(p.radius)
        s0 = s0._replace(r=jnp.array([[-1.05 * a, 0.0], [1.05 * a, 0.0]]), phi=jnp.zeros(2))
        st = R.ReducedStatic(**{**st.__dict__, "flow": _converging_flow, "record_every": spp})
        fin, tr = R.simulate_jit(s0, p, st)
        sep = float(jnp.linalg.norm(fin.r[1] - fin.r[0]))
        m = p.moment * jnp.stack([jnp.cos(fin.phi), jnp.sin(fin.phi)], axis=-1)
        f_contact = np.asarray(mag.dipole_forces(fin.r, m) + mag.steric_forces(fin.r, p.moment, p.radius))
        drag = float(p.alpha_t) * np.asarray(_converging_flow(fin.r, 0.0))
        np.testing.assert_allclose(f_contact, -drag, rtol=2e-3, atol=1e-3 * np.abs(drag).max())  # F + alpha_t V = 0
        assert np.abs(np.asarray(tr.v[-1])).max() < 1e-6
        gaps.append(sep / (2 * a))
    assert max(gaps) - min(gaps) < 1e-4, gaps


def _head_on_restitution(spp, lubrication=True):
    """Two default-scene spinners (no field) with antiparallel moments side by side (attracting,
    torque-free), released at rest 3 a apart along x: rebound/approach relative speed."""
    s0, p, st = R.spinners_scene(2, f=50.0, h0_oe=0.0, n_periods=1, steps_per_period=spp, record_every=1, seed=0,
                                 lubrication=lubrication)
    a = float(p.radius)
    s0 = s0._replace(r=jnp.array([[-1.5 * a, 0.0], [1.5 * a, 0.0]]), phi=jnp.array([0.5 * math.pi, -0.5 * math.pi]))
    _, tr = R.simulate_jit(s0, p, st)
    v_rel = np.asarray(tr.v[:, 1, 0] - tr.v[:, 0, 0])  # < 0 approaching
    sep = np.asarray(tr.r[:, 1, 0] - tr.r[:, 0, 0])
    k = int(np.argmin(sep))
    assert 0 < k < len(sep) - 1 and sep[-1] > sep[k]  # they collided within the period and came apart
    return v_rel[k:].max() / -v_rel[:k].min()


def test_spinner_collision_restitution_is_resolved(x64):
    """Contacts are underdamped (M/alpha_t = 4 ms against a steric contact period of a few ms), so
    how much speed a collision keeps must not depend on dt: at the scene's default resolution
    the rebound/approach speed of a head-on collision is within 5 % of a 16x finer run, with
    and without the squeeze-film drag. Without it (bulk drag the only loss) the converged
    rebound is 0.81; the linearly implicit Euler translation used before kept 0.15 / 0.46 /
    0.60 of it at 40 / 160 / 320 steps per period, i.e. it failed this by 25 % at 320 and by
    80 % at the old default 40; the spinners' translational speed followed it (see
    spinners_scene)."""
    spp = inspect.signature(R.spinners_scene).parameters["steps_per_period"].default
    e, e_ref = _head_on_restitution(spp, lubrication=False), _head_on_restitution(16 * spp, lubrication=False)
    assert 0.5 < e_ref < 1.0  # a real rebound, and no energy gained at contact
    assert abs(e - e_ref) < 0.05 * e_ref, (e, e_ref)
    e_lub, e_lub_ref = _head_on_restitution(spp), _head_on_restitution(16 * spp)
    assert abs(e_lub - e_lub_ref) < 0.05 * e_lub_ref, (e_lub, e_lub_ref)


def test_spinner_lubrication_damps_the_rebound(x64):
    """With the squeeze-film drag (the scene's default) a head-on collision in water keeps
    < 0.2 of its approach speed (measured 0.087 at 320 and 5120 steps per period, 0.101 at 40;
    the film stops the pair at a gap of 0.04 a), against ~0.8 with the bulk drag alone (0.78 at
    320, 0.81 at 5120): real colloids at Stokes numbers
    ~ 0.1-1 hardly rebound. A missing term, or one of the wrong sign, fails the first bound."""
    assert 0.0 < _head_on_restitution(320) < 0.2
    assert _head_on_restitution(40) < 0.2
    assert 0.7 < _head_on_restitution(320, lubrication=False) < 0.9


def _lubrication_pair(gap_over_a, v, overdamped=False, flow=None):
    """One step of two spinners with a negligible moment (no magnetic or steric force) a gap
    gap_over_a * a apart along x, velocities v (2, 2) [m/s]."""
    s0, p, st = R.spinners_scene(2, f=50.0, h0_oe=0.0, moment_emu=1e-14, n_periods=1, steps_per_period=320, seed=0)
    a = float(p.radius)
    x = 0.5 * (2.0 + gap_over_a) * a
    s0 = s0._replace(r=jnp.array([[-x, 0.0], [x, 0.0]]), v=jnp.asarray(v), phi=jnp.zeros(2))
    st = R.ReducedStatic(**{**st.__dict__, "n_steps": 1, "record_every": 1, "overdamped": overdamped, "flow": flow})
    return R.spinner_step(s0, p, st), p, float(st.step_size(p.f))


def test_spinner_lubrication_is_the_squeeze_film_drag(x64):
    """The pair drag is zeta = (3/2) pi mu a^2 (1/h - 1/a) along the line of centres, on relative
    motion only, inside the trapezoidal step (forces negligible, gap h = 0.2 a, where the smooth
    floor of the gap is 20 floors away and changes nothing):
    * approaching at w: M dw/dt = -(alpha_t + 2 zeta) w, so one step gives
      w' = w (M/dt - c/2)/(M/dt + c/2) with c = alpha_t + 2 zeta (c = alpha_t without the film);
    * a pair translating rigidly, or sliding past each other (tangential), sees only alpha_t;
    * overdamped in a converging flow: (alpha_t + 2 zeta) w = alpha_t (V_2 - V_1)."""
    u = 1e-3
    fin, p, dt = _lubrication_pair(0.2, [[u, 0.0], [-u, 0.0]])
    a, mu, m, at = float(p.radius), float(p.lubrication), float(p.mass), float(p.alpha_t)
    assert mu == pytest.approx(1e-3)  # the scene's water
    zeta = 1.5 * math.pi * mu * a * a * (1.0 / (0.2 * a) - 1.0 / a)
    c = at + 2.0 * zeta
    w = float(fin.v[1, 0] - fin.v[0, 0])
    assert w == pytest.approx(-2.0 * u * (m / dt - c / 2) / (m / dt + c / 2), rel=1e-6)
    assert zeta > 0.9 * at  # = alpha_t at this gap: a missing term (c = alpha_t) fails the line above
    bulk = (m / dt - at / 2) / (m / dt + at / 2)
    for v in ([[u, 0.3 * u], [u, 0.3 * u]], [[0.0, u], [0.0, -u]]):  # rigid, sliding
        fin, _, _ = _lubrication_pair(0.2, v)
        np.testing.assert_allclose(np.asarray(fin.v), bulk * np.asarray(v), rtol=1e-9, atol=1e-15)
    fin, _, _ = _lubrication_pair(0.2, np.zeros((2, 2)), overdamped=True, flow=_converging_flow)
    x = 1.1 * a
    assert float(fin.v[1, 0] - fin.v[0, 0]) == pytest.approx(at * (-20.0 * 2 * x) / c, rel=1e-6)
    # beyond the cutoff h_c = a the film is off
    fin, _, _ = _lubrication_pair(1.2, [[u, 0.0], [-u, 0.0]])
    assert float(fin.v[1, 0] - fin.v[0, 0]) == pytest.approx(-2.0 * u * bulk, rel=1e-9)


def test_spinner_gradient_matches_finite_differences(x64):
    """d loss/d params through the spinner step (trapezoidal translation, squeeze film, implicit solve) agrees
    with central finite differences: 4 spinners in contact range, 50 Hz, 25 Oe, 2 periods."""
    s0, p, st = R.spinners_scene(4, f=50.0, h0_oe=25.0, n_periods=2, steps_per_period=40, n_sub=4,
                                 disc_radius=200e-6, seed=1, record_every=20)

    def loss(params):
        _, tr = R.simulate(s0, params, st)
        return jnp.sum(tr.r[-1] * jnp.array([1.0, 2.0])) * 1e6 + 1e-3 * jnp.sum(tr.spin[-1])

    g = jax.jit(jax.grad(loss))(p)
    lf = jax.jit(loss)
    for name in ("alpha_t", "mass", "moment", "alpha_r", "lubrication"):
        x = getattr(p, name)
        hstep = 1e-5 * x
        fd = float((lf(p._replace(**{name: x + hstep})) - lf(p._replace(**{name: x - hstep}))) / (2 * hstep))
        ad = float(getattr(g, name))
        assert abs(ad) > 0, name
        assert ad == pytest.approx(fd, rel=1e-4), (name, ad, fd)


def test_spinners_run_with_flow_and_inertia():
    s0, p, st = R.spinners_scene(n=12, n_periods=3, seed=2)
    flow = lambda r, t: jnp.stack([-r[:, 1], r[:, 0]], axis=-1) * 1.0  # solid-body rotation 1 rad/s
    st = R.ReducedStatic(**{**st.__dict__, "flow": flow})
    fin, tr = R.simulate_jit(s0, p, st)
    assert np.all(np.isfinite(np.asarray(fin.r)))


def test_spinners_initial_moments_aligned_along_x():
    """initial_moments="aligned" starts every moment along +x (phi = 0); the positions are those
    of the default random start, whose angles cover the circle."""
    s_rand, _, _ = R.spinners_scene(n=40, seed=3)
    s_al, _, _ = R.spinners_scene(n=40, seed=3, initial_moments="aligned")
    np.testing.assert_allclose(np.cos(np.asarray(s_al.phi)), 1.0, atol=1e-7)
    np.testing.assert_array_equal(np.asarray(s_al.r), np.asarray(s_rand.r))
    c = np.cos(np.asarray(s_rand.phi))
    assert c.min() < -0.9 and c.max() > 0.9


def test_spinners_initial_moments_bad_value_is_config_error():
    with pytest.raises(ConfigError, match="initial_moments"):
        R.spinners_scene(n=4, initial_moments="along_y")


def _spinner_phase(f, seed, start, n=48, periods=100, spp=320, fpp=8):
    """Stated setting of spinners_scene's docstring (0.4e-6 emu, alpha_r = 4 pi mu a^3): mean
    |period-mean spin| / (2 pi f) and <cos 2 phi> over the second half, bond order <cos 2 theta>
    of pairs < 2.5 a and bonds per particle in the last frame."""
    from jaxsph import units
    a = units.um_to_m(45.0)
    s0, p, st = R.spinners_scene(n, f=f, h0_oe=25.0, moment_emu=0.4e-6, alpha_r=4 * math.pi * R.WATER_VISCOSITY * a**3,
                                 n_periods=periods, steps_per_period=spp, record_every=spp // fpp, seed=seed,
                                 initial_moments=start)
    st = R.ReducedStatic(**{**st.__dict__, "n_sub": max(st.n_sub, R.required_n_sub(p, st, f, units.oe_to_tesla(25.0)))})
    _, tr = R.simulate_jit(s0, p, st)
    h = periods // 2
    spin = np.asarray(tr.spin).reshape(periods, fpp, n).mean(axis=1)[h:]
    u = np.asarray(tr.u)[h * fpp:]
    r = np.asarray(tr.r)[-1]
    d = r[None] - r[:, None]
    iu = np.triu_indices(n, 1)
    near = np.linalg.norm(d, axis=-1)[iu] < 2.5 * float(p.radius)
    theta = np.arctan2(d[..., 1][iu][near], d[..., 0][iu][near])
    return dict(spin=float(np.abs(spin).mean() / (2 * math.pi * f)),
                moment_order=float(np.mean(u[..., 0] ** 2 - u[..., 1] ** 2)),
                order=float(np.mean(np.cos(2 * theta))), bonds=float(2 * near.sum() / n))


@pytest.mark.slow
def test_spinners_at_50_hz_and_wires_at_150_hz():
    """At the stated setting (48 spinners, 25 Oe, 100 periods, 320 steps per period,
    moments started along +x). Measured (seeds 0 / 1): 50 Hz spin 1.000 / 1.000, 2.04 / 1.83
    bonds (spinners in clusters); 150 Hz spin 0.000, bond order 0.81 / 0.95, 1.46 / 1.38 bonds,
    <cos 2 phi> = 1.00 (chains along the field). From random moments the 150 Hz chains bind
    side by side to antiparallel ones: order 0.18 (seed 0)."""
    for seed in (0, 1):
        sp = _spinner_phase(50.0, seed, "aligned")
        assert sp["spin"] > 0.95 and sp["bonds"] > 1.5, (seed, sp)
        w = _spinner_phase(150.0, seed, "aligned")
        assert w["spin"] < 0.02 and w["order"] > 0.7 and w["bonds"] > 1.0 and w["moment_order"] > 0.95, (seed, w)
    rnd = _spinner_phase(150.0, 0, "random")
    assert rnd["spin"] < 0.02 and rnd["order"] < 0.5, rnd


@pytest.mark.parametrize("kw, match", [
    (dict(kind="swimmers", n=1, n_steps=10, dt=1e-4), "kind"),
    (dict(kind="rollers", n=1, n_steps=10), "exactly one"),
    (dict(kind="rollers", n=1, n_steps=10, dt=1e-4, steps_per_period=10), "exactly one"),
    (dict(kind="rollers", n=1, n_steps=10, dt=-1.0), "dt"),
    (dict(kind="rollers", n=1, n_steps=10, dt=1e-4, record_every=3), "record_every"),
])
def test_bad_static_is_config_error(kw, match):
    with pytest.raises(ConfigError, match=match):
        R.ReducedStatic(**kw)


def test_bad_terms_are_config_errors():
    """Rollers terms on spinners, a term given twice, an unknown term and negative strengths are
    one-line ConfigErrors."""
    s0, p, st = R.spinners_scene(2, n_periods=1, steps_per_period=10)
    with pytest.raises(ConfigError, match="rollers terms"):
        R.simulate(s0, p._replace(terms=(R.heading_noise(1.0),)), st)
    s0, p, st = R.rollers_scene(2, n_periods=1, steps_per_period=10, n_sub=1)
    with pytest.raises(ConfigError, match="twice"):
        R.simulate(s0, p._replace(terms=(R.heading_noise(1.0), R.heading_noise(2.0))), st)
    with pytest.raises(ConfigError, match="not a reduced-model term"):
        R.simulate(s0, p._replace(terms=(jnp.asarray(1.0),)), st)
    with pytest.raises(ConfigError, match="strength"):
        R.heading_noise(-1.0)


@pytest.mark.parametrize("mode", ["heading", "isotropic"])
def test_heading_noise_turns_the_moment_about_the_wall_normal_only(x64, mode):
    # Non-interacting moments (no field, negligible moment, far apart): heading noise must keep
    # each moment's polar angle and make its azimuth diffuse with variance 2 D t; isotropic
    # noise of the same D changes the polar angle too (the test tells the two apart).
    d_r, n_periods = 4.0, 10
    s0, p, st = R.rollers_scene(n=400, f=40.0, h0_oe=0.0, moment_emu=1e-12, kappa=0.0, noise=d_r,
                                disc_radius=0.05, n_periods=n_periods, steps_per_period=20, n_sub=2)
    if mode == "heading":  # the same D as a HeadingNoise term instead of the isotropic noise
        p = p._replace(noise=jnp.zeros_like(p.noise), terms=(R.heading_noise(d_r, dtype=p.f.dtype),))
        st = R.ReducedStatic(**{**st.__dict__, "rotational_noise": False})
    _, tr = R.simulate_jit(s0, p, st)
    u = np.concatenate([np.asarray(s0.u)[None], np.asarray(tr.u)])  # (K + 1, N, 3), one frame a period
    dz = np.abs(u[-1, :, 2] - u[0, :, 2]).max()
    phi = np.unwrap(np.arctan2(u[..., 1], u[..., 0]), axis=0)
    var = np.var(phi[-1] - phi[0])
    expected = 2.0 * d_r * n_periods / 40.0  # 2 D t, t = 10 periods at 40 Hz
    if mode == "heading":
        assert dz < 1e-9
        assert var == pytest.approx(expected, rel=0.2)  # 400 samples: sampling error ~7 %
    else:
        assert dz > 0.3


def test_bad_params_and_window():
    with pytest.raises(ConfigError, match="alpha_t"):
        R.make_params(alpha_s=0.3, alpha_t=0.0, alpha_r=1.0, f=1.0, b0=0.0, moment=1.0, radius=1.0,
                      mass=1.0, inertia=1.0)
    s0, p, st = _small_system()
    _, tr = R.simulate_jit(s0, p, st)
    with pytest.raises(ConfigError, match="n_last"):
        R.window_average(tr, 99)
    with pytest.raises(ConfigError, match="fit"):
        R.random_disc_positions(50, 100e-6, 120e-6)


def _pusher(u_pair):
    """Roller 0 spins at 2 pi 40 Hz about +y (rolls to +x; huge inertia, no field) towards
    roller 1 resting 4a ahead; one frame per step."""
    w = 2 * math.pi * 40.0
    s0, p, _ = R.rollers_scene(n=2, f=40.0, h0_oe=0.0, n_periods=1, steps_per_period=20, n_sub=4, kappa=0.0)
    p = p._replace(inertia=p.inertia * 1e12)
    s0 = s0._replace(r=jnp.array([[0.0, 0.0], [240e-6, 0.0]]), u=jnp.asarray(u_pair, jnp.float64),
                     omega=jnp.array([[0.0, w, 0.0], [0.0, 0.0, 0.0]]))
    st = R.ReducedStatic(kind="rollers", n=2, n_steps=200, steps_per_period=20, n_sub=4, record_every=1)
    _, tr = R.simulate_jit(s0, p, st)
    return tr, 0.3 * 60e-6 * w


def test_rolling_roller_stops_at_contact_and_pushes(x64):
    """Moments z and x: no in-plane dipole force along the line of centres at first, so only
    the steric force stops the roller. It must stop at contact (2a) and push its neighbour.
    Before the fix the rolling displacement (0.09 a per step here) was added outside the
    linearly implicit force step, which can undo at most ~a/25 per step: the roller rolled
    straight through its neighbour (centre distance down to -17 a) and left it behind."""
    tr, _ = _pusher([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    gap = np.asarray(tr.r[:, 1, 0] - tr.r[:, 0, 0])
    assert np.all(np.isfinite(gap))
    assert 1.9 * 60e-6 < gap.min() < 2.1 * 60e-6
    assert float(tr.r[-1, 1, 0]) > 400e-6  # pushed (it started at 240 um)


def test_pushing_pair_moves_at_half_the_rolling_speed(x64):
    """Vertical moments repel side by side: the roller pushes its neighbour through the
    dipole repulsion and, by force balance with equal drags, both move at alpha_s a omega/2.
    The implicit stiffness acts on relative motion only (a per-particle Jacobi stiffness
    slowed this pair 8x at dt = 1/(20 x 40 Hz))."""
    tr, v_roll = _pusher([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    v = np.asarray(tr.v[-20:, :, 0]).mean(axis=0)
    np.testing.assert_allclose(v, [v_roll / 2, v_roll / 2], rtol=1e-2)


def test_substep_bound_removes_spurious_rolling(x64):
    """A lone roller at 10 Hz, 75 Oe (Table II) rocks without net motion once the sub-step
    resolves the pendulum frequency sqrt(m B/I) (reduced.required_n_sub); with 40 x 10
    sub-steps per period (the sweep default before; sqrt(m b0/I) h = 0.9) it locked into
    spurious rolling at the full speed alpha_s a omega."""
    s0, p, st = R.rollers_scene(n=1, f=10.0, h0_oe=75.0, n_periods=60, steps_per_period=40, n_sub=10, kappa=0.0)
    s0 = s0._replace(r=jnp.zeros((1, 2)), u=jnp.array([[math.sin(0.8), 0.0, math.cos(0.8)]]))
    v_roll = 0.3 * 60e-6 * 2 * math.pi * 10.0

    def speed(n_sub):
        st_n = R.ReducedStatic(**{**st.__dict__, "n_sub": n_sub})
        _, tr = R.simulate_jit(s0, p, st_n)
        return float(np.mean(np.linalg.norm(np.asarray(tr.v[-30:, 0]), axis=-1))) / v_roll

    n_req = R.required_n_sub(p, st, 10.0, p.b0)
    assert n_req >= 40
    assert speed(10) > 0.9  # under-resolved: spurious rolling
    assert speed(n_req) < 0.05 and speed(2 * n_req) < 0.05


def test_resolve_n_sub_keeps_the_derivative_bounded(x64):
    """12 rollers at 40 Hz, 50 Oe, 10 steps a period need 36 sub-steps (rate x h <= 0.25). With 2
    (rate x h = 4.5) the explicit sub-step is unstable: d(sum of x)/d alpha_s after one period is
    4e4 m. Resolved, it is 3e-4 m, within the distance the 12 rollers roll in a period per unit
    alpha_s (12 x 2 pi a = 4.5e-3 m). resolve_n_sub raises 2 to 36 and keeps a sufficient value."""
    def build(n_sub):
        return R.rollers_scene(12, disc_radius=1.2e-3, seed=0, alpha_s=0.42, steps_per_period=10, n_sub=n_sub,
                               n_periods=1, record_every=10, dtype=jnp.float64)

    s0, p, st = build(2)
    assert R.resolve_n_sub(p, st).n_sub == R.required_n_sub(p, st, p.f, p.b0) == 36
    assert R.resolve_n_sub(p, build(40)[2]).n_sub == 40
    bound = 12 * 2 * math.pi * float(p.radius)

    def slope(static):
        x = lambda a: jnp.sum(R.simulate(s0, p._replace(alpha_s=a), static)[1].r[-1, :, 0])
        return abs(float(jax.jacfwd(x)(jnp.float64(0.42))))

    assert slope(st) > 100 * bound
    assert slope(R.resolve_n_sub(p, st)) < bound


def _lone_roller(lam, w_tau, f, n_periods, n_sub):
    """(state0, params, static) of a lone untrapped roller at Lambda = m B0/(I omega^2) and omega
    tau = I omega/alpha_r (Table II moment and drag; I and B0 set from the two numbers), 80 steps
    per period, one frame per period."""
    s0, p, _ = R.rollers_scene(n=1, f=f, h0_oe=50.0, kappa=0.0)
    w = 2 * math.pi * f
    inertia = w_tau * p.alpha_r / w
    p = p._replace(inertia=inertia, b0=lam * inertia * w * w / p.moment)
    st = R.ReducedStatic(kind="rollers", n=1, n_steps=n_periods * 80, steps_per_period=80, n_sub=n_sub, record_every=80)
    assert R.required_n_sub(p, st, f, p.b0) <= n_sub
    return s0, p, st


def _lone_roller_speeds(lam, w_tau, f=40.0, n_periods=80, n_starts=8):
    """v / (alpha_s a omega) of a lone roller (mean over the last 30 periods) from n_starts
    tilted starts, at Lambda and omega tau (``_lone_roller``)."""
    s0, p, st = _lone_roller(lam, w_tau, f, n_periods, n_sub=20)
    w = 2 * math.pi * f
    rng = np.random.default_rng(0)
    th, ph = rng.uniform(0.05, 3.0, n_starts), rng.uniform(0, 2 * np.pi, n_starts)
    us = jnp.stack([jnp.sin(th) * jnp.cos(ph), jnp.sin(th) * jnp.sin(ph), jnp.cos(th)], axis=-1)[:, None, :]

    def one(u):
        _, tr = R.simulate(s0._replace(r=jnp.zeros((1, 2)), u=u), p, st)
        return jnp.mean(jnp.linalg.norm(tr.v[-30:, 0], axis=-1)) / (p.alpha_s * p.radius * w)

    return np.asarray(jax.jit(jax.vmap(one))(us))


def test_lone_roller_rolls_only_when_inertia_matters(x64):
    """Parametric-pendulum physics of a lone roller, I theta'' = -m B0 sin(wt) sin(theta) -
    alpha_r theta': persistent rolling (one turn per period) needs Lambda = m B0/(I w^2) of
    order 1 and w tau >~ 1. Table II particles in water at 40 Hz, 50 Oe have Lambda = 136,
    w tau = 0.54: the moment is pinned to the field axis, flips back and forth and does not
    roll (the reason the 4x4 sweep shows no phase order; see test_sweep.py)."""
    locked = _lone_roller_speeds(lam=2.0, w_tau=2.0)
    assert np.all(locked > 0.95), locked
    s0, p, _ = R.rollers_scene(n=1, f=40.0, h0_oe=50.0)
    w = 2 * math.pi * 40.0
    lam, wt = float(p.moment * p.b0 / (p.inertia * w * w)), float(p.inertia * w / p.alpha_r)
    assert lam == pytest.approx(136.5, rel=1e-2) and wt == pytest.approx(0.537, rel=1e-2)
    table2 = _lone_roller_speeds(lam=lam, w_tau=wt)
    assert np.all(table2 < 0.05), table2


def _pendulum_strobe(lam, w_tau, th0, w0, n_periods, spp=200):
    """Independent reference: RK4 of theta'' = -Lambda sin(s) sin(theta) - theta'/(w tau) in s = w t
    (the lone roller's equation in the plane of its moment), cos(theta) at s = 2 pi k: (periods, starts)."""
    h = 2 * math.pi / spp
    th, w = np.array(th0, float), np.array(w0, float)
    acc = lambda s, th, w: -lam * np.sin(s) * np.sin(th) - w / w_tau
    out = []
    for k in range(n_periods):
        for j in range(spp):
            s = (k * spp + j) * h
            a1 = acc(s, th, w)
            a2 = acc(s + h / 2, th + h / 2 * w, w + h / 2 * a1)
            a3 = acc(s + h / 2, th + h / 2 * (w + h / 2 * a1), w + h / 2 * a2)
            a4 = acc(s + h, th + h * (w + h / 2 * a2), w + h * a3)
            th, w = th + h * (w + h / 6 * (a1 + a2 + a3)), w + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        out.append(np.cos(th))
    return np.array(out)


def _locked_bands(c, width=0.05):
    """Sorted distinct mean cos(theta) (rounded to ``width``) of the phase-locked starts, and the locked fraction."""
    from jaxsph.analysis import observables as obs

    c = c[c.shape[0] // 2:]
    locked = obs.phase_locked(c)
    return sorted(set(np.round(c.mean(0)[locked] / width) * width)), float(locked.mean())


_STROBE_RUNNERS = {}


def _strobe_runner(st):
    """Jitted (s0, params, u starts, omega starts) -> u_z (starts, frames), one compilation per static."""
    if st not in _STROBE_RUNNERS:
        def run(s0, p, us, oms):
            one = lambda u, om: R.simulate(s0._replace(u=u, omega=om), p, st)[1].u[:, 0, 2]
            return jax.vmap(one)(us, oms)

        _STROBE_RUNNERS[st] = jax.jit(run)
    return _STROBE_RUNNERS[st]


@pytest.mark.parametrize("lam, w_tau, n_bands", [(1.734, 2.119, 1), (3.901, 1.413, 2), (6.935, 1.060, 0)])
def test_lone_roller_stroboscopic_bands_match_the_pendulum(x64, lam, w_tau, n_bands):
    """fig11's bands of a lone roller are the locked attractors of its parametric pendulum. At the
    heading setting's 60, 40 and 30 Hz (50 Oe) the model's integrator (sub-stepped exponential Euler
    + Rodrigues turns) and an independent RK4 of the pendulum, from the same 16 starts, agree:
    one rolling band (cos(theta) = -0.50 at the zero crossing), two coexisting swinging states
    (-1.00, -0.35) and a chaotic roller with no start locked (experiments/rollers/roller_strobe_map.py)."""
    f, n_periods, n_starts = 40.0, 120, 16
    s0, p, st = _lone_roller(lam, w_tau, f, n_periods, n_sub=10)
    w = 2 * math.pi * f
    rng = np.random.default_rng(1)
    th0, w0 = rng.uniform(-math.pi, math.pi, n_starts), rng.normal(0.0, 1.0, n_starts)
    us = jnp.asarray(np.stack([np.sin(th0), 0 * th0, np.cos(th0)], -1)[:, None, :])
    # theta grows from z toward x, a rotation about +y: Omega_y = theta' (w0 in units of w)
    oms = jnp.asarray(np.stack([0 * w0, w0 * w, 0 * w0], -1)[:, None, :])

    model = np.asarray(_strobe_runner(st)(s0._replace(r=jnp.zeros((1, 2))), p, us, oms)).T
    ref = _pendulum_strobe(lam, w_tau, th0, w0, n_periods)
    bands_m, lock_m = _locked_bands(model)
    bands_r, lock_r = _locked_bands(ref)
    assert len(bands_r) == n_bands and len(bands_m) == n_bands, (bands_m, bands_r)
    np.testing.assert_allclose(bands_m, bands_r, atol=0.051)
    assert (lock_m == 0.0) == (n_bands == 0) and (lock_r == 0.0) == (n_bands == 0), (lock_m, lock_r)


def test_uncoupled_heading_flock_keeps_the_lone_rollers_states(x64):
    """Without the dipole coupling between rollers, nothing else in the heading setting's flock
    (trap, steric repulsion, heading noise, heading alignment and self-alignment, all turns about
    the wall normal or in-plane forces) may change a moment's vertical dynamics: every roller
    must lock into one of the lone roller's two 40 Hz / 50 Oe states, cos(theta) = -1.00 and
    -0.35 at the zero crossing (test above; experiments/rollers/roller_flock_bands.py). A heading turn
    that left the angular velocity behind, or a noise with a vertical part, would smear them."""
    import dataclasses
    import os

    from jaxsph import sweep

    toml = os.path.join(os.path.dirname(__file__), "..", "..", "calibrate", "sweep_rollers_heading.toml")
    n_periods = 160
    cfg = dataclasses.replace(sweep.load_config(toml), n=16, n_periods=n_periods, f=(40.0,), H0=(50.0,))
    s0, p, st = sweep.build_model(cfg, dtype=jnp.float64)
    assert {type(t) for t in p.terms} == {R.HeadingAlignment, R.HeadingNoise} and float(p.kappa) > 0  # the terms under test are on
    st = dataclasses.replace(st, record_every=st.steps_per_period, dipole_cutoff=1e-3 * float(p.radius))
    _, tr = R.simulate_jit(s0, p, st)
    c = np.asarray(tr.u[:, :, 2])
    assert np.all(np.isfinite(c))
    bands, locked = _locked_bands(c)
    assert locked == 1.0, locked
    np.testing.assert_allclose(bands, [-1.0, -0.35], atol=0.051)


def test_dipole_field_follows_the_moments_within_a_step(x64):
    """Two pinned rollers 2.5 a apart, no external field: their moments turn under each other's
    dipole field (pendulum rate sqrt(m B_dip/I) ~ 1.6e3 1/s). At the same sub-step h the
    result must not depend on how many sub-steps make one outer step (dt = 1/(10 x 40 Hz) =
    2.5 ms, ~4 rad of pendulum phase per step), and the moments must turn (> 1e-2)."""
    s0, p, _ = R.rollers_scene(n=2, f=40.0, h0_oe=0.0, n_periods=1, kappa=0.0)
    p = p._replace(alpha_t=p.alpha_t * 1e9, alpha_s=p.alpha_s * 0.0)  # pinned centres: rotation only
    s0 = s0._replace(r=jnp.array([[0.0, 0.0], [150e-6, 0.0]]),
                     u=jnp.array([[math.sin(0.3), 0.0, math.cos(0.3)], [0.0, math.sin(1.0), math.cos(1.0)]]))

    def final_u(spp, n_sub):
        st = R.ReducedStatic(kind="rollers", n=2, n_steps=spp // 10, steps_per_period=spp,
                             n_sub=n_sub)  # a tenth of a period, h = 1/(40 Hz x 1600)
        fin, _ = R.simulate_jit(s0, p, st)
        return np.asarray(fin.u)

    ref = final_u(1600, 1)
    np.testing.assert_allclose(final_u(10, 160), ref, atol=1e-3)
    assert np.abs(ref - np.asarray(s0.u)).max() > 1e-2


def test_per_step_pair_pass_matches_magnetics(x64):
    """The rollers' per-step pair pass (field matrices applied at each sub-step, in-plane
    forces) equals magnetics.dipole_fields / dipole_forces + steric_forces on the 3D centres,
    and the Cholesky solve of the implicit step (with its implicit derivative) equals a dense
    LU solve of the same matrix, values and gradients."""
    from jaxsph.colloids import magnetics as mag

    s0, p, st = R.rollers_scene(n=12, disc_radius=5e-4, seed=4, dtype=jnp.float64)
    pos3 = R.roller_positions3(s0.r, p.radius)
    pp = jax.jit(lambda r, u: R.pair_pass(r, u, p))(s0.r, s0.u)
    b = jax.jit(R.apply_field)(pp.t_xy, pp.w_z, s0.u)
    np.testing.assert_allclose(b, jax.jit(mag.dipole_fields)(pos3, p.moment * s0.u), rtol=1e-12, atol=1e-18)
    f_ref = jax.jit(lambda r, u: mag.dipole_forces(R.roller_positions3(r, p.radius), p.moment * u)[:, :2]
                    + mag.steric_forces(r, p.moment, p.radius) + mag.confinement_forces(r, p.kappa))(s0.r, s0.u)
    f = jax.jit(lambda r, u: R.roller_inplane_forces(r, u, p, st))(s0.r, s0.u)
    np.testing.assert_allclose(f, f_ref, rtol=1e-12, atol=1e-22)

    dt = 1.0 / (40 * 40.0)
    rhs = dt * f_ref

    planes = (pp.k_xx, pp.k_xy, pp.k_yy)
    k_blocks = jnp.stack([jnp.stack([pp.k_xx, pp.k_xy], -1), jnp.stack([pp.k_xy, pp.k_yy], -1)], -2)  # (N, N, 2, 2)

    def dense(alpha_t):
        q = p._replace(alpha_t=alpha_t)
        c = dt / alpha_t
        blocks = c * k_blocks
        n = s0.r.shape[0]
        a = jnp.zeros((n, 2, n, 2))
        a = a - jnp.transpose(blocks, (0, 2, 1, 3))
        diag = (1 + 2 * c * q.kappa) * jnp.eye(2) + jnp.sum(blocks, axis=1)
        a = a + jnp.einsum("ij,iab->iajb", jnp.eye(n), diag)
        x = jnp.linalg.solve(a.reshape(2 * n, 2 * n), (rhs / (alpha_t * q.radius)).reshape(-1))
        return jnp.sum(jnp.sin(1e4 * x.reshape(n, 2) * q.radius))

    chol = lambda alpha_t: jnp.sum(jnp.sin(1e4 * R.implicit_solve(planes, p._replace(alpha_t=alpha_t), dt, rhs)))
    vc, gc = jax.jit(jax.value_and_grad(chol))(p.alpha_t)
    vd, gd = jax.jit(jax.value_and_grad(dense))(p.alpha_t)
    assert float(vc) == pytest.approx(float(vd), rel=1e-12)
    assert float(gc) == pytest.approx(float(gd), rel=1e-9)


def test_clock_stays_on_the_step_grid_over_long_runs():
    """800 periods x 40 steps at 60 Hz in float32: every once-per-period frame lies at t f = k within
    1e-3 period, so all 800 are stroboscopic frames. Summing t += dt in float32 had drifted the clock
    by ~0.14 period after 32,000 steps, leaving no frame of the second half at the zero crossing."""
    s0, p, st = R.rollers_scene(4, f=60.0, n_periods=800, steps_per_period=40, n_sub=1, record_every=40, seed=0)
    assert s0.t.dtype == jnp.float32
    _, tr = R.simulate_jit(s0, p, st)
    t = np.asarray(tr.t, float)
    k = np.arange(1, 801)
    assert np.max(np.abs(t * 60.0 - k)) < 1e-3
    from jaxsph.analysis import observables as obs
    assert obs.stroboscopic_frames(t, 60.0).size == 800


def test_scene_builders_choose_a_sufficient_n_sub():
    """n_sub=None (the default): max(10, required_n_sub at the scene's field), so a built scene
    runs as it is; an explicit integer is kept as given (also below the bound, for callers
    that raise it over a grid); a non-integer or n_sub < 1 is a one-line ConfigError."""
    from jaxsph import units
    from jaxsph.reduced.scenes import DEFAULT_N_SUB
    # 10 Hz, 75 Oe at 40 steps per period needs > 40 sub-steps (test_substep_bound_removes_spurious_rolling)
    _, p, st = R.rollers_scene(n=1, f=10.0, h0_oe=75.0, n_periods=1, kappa=0.0)
    need = R.required_n_sub(p, st, 10.0, units.oe_to_tesla(75.0))
    assert need >= 40 and st.n_sub == need
    _, p, st = R.rollers_scene(n=2, n_periods=1)  # 40 Hz, 50 Oe: 10 suffices and is kept
    assert R.required_n_sub(p, st, p.f, p.b0) <= DEFAULT_N_SUB == st.n_sub
    _, p, st = R.spinners_scene(2, n_periods=1, steps_per_period=10)  # coarse steps: raised
    assert st.n_sub == R.required_n_sub(p, st, p.f, p.b0) > DEFAULT_N_SUB
    assert R.spinners_scene(2, n_periods=1)[2].n_sub == DEFAULT_N_SUB
    assert R.rollers_scene(n=1, f=10.0, h0_oe=75.0, n_periods=1, n_sub=3)[2].n_sub == 3
    for bad in (0, 2.5, True):
        with pytest.raises(ConfigError, match="n_sub"):
            R.rollers_scene(n=1, n_periods=1, n_sub=bad)
        with pytest.raises(ConfigError, match="n_sub"):
            R.spinners_scene(1, n_periods=1, n_sub=bad)
