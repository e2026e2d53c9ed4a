"""Rollers on the bottom wall in the full model: wall contact, time-step limits, the
single_roller scene and case, gradients through a coarse 3D roller."""

import dataclasses
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.colloids import contact, magnetics, rigid

from jaxsph.sph import neighbors, timestep

from jaxsph import validation
from jaxsph.errors import ConfigError
from jaxsph.scenes import roller_cases
from jaxsph.scenes.wall_model import WallModel
from jaxsph.driver import colloids_outside_walls
from jaxsph.scenes import colloid_cases
from jaxsph.validation.colloids import advance_recorded
from jaxsph.validation.rollers import (analyse_roller, initial_hydro_force, pair_closest_approach, roller_dt,
                                      unwrap_track, wall_rolling_reference)
from jaxsph.sph import state as S


# ----------------------------------------------------------------------------- contact
def test_wall_force_is_minus_gradient_of_energy_and_switches_on_at_contact():
    wall = contact.make_wall(0.5, 3.0, dtype=jnp.float32)
    R = jnp.asarray([[0.0, 0.0, 1.5], [1.0, 2.0, 1.7], [3.0, 1.0, 3.0]])
    a = jnp.asarray([1.0, 1.0, 1.0])
    F = contact.wall_forces(R, a, wall)
    G = -jax.grad(contact.wall_energy)(R, a, wall)
    np.testing.assert_allclose(F, G, rtol=1e-5, atol=1e-7)
    assert np.all(np.asarray(F[:, :2]) == 0)  # frictionless: normal only
    np.testing.assert_allclose(F[0, 2], 3.0, rtol=1e-6)  # f_contact at s = a
    assert float(F[1, 2]) < 0.05 * 3.0 and float(F[2, 2]) < 1e-6 * 3.0  # off a fraction of a away
    s_eq = contact.rest_height(1.0, 10.0 * 2.0, 2.0)  # f_c = 10 W
    np.testing.assert_allclose(20.0 * (1.0 / s_eq) ** 25, 2.0, rtol=1e-12)
    with pytest.raises(ConfigError, match="f_contact"):
        contact.make_wall(0.0, -1.0)


def test_lid_contact_mirrors_the_wall_push_and_is_minus_gradient_of_energy():
    """A lid at z_top pushes a centre s' below it down exactly as the bottom wall pushes a centre
    s' above it up; far from both there is no force; the energy's gradient is the force."""
    lid = contact.make_wall(0.5, 3.0, z_top=6.5, dtype=jnp.float32)
    bottom = contact.make_wall(0.5, 3.0, dtype=jnp.float32)
    a = jnp.asarray([1.0, 1.0, 1.0])
    R = jnp.asarray([[0.0, 0.0, 5.4], [1.0, 2.0, 3.5], [3.0, 1.0, 1.6]])
    F = contact.wall_forces(R, a, lid)
    # centre 1.1 below the lid: minus the bottom push at 1.1 above the bottom (F at z = 1.6)
    np.testing.assert_allclose(F[0, 2], -contact.wall_forces(R, a, bottom)[2, 2], rtol=1e-4)  # float32 gaps
    assert abs(float(F[1, 2])) < 1e-6 * 3.0  # mid-slab: 3 a from both
    np.testing.assert_allclose(F[2, 2], contact.wall_forces(R, a, bottom)[2, 2], rtol=1e-6)  # the lid is far
    np.testing.assert_allclose(F, -jax.grad(contact.wall_energy)(R, a, lid), rtol=1e-5, atol=1e-7)
    with pytest.raises(ConfigError, match="z_top"):
        contact.make_wall(0.5, 3.0, z_top=0.2)


def test_run_stops_naming_a_colloid_outside_the_wall_and_lid():
    lid = contact.make_wall(0.5, 3.0, z_top=6.5)
    R = np.array([[0.0, 0.0, 1.6], [1.0, 2.0, 3.5]])
    assert colloids_outside_walls(R, lid) == "" and colloids_outside_walls(R, None) == ""
    msg = colloids_outside_walls(np.array([[0.0, 0.0, 1.6], [1.0, 2.0, 7.0], [0.0, 0.0, 8.0]]), lid)
    assert msg.startswith("colloid 1 (of 2 outside)") and "above the lid plane z_top = 6.5" in msg
    msg = colloids_outside_walls(np.array([[0.0, 0.0, 0.4]]), contact.make_wall(0.5, 3.0))
    assert "colloid 0" in msg and "below the wall plane z = 0.5" in msg


def _gap_resistance_checks(wall, height, beyond, rtol, seed):
    """Checks every gap model must pass: symmetric (force per spin = torque per translation),
    dissipative (F.V + T.Omega <= 0), a spinning sphere is pushed along a Omega x n, and no
    force beyond the model's range. Returns what the callers check further."""
    a, mu = jnp.asarray([1.0]), 2.0
    R = jnp.asarray([[0.0, 0.0, height]])
    zero = jnp.zeros((1, 3))
    ex, ey = jnp.asarray([[1.0, 0, 0]]), jnp.asarray([[0, 1.0, 0]])
    f_spin, _ = contact.lubrication_forces(R, zero, ey, a, wall, mu)  # Omega_y = 1
    _, t_tr = contact.lubrication_forces(R, ex, zero, a, wall, mu)  # U_x = 1
    assert float(f_spin[0, 0]) > 0  # pushed along a Omega x z = +x
    np.testing.assert_allclose(float(f_spin[0, 0]), float(t_tr[0, 1]), rtol=rtol)
    rng = np.random.default_rng(seed)
    for _ in range(20):
        V, om = jnp.asarray(rng.normal(size=(1, 3))), jnp.asarray(rng.normal(size=(1, 3)))
        F, T = contact.lubrication_forces(R, V, om, a, wall, mu)
        assert float(jnp.sum(F * V) + jnp.sum(T * om)) <= 1e-6
    F, T = contact.lubrication_forces(jnp.asarray([[0.0, 0.0, beyond]]), ex, ey, a, wall, mu)
    assert float(jnp.abs(F).max()) == 0 and float(jnp.abs(T).max()) == 0
    return R, a, mu, zero, ex, ey, f_spin


def test_lubrication_film_is_symmetric_dissipative_and_rolls_forward():
    """The unresolved-film model (lubrication=True is the 'film' model) passes the gap checks
    and vanishes when the gap exceeds h_res; a wall without lubrication exerts none."""
    wall = contact.make_wall(0.0, 10.0, h_res=1 / 3, lubrication=True)
    R, a, mu, _, ex, ey, _ = _gap_resistance_checks(wall, 1.096, beyond=1.5, rtol=1e-6, seed=0)
    off = contact.make_wall(0.0, 10.0)
    F, T = contact.lubrication_forces(R, ex, ey, a, off, mu)
    assert float(jnp.abs(F).max()) == 0 and float(jnp.abs(T).max()) == 0
    with pytest.raises(ConfigError, match="h_res"):
        contact.make_wall(0.0, 1.0, h_res=0.0, lubrication=True)


def _verlet(force, x, v, m, dt, n):
    """The KDK scheme of rigid.make_coupled_step for point bodies; returns the x history."""
    f = force(x)
    xs = []
    for _ in range(n):
        v = v + 0.5 * dt * f / m
        x = x + dt * v
        f = force(x)
        v = v + 0.5 * dt * f / m
        xs.append(x)
    return np.asarray(xs), v


@pytest.mark.parametrize("kind", ["wall", "pair"])
def test_contacts_do_not_tunnel_at_the_limited_step(kind):
    """A colloid thrown at the wall (or two at each other) at speed v, with the step of
    colloid_time_step_limits, bounces off within a few contact ranges and keeps its energy;
    with 40x that step it goes through the contact or gains energy (the test can fail)."""
    a, M, v0 = 1.0, 37.3, 3.0
    if kind == "wall":
        wall = contact.make_wall(0.0, 330.0, dtype=jnp.float64 if jax.config.jax_enable_x64 else None)
        force = lambda x: np.asarray(contact.wall_forces(jnp.asarray(x), a, wall))
        x0, vel = np.array([[0.0, 0.0, 1.3]]), np.array([[0.0, 0.0, -v0]])
        gap = lambda xs: xs[:, 0, 2] - a  # surface-to-wall distance
        rng = contact.wall_range(a)
        k = contact.wall_contact_stiffness(a, 330.0)
    else:
        moment = 1e6  # steric barrier mu0 m^2/(16 pi d^3) = 3e3 > the kinetic energy M v0^2 = 335
        force = lambda x: np.asarray(magnetics.steric_forces(jnp.asarray(x), moment, a))
        x0, vel = np.array([[0.0, 0.0, 0.0], [2.6, 0.0, 0.0]]), np.array([[v0, 0, 0], [-v0, 0, 0]])
        gap = lambda xs: xs[:, 1, 0] - xs[:, 0, 0] - 2 * a
        rng = contact.pair_range(a)
        k = float(contact.pair_contact_stiffness(moment, a))
    dt = min(contact.RANGE_FRACTION * rng / (2 * v0 if kind == "pair" else v0),
             contact.STIFFNESS_CFL * math.sqrt(M / k))
    n = int(2 * 0.6 / v0 / dt) + 200
    xs, v = _verlet(force, x0, vel, M, dt, n)
    g = gap(xs)
    assert g.min() > -6 * rng  # stopped within a few contact ranges of touching
    assert g[-1] > g.min() + 0.1  # bounced back out
    np.testing.assert_allclose(np.abs(v).max(), v0, rtol=0.02)  # elastic: speed recovered
    # too big a step jumps deep into (or through) the contact, or is thrown out with energy gained
    xs, v = _verlet(force, x0, vel, M, 40 * dt, n // 40 + 5)
    assert gap(xs).min() < -6 * rng or abs(np.abs(v).max() / v0 - 1) > 0.05


# ----------------------------------------------------------------------------- time step
def test_roller_time_step_limits_and_user_dt():
    sc = roller_cases.single_roller(n_radius=2, box_x=4.0, box_y=4.0, box_z=2.5, omega_tau=2.0)
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=2.0, b0=1.0)
    lim = timestep.colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=drv["omega"])
    np.testing.assert_allclose(lim["field"], 1.0 / (20 * drv["freq"]), rtol=1e-6)
    np.testing.assert_allclose(lim["contact_range"], 0.25 * (1.0 / 25) / drv["omega"], rtol=1e-6)
    assert lim["dt"] == min(v for k, v in lim.items() if k != "dt")
    assert lim["dt"] < lim["field"] / 10  # the SPH / contact limits govern, far below the field one
    with pytest.raises(ConfigError, match="field limit") as e:
        timestep.choose_dt({**{k: math.inf for k in lim}, "field": lim["field"], "dt": lim["field"]},
                           2 * lim["field"])
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="exceeds the stable step"):
        validation.CASES["single_roller"](n_radius=2, box_x=4.0, box_y=4.0, box_z=2.5, omega_tau=2.0,
                                          dt=2 * lim["dt"])
    # the scene at the validation resolution: the acoustic limit governs
    big = roller_cases.single_roller()
    w = 2 * math.pi * float(big.ext.freq)
    lim = timestep.colloid_time_step_limits(big.state, big.params, big.static, big.bodies, big.ext, speed=w)
    assert min((k for k in lim if k != "dt"), key=lim.get) == "acoustic"


# ----------------------------------------------------------------------------- scene
def test_single_roller_scene_parameters():
    sc = roller_cases.single_roller(n_radius=2, box_x=4.0, box_y=4.0, box_z=2.5, omega_tau=2.0)
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=2.0, b0=1.0)
    # (Lambda, w tau) reproduced from the bodies the scene built
    I, m = float(sc.bodies.inertia[0]), float(jnp.linalg.norm(sc.bodies.moment_body[0]))
    w = 2 * math.pi * float(sc.ext.freq)
    np.testing.assert_allclose(m * float(sc.ext.b0) / (I * w**2), 2.0, rtol=1e-5)
    np.testing.assert_allclose(I * w / (8 * math.pi * 1.0), 2.0, rtol=1e-5)
    np.testing.assert_allclose(w, drv["omega"], rtol=1e-6)
    # resting on the contact: centre at s_eq above the wall plane, contact balances the buoyant weight
    s = float(contact.wall_gap_height(sc.state.colloids.R, sc.ext.wall)[0])
    weight = 7.9 * 4 / 3 * math.pi * 1.0
    np.testing.assert_allclose(float(sc.ext.wall.f_contact) * (1 / s) ** 25, weight, rtol=1e-5)
    assert sc.static.n_colloid > 0 and float(sc.ext.axis[2]) == 1.0


@pytest.mark.parametrize("kw,match", [(dict(density_ratio=0.9), "density_ratio"), (dict(n_radius=1), "n_radius"),
                                      (dict(box_z=2.0), "box_z"), (dict(lam=-1.0), "lam")])
def test_single_roller_bad_input(kw, match):
    with pytest.raises(ConfigError, match=match) as e:
        roller_cases.single_roller(**kw)
    assert "\n" not in str(e.value)


def test_contact_without_lubrication_has_finite_gradients():
    """The default wall (h_res = 0, lubrication off) must not poison d/dR with 0 x inf."""
    wall = contact.make_wall(0.0, 10.0)
    R = jnp.array([[0.3, -0.2, 1.05]])
    V, om = jnp.array([[0.1, 0.0, -0.01]]), jnp.array([[0.0, 0.5, 0.0]])

    def total(R):
        f_l, t_l = contact.lubrication_forces(R, V, om, jnp.array([1.0]), wall, 1.0)
        return jnp.sum(contact.wall_forces(R, jnp.array([1.0]), wall)) + jnp.sum(f_l) + jnp.sum(t_l)

    g = np.asarray(jax.grad(total)(R))
    assert np.all(np.isfinite(g)) and g[0, 2] < 0  # the push weakens as the body rises


# ----------------------------------------------------------------------------- gradients
def _coarse_walled_roller(dtype: str):
    """(scene, dt, list) of the coarse 3D roller on its wall: a = 2 dx, 4 x 4 x 2.5 a box, 704
    particles, Lambda = 2, omega tau = 2, the list with 8 spare slots a row."""
    sc = roller_cases.single_roller(n_radius=2, box_x=4.0, box_y=4.0, box_z=2.5, omega_tau=2.0, dtype=dtype)
    drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=2.0, b0=1.0)
    dt, _ = roller_dt(sc, drv)
    nbrs = neighbors.allocate(neighbors.make_neighbor_fn(sc.static, neighbors.default_settings(sc.static)),
                              sc.state.sim.particles.r, extra_capacity=8)
    return sc, dt, nbrs


@pytest.mark.parametrize("remat", [True, 7])
def test_roller_displacement_gradients_match_finite_differences(x64, remat):
    """d(displacement along the heading after 100 steps)/d(B0, nu), coarse 3D roller
    (a = 2 dx, 4 x 4 x 2.5 a box: 704 particles), float64, against central differences; with a
    checkpoint every step and with two-level checkpoints of 7 steps (14 segments and a
    remainder of 2)."""

    sc, dt, nbrs = _coarse_walled_roller("float64")
    roll = rigid.make_coupled_rollout(sc.static, sc.bodies, 100, remat=remat)
    u = jnp.asarray([math.cos(math.pi / 6), math.sin(math.pi / 6)])

    def disp(b0, nu):
        cs, _, overflow = roll(sc.state, nbrs, sc.params._replace(nu=nu), sc.ext._replace(b0=b0), dt)
        return u @ (cs.colloids.R[0, :2] - sc.state.colloids.R[0, :2]), overflow

    f = jax.jit(disp)
    b0, nu = sc.ext.b0, sc.params.nu
    val, overflow = f(b0, nu)
    assert not bool(overflow) and abs(float(val)) > 1e-3  # it moved
    grads = jax.jit(jax.grad(lambda b, n: disp(b, n)[0], argnums=(0, 1)))(b0, nu)
    for i, x in enumerate((b0, nu)):
        eps = 1e-4 * float(x)
        lo = [b0, nu]
        hi = [b0, nu]
        lo[i], hi[i] = x - eps, x + eps
        fd = (float(f(*hi)[0]) - float(f(*lo)[0])) / (2 * eps)
        assert abs(fd) > 1e-5
        assert abs(float(grads[i]) - fd) <= 1e-3 * abs(fd), (i, float(grads[i]), fd)


def _displacement_gradient(dtype: str, steps: int = 20):
    """d(mean x displacement after ``steps``)/d(B0, nu) of the coarse walled roller, in ``dtype``."""
    sc, dt, nbrs = _coarse_walled_roller(dtype)
    roll = rigid.make_coupled_rollout(sc.static, sc.bodies, steps, remat=True)

    def disp(b0, nu):
        cs, _, _ = roll(sc.state, nbrs, sc.params._replace(nu=nu), sc.ext._replace(b0=b0), dt)
        return jnp.mean(cs.colloids.R[:, 0] - sc.state.colloids.R[:, 0])

    return np.asarray(jax.jit(jax.grad(disp, argnums=(0, 1)))(sc.ext.b0, sc.params.nu), float)


def test_float32_gradients_through_walls_are_finite_and_match_float64():
    """A wall particle at the very edge of its fluid's reach (kernel weights summing to ~1e-30)
    made d(1/sum_w) overflow in float32, so every gradient through a walled scene was NaN
    from the fourth step on. The float32 gradient must be finite and agree with float64's."""
    g32 = _displacement_gradient("float32")
    with jax.enable_x64(True):
        g64 = _displacement_gradient("float64")
    assert np.all(np.isfinite(g32)) and np.all(np.abs(g64) > 1e-7), (g32, g64)
    np.testing.assert_allclose(g32, g64, rtol=1e-3)


# ----------------------------------------------------------------------------- physics (slow)
@pytest.mark.slow
def test_single_roller_rolls_along_a_straight_line():
    """~5 CPU-minutes (3 periods, 4050 particles). With the default gap model (film over the
    whole gap region, h_res = a) the lone roller turns over once per period and rolls along a
    straight line, never tunnelling through the contact; the slip is only reported."""
    res = validation.CASES["single_roller"]()
    assert res["rolls"], res
    assert res["lateral_deviation"] < 0.05, res
    assert res["height_min_over_a"] > 1.0  # never tunnelled through the contact


@pytest.mark.slow
def test_wall_rolling_speed_at_the_rest_gap_matches_stokes_theory():
    """~2.5-5 CPU-minutes (two runs of 11,664 particles, 288 steps). A mirror pair of spheres spun
    at -/+ Omega about y, held at delta = 0.1 a (the roller's rest gap 0.096 a), free along the
    wall: U / (Omega a) against the exact Stokes value 0.0523 within 10 % with the default gap
    model (film over the whole inner region, h_res = a), and a film only up to h_res = dx fails
    the case (numbers: docs/notes/2026-12-24-roller-validation-runs.md)."""
    res = validation.CASES["wall_rolling"]()
    assert res["passed"], res
    old = validation.CASES["wall_rolling"](wall=WallModel(h_res=1 / 3))
    assert not old["passed"] and old["U_over_omega_a"] < res["U_over_omega_a"]  # the case tells them apart


def test_lubrication_film_in_2d_is_refused():
    sc = colloid_cases.colloid_box(dim=2, n=16, radius=0.2, centres=((0.5, 0.5),), velocities=((0.0, 0.0),))
    ext = sc.ext._replace(wall=contact.make_wall(0.0, 1.0, h_res=0.1, lubrication=True))
    with pytest.raises(ConfigError, match="3D only") as e:
        timestep.colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, ext)
    assert "\n" not in str(e.value)


# ----------------------------------------------------------------------------- sphere-wall resistance
def test_stokes_wall_table_matches_small_gap_asymptotes_and_far_field_reflections():
    """The tabulated exact resistances (contact._STOKES_TABLE) against two independent limits:
    the small-gap asymptotes at delta = 0.001 a (Goldman, Cox & Brenner 1967 constants 0.9588,
    0.2526, 0.3817 and Brenner's a/delta squeeze) and the method of reflections at h = 1.7 a
    (Faxen f_tt; f_rr = 1/(1 - 5/16 (a/h)^3))."""
    tt, tr, rr, zz = contact.stokes_wall_resistance(1e-3)
    lg = math.log(1e-3)
    np.testing.assert_allclose(tt, -8 / 15 * lg + 0.9588, rtol=2e-3)
    np.testing.assert_allclose(tr, -2 / 15 * lg - 0.2526, rtol=5e-3)
    np.testing.assert_allclose(rr, -2 / 5 * lg + 0.3817, rtol=3e-3)
    np.testing.assert_allclose(zz, 1e3 - 0.2 * lg + 0.971, rtol=1e-4)
    x = 1 / 1.7
    tt, tr, rr, _ = contact.stokes_wall_resistance(0.7)
    np.testing.assert_allclose(tt, 1 / (1 - 9 / 16 * x + x**3 / 8 - 45 / 256 * x**4 - x**5 / 16), rtol=1e-2)
    np.testing.assert_allclose(rr, 1 / (1 - 5 / 16 * x**3), rtol=1e-2)
    # the force-free rolling speed f_tr / f_tt: 0.052 at delta = 0.1 a, -> 1/4 only as ln(a/delta) -> inf
    r = [contact.stokes_wall_resistance(g)[1] / contact.stokes_wall_resistance(g)[0] for g in (0.3, 0.1, 1e-3, 1e-30)]
    assert r == sorted(r) and 0.05 < r[1] < 0.055 and 0.23 < r[3] < 0.25  # 0.237 at 1e-30: log-slow


@pytest.mark.parametrize("model", ["film", "stokes"])
def test_gap_models_are_symmetric_dissipative_and_vanish_beyond_h_res(model):
    h_res = 1 / 3 if model == "film" else 0.7
    wall = contact.make_wall(0.0, 10.0, h_res=h_res, lubrication=model, radius=1.0)
    R, a, mu, zero, ex, ey, f_spin = _gap_resistance_checks(wall, 1.1, beyond=1.0 + h_res + 0.01, rtol=1e-5, seed=1)
    if model == "stokes":
        # the added resistance is exactly R(delta) - R(h_res) of the table
        tt, tr, rr, zz = (np.asarray(contact.stokes_wall_resistance(0.1)) -
                          np.asarray(contact.stokes_wall_resistance(0.7)))
        F, _ = contact.lubrication_forces(R, jnp.asarray([[1.0, 0, -1.0]]), zero, a, wall, mu)
        np.testing.assert_allclose(-float(F[0, 0]) / (6 * math.pi * mu), tt, rtol=1e-5)
        np.testing.assert_allclose(float(F[0, 2]) / (6 * math.pi * mu), zz, rtol=1e-4)
        np.testing.assert_allclose(float(f_spin[0, 0]) / (6 * math.pi * mu), tr, rtol=1e-5)
        _, T = contact.lubrication_forces(R, zero, ey, a, wall, mu)
        np.testing.assert_allclose(-float(T[0, 1]) / (8 * math.pi * mu), rr, rtol=1e-5)


def test_stokes_model_tends_to_the_leading_log_film_for_thin_films():
    """For delta < h_res << a the exact difference R(delta) - R(h_res) is the leading-log film
    ln(h_res/delta) (8/15, 2/15, 2/5): within 3 % for (delta, h_res) = (0.001, 0.005) a (the coupling
    has the largest O(delta ln delta) correction: 5.7 % already at (0.002, 0.02) a)."""
    d = contact._stokes_excess(jnp.asarray(0.001), jnp.asarray(0.005))
    L = math.log(5.0)
    for got, c in zip(d[:3], (8 / 15, 2 / 15, 0.4)):
        np.testing.assert_allclose(float(got), c * L, rtol=0.03)


def test_wall_rolling_scene_holds_the_height_and_rolls_forward():
    """Per-axis translation flags: a spun sphere held at its height moves along a Omega x z only
    (a = 2 dx, 40 steps); its spin stays at the prescribed value."""

    sc = roller_cases.wall_rolling(n_radius=2, box_x=4.0, box_y=4.0, box_z=3.0, pair=False)
    assert sc.bodies.free_trans.shape == (1, 3)
    z0 = float(sc.state.colloids.R[0, 2])
    lim = timestep.colloid_time_step_limits(sc.state, sc.params, sc.static, sc.bodies, sc.ext, speed=0.5)
    cs, (V, om) = advance_recorded(sc, lim["dt"], 40, lambda c: (c.colloids.V[0], c.colloids.omega[0]))
    assert float(cs.colloids.R[0, 2]) == z0 and np.all(V[:, 2] == 0)
    assert V[-1, 0] > 0.01 * 0.5 and abs(V[-1, 1]) < 0.1 * V[-1, 0]
    np.testing.assert_allclose(om, np.tile([0.0, 0.5, 0.0], (len(om), 1)), atol=1e-7)


@pytest.mark.parametrize("kw,match", [(dict(drive="roll"), "drive"), (dict(wall=dict(lubrication="friction")), "lubrication"),
                                      (dict(wall=dict(h_res=0.9, lubrication="stokes")), "h_res"), (dict(box_z=2.0), "box_z"),
                                      (dict(drive="translate"), "pair"), (dict(box_x=6.0), "box_x")])
def test_wall_rolling_bad_input(kw, match):
    with pytest.raises(ConfigError, match=match) as e:  # a bad wall value is refused by the WallModel
        roller_cases.wall_rolling(**{k: WallModel(**v) if k == "wall" else v for k, v in kw.items()})
    assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="WallModel") as e:
        roller_cases.wall_rolling(wall={"h_res": 0.5})
    assert "\n" not in str(e.value)


# ----------------------------------------------------------------------------- contact friction
def _friction_wall(zeta=0.7, s_f=1.1, dtype=None):
    return contact.make_wall(0.0, 10.0, h_res=1.0, lubrication="film", friction=zeta, friction_height=s_f,
                             dtype=dtype)


def test_contact_friction_dissipates_vanishes_for_rolling_and_scales_with_the_load(x64):
    """Force -zeta 6 pi mu a (s_f/s)^25 v_c at the contact point, torque (-a z) x F (contact
    docstring, 3.): power F.U + T.Omega = -gamma |v_c|^2 for random motions; no force for rolling
    without slip (U = a Omega x z) or for spin about z; factor (s_f/s)^25 against the height."""
    wall = _friction_wall()
    rng = np.random.default_rng(3)
    a, mu, n = 1.0, 0.7, 64
    R = np.column_stack([rng.normal(size=(n, 2)), rng.uniform(1.05, 1.2, n)])
    V, om = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    F, T = (np.asarray(x) for x in contact.friction_forces(jnp.asarray(R), jnp.asarray(V), jnp.asarray(om), a,
                                                           wall, mu))
    gamma = 0.7 * 6 * math.pi * mu * a * (1.1 / R[:, 2]) ** 25
    v_c = V.copy()
    v_c[:, 2] = 0.0
    v_c -= a * np.cross(om, [0.0, 0.0, 1.0])
    np.testing.assert_allclose(F, -gamma[:, None] * v_c, rtol=1e-12)
    np.testing.assert_allclose((F * V).sum(1) + (T * om).sum(1), -gamma * (v_c**2).sum(1), rtol=1e-10)
    assert np.all(F[:, 2] == 0)
    # rolling without slip, plus any normal velocity and spin about z: no friction
    V_roll = a * np.cross(om, [0.0, 0.0, 1.0]) + np.array([0.0, 0.0, 1.0]) * V[:, 2:3]
    F0, T0 = contact.friction_forces(jnp.asarray(R), jnp.asarray(V_roll), jnp.asarray(om), a, wall, mu)
    assert float(jnp.abs(F0).max()) < 1e-12 and float(jnp.abs(T0).max()) < 1e-12
    # a sphere sliding along +x without spin is braked and spun up about +y, towards rolling along +x
    F1, T1 = contact.friction_forces(jnp.asarray([[0.0, 0.0, 1.1]]), jnp.asarray([[1.0, 0.0, 0.0]]),
                                     jnp.zeros((1, 3)), a, wall, mu)
    assert float(F1[0, 0]) < 0 and float(T1[0, 1]) > 0  # a Omega x z = +x for Omega along +y
    np.testing.assert_allclose(float(-F1[0, 0]), 0.7 * 6 * math.pi * mu, rtol=1e-12)  # load factor 1 at s_f
    off = contact.make_wall(0.0, 10.0, h_res=1.0, lubrication="film")
    assert off.friction is None
    F2, T2 = contact.friction_forces(jnp.asarray(R), jnp.asarray(V), jnp.asarray(om), a, off, mu)
    assert float(jnp.abs(F2).max()) == 0 and float(jnp.abs(T2).max()) == 0


def test_friction_load_cap_holds_the_factor_below_the_rest_load_and_lets_it_fade(x64):
    """friction_load_max = 1: below the rest height s_f the factor stays 1 (the sinking roller's
    friction does not grow), above it the factor (s_f/s)^25 fades as without the cap; the time
    step's damping coefficient uses the same capped factor; bad caps are one-line ConfigErrors."""
    free, capped = _friction_wall(), contact.make_wall(0.0, 10.0, h_res=1.0, lubrication="film", friction=0.7,
                                                       friction_height=1.1, friction_load_max=1.0)
    s = np.array([1.0, 1.05, 1.1, 1.15, 1.3])
    f_free = np.asarray(contact.friction_load_factor(jnp.asarray(s), free))
    f_cap = np.asarray(contact.friction_load_factor(jnp.asarray(s), capped))
    np.testing.assert_allclose(f_free, (1.1 / s) ** 25, rtol=1e-12)
    np.testing.assert_allclose(f_cap, np.minimum((1.1 / s) ** 25, 1.0), rtol=1e-12)
    assert f_free[0] > 10 and f_cap[0] == 1.0 and f_cap[-1] < 0.02
    R = jnp.asarray([[0.0, 0.0, 1.02]])  # a sunk roller sliding along x: capped brake = the rest-load brake
    F_free, _ = contact.friction_forces(R, jnp.asarray([[1.0, 0.0, 0.0]]), jnp.zeros((1, 3)), 1.0, free, 1.0)
    F_cap, _ = contact.friction_forces(R, jnp.asarray([[1.0, 0.0, 0.0]]), jnp.zeros((1, 3)), 1.0, capped, 1.0)
    np.testing.assert_allclose(-float(F_cap[0, 0]), 0.7 * 6 * math.pi, rtol=1e-12)
    np.testing.assert_allclose(float(F_free[0, 0] / F_cap[0, 0]), (1.1 / 1.02) ** 25, rtol=1e-10)
    np.testing.assert_allclose(contact.friction_coefficients(1.02, 1.0, capped, 1.0)[0], 0.7 * 6 * math.pi,
                               rtol=1e-12)
    sc = roller_cases.single_roller(n_radius=2, box_x=4.0, box_y=4.0, box_z=2.5,
                                    wall=WallModel(wall_friction=0.7, friction_load_max=1.0))
    assert float(sc.ext.wall.friction_load_max) == 1.0
    assert roller_cases.single_roller(n_radius=2, box_x=4.0, box_y=4.0, box_z=2.5,
                                      wall=WallModel(wall_friction=0.7)).ext.wall.friction_load_max is None
    for bad in (0.5, float("inf"), "x"):
        with pytest.raises(ConfigError, match="friction_load_max") as e:
            contact.make_wall(0.0, 10.0, friction=0.7, friction_height=1.1, friction_load_max=bad)
        assert "\n" not in str(e.value)
        with pytest.raises(ConfigError, match="friction_load_max") as e:
            WallModel(wall_friction=0.7, friction_load_max=bad)
        assert "\n" not in str(e.value)


def test_friction_for_slip_inverts_the_quasi_steady_rolling_speed():
    """(f_tr + zeta) / (f_tt + zeta) = slip with the exact gap resistances; at the rest gap
    zeta = 0.698 for slip 0.275 (f_tt 2.281, f_tr 0.1216); slips outside (smooth value, 1) refused."""
    gap = contact.rest_height(1.0, 10.0, 1.0) - 1.0
    tt, tr, _, _ = contact.stokes_wall_resistance(gap)
    for slip in (0.1, 0.275, 0.9):
        z = contact.friction_for_slip(slip, gap)
        assert z > 0
        np.testing.assert_allclose((tr + z) / (tt + z), slip, rtol=1e-12)
    np.testing.assert_allclose(contact.friction_for_slip(0.275, gap), 0.698, atol=1e-3)
    for bad in (0.05, 1.0):
        with pytest.raises(ConfigError, match="slip") as e:
            contact.friction_for_slip(bad, gap)
        assert "\n" not in str(e.value)


def test_contact_friction_enters_the_time_step_and_bad_values_are_refused():
    """The friction's damping joins contact_damping (M / gamma, I / (a^2 gamma)); a large zeta
    lowers the step; a negative or non-finite zeta, or zeta > 0 without a reference height, is a
    one-line ConfigError; the scenes' default is no friction."""
    kw = dict(n_radius=2, box_x=4.0, box_y=4.0, box_z=2.5)
    sc0 = roller_cases.single_roller(**kw)
    assert sc0.ext.wall.friction is None
    sc = roller_cases.single_roller(wall=WallModel(wall_friction=200.0), **kw)
    np.testing.assert_allclose(float(sc.ext.wall.friction_height), contact.rest_height(1.0, 10.0, 1.0), rtol=1e-6)
    w = 2 * math.pi * float(sc.ext.freq)
    lim0, lim = (timestep.colloid_time_step_limits(s.state, s.params, s.static, s.bodies, s.ext, speed=w)
                 for s in (sc0, sc))
    assert lim["contact_damping"] < 0.5 * lim0["contact_damping"]
    # the bound is the smaller of M / (c_t + gamma) and I / (c_r + a^2 gamma) at the dipped height
    s = float(sc.state.colloids.R[0, 2] - sc.ext.wall.z)
    s = 1.0 + 0.5 * (s - 1.0)
    ct, cr, _ = contact.lubrication_coefficients(s, 1.0, sc.ext.wall, 1.0)
    gt, gr = contact.friction_coefficients(s, 1.0, sc.ext.wall, 1.0)
    M, I = float(sc.bodies.mass[0]), float(sc.bodies.inertia[0])
    np.testing.assert_allclose(lim["contact_damping"], 0.5 * min(M / (ct + gt), I / (cr + gr)), rtol=1e-5)
    for bad, match in ((-1.0, "friction"), (float("nan"), "friction")):
        with pytest.raises(ConfigError, match=match) as e:
            roller_cases.single_roller(wall=WallModel(wall_friction=bad), **kw)
        assert "\n" not in str(e.value)
    with pytest.raises(ConfigError, match="friction_height") as e:
        contact.make_wall(0.0, 1.0, friction=0.5)
    assert "\n" not in str(e.value)


def test_roller_track_is_unwrapped_across_the_periodic_cell():
    """A roller moving at constant velocity through a 6 x 5 periodic cell: the wrapped record
    (positions modulo the box) is made continuous again, so the chord, speed and straightness of
    analyse_roller see the real path (a wrapped track had a ~2x lateral deviation)."""

    box = (6.0, 5.0, 12.0)
    t = np.linspace(0.0, 4.0, 401)
    true = np.column_stack([1.0 + 2.2 * t, 4.0 - 1.3 * t, np.full_like(t, 1.1)])
    wrapped = true.copy()
    wrapped[:, :2] %= np.asarray(box[:2])
    assert np.abs(np.diff(wrapped[:, 0])).max() > 3.0  # it did cross the cell
    np.testing.assert_allclose(unwrap_track(wrapped, box), true, atol=1e-12)
    om = np.tile([1.3, 2.2, 0.0], (len(t), 1))  # a Omega x z = (2.2, -1.3): rolling along the path
    kw = dict(period=1.0, radius=1.0, z_wall=0.0, s_rest=1.1, heading_deg=0.0)
    res = analyse_roller(t, wrapped, om, true[0], box=box, **kw)
    assert res["lateral_deviation"] < 1e-9 and res["direction_cos_vs_no_slip_rolling"] > 0.999999
    np.testing.assert_allclose(res["speed"], math.hypot(2.2, 1.3), rtol=1e-9)
    assert analyse_roller(t, wrapped, om, true[0], **kw)["lateral_deviation"] > 0.1  # without the box: wrong


def test_roller_speed_is_reported_period_by_period():
    """A roller that speeds up at each period boundary (speed k + 1 in period k, along x): the
    per-period speeds over w a are (k + 1) / (2 pi) (period 1, a = 1), and the windowed speed from
    period 1 on is their mean; a slip that is still drifting shows in the list."""

    t = np.linspace(0.0, 4.0, 801)
    x = np.where(t < 1, t, 0.0)
    for k in range(1, 4):
        x = np.where(t >= k, k * (k + 1) / 2 + (k + 1) * (t - k), x)
    R = np.column_stack([x, np.zeros_like(t), np.full_like(t, 1.1)])
    om = np.tile([0.0, 1.0, 0.0], (len(t), 1))
    res = analyse_roller(t, R, om, R[0], period=1.0, radius=1.0, z_wall=0.0, s_rest=1.1, heading_deg=0.0)
    np.testing.assert_allclose(res["speed_over_w_a_per_period"], np.arange(1, 5) / (2 * math.pi), rtol=1e-9)
    np.testing.assert_allclose(res["speed_over_w_a"], 3.0 / (2 * math.pi), rtol=1e-9)
    # still drifting: the last period (4) is 1/3 faster than the one before (3)
    assert res["speed_change_last_period"] == pytest.approx(1.0 / 3.0, rel=1e-9)
    from jaxsph.reproduce import _slip_caveats

    assert "+33 % on the one before: not settled" in _slip_caveats(res)
    steady = analyse_roller(t, np.column_stack([t, 0 * t, 0 * t + 1.1]), om, R[0], period=1.0, radius=1.0,
                            z_wall=0.0, s_rest=1.1, heading_deg=0.0)
    assert abs(steady["speed_change_last_period"]) < 1e-9 and _slip_caveats(steady) == ""


def test_pair_closest_approach_uses_the_minimum_image_and_flags_a_met_pair():
    """Two rollers on parallel lanes 1.5 a apart across the periodic y side (at y = 0.25 and 8.75 in
    a 10-wide cell), running opposite ways along x in a 6-wide cell, meet head on at t = 1.5:
    the closest approach is 1.5 a (minimum image), and the report row says the pair met."""
    from jaxsph.reproduce import _slip_caveats

    t = np.linspace(0.0, 3.0, 3001)
    box = (6.0, 10.0, 5.0)
    R0 = np.column_stack([np.mod(t, 6.0), np.full_like(t, 0.25), np.ones_like(t)])
    R1 = np.column_stack([np.mod(3.0 - t, 6.0), np.full_like(t, 8.75), np.ones_like(t)])
    per = pair_closest_approach(t, R0, R1, period=1.0, radius=1.0, box=box)
    assert len(per) == 3
    assert per[1] == pytest.approx(1.5, abs=2e-3)  # they pass at t = 1.5
    # at the period ends t = 1 and 2 they are 1 a apart along x: sqrt(1 + 1.5^2) a
    assert per[0] == pytest.approx(math.sqrt(3.25), abs=2e-3) and per[2] == pytest.approx(math.sqrt(3.25), abs=2e-3)
    note = _slip_caveats({"pair_closest_approach_over_a_per_period": per, "window_periods": [1, 3]})
    assert "came within 1.50 a" in note
    apart = pair_closest_approach(t, R0, R1 + np.array([0.0, -3.5, 0.0]), period=1.0, radius=1.0, box=box)
    assert min(apart) == pytest.approx(5.0, abs=1e-9)  # lanes 5 a apart never meet
    assert _slip_caveats({"pair_closest_approach_over_a_per_period": apart, "window_periods": [1, 3]}) == ""


@pytest.mark.parametrize("drive", ["spin_held", "translate"])
def test_wall_rolling_reference_adds_the_contact_friction_that_friction_forces_exerts(drive, x64):
    """The reference's friction terms (+zeta on f_tt and f_tr per 6 pi mu a, +3/4 zeta on f_rr per
    8 pi mu a^3) are the resistances that friction_forces exerts on a held sphere (load factor 1):
    spun at Omega y (force along +x, torque against the spin) or translated at U x (force against
    U, torque along +y)."""

    zeta, mu, a, gap = 0.83, 1.3, 1.0, 0.1
    wall = contact.make_wall(0.0, 0.0, h_res=1.0, lubrication="film", friction=zeta, friction_height=a * (1 + gap),
                             dtype="float64")
    R = jnp.asarray([[0.0, 0.0, a * (1 + gap)]], jnp.float64)
    ref1, ref0 = (np.asarray(wall_rolling_reference(gap, drive, z)) for z in (zeta, 0.0))
    if drive == "spin_held":
        F, T = contact.friction_forces(R, jnp.zeros((1, 3)), jnp.asarray([[0.0, 1.0, 0.0]]), a, wall, mu)
        got = [float(F[0, 0]) / (6 * math.pi * mu * a**2), -float(T[0, 1]) / (8 * math.pi * mu * a**3)]
    else:
        F, T = contact.friction_forces(R, jnp.asarray([[1.0, 0.0, 0.0]]), jnp.zeros((1, 3)), a, wall, mu)
        got = [-float(F[0, 0]) / (6 * math.pi * mu * a), float(T[0, 1]) / (6 * math.pi * mu * a**2)]
    np.testing.assert_allclose(got, ref1 - ref0, rtol=1e-12)


def test_single_roller_pair_is_the_lone_roller_and_its_image_turned_about_z():
    """pair=True doubles the cell along y and adds roller 1 at (x, y + box_y) with the moment
    turned 180 deg about z: centres, moments, member counts and the fluid lattice map onto each
    other under that rotation about the cell centre (so the pair pushes no net momentum)."""
    one = roller_cases.single_roller(n_radius=2)
    two = roller_cases.single_roller(n_radius=2, pair=True)
    assert two.static.box[1] == 2 * one.static.box[1] and two.static.box[0] == one.static.box[0]
    R = np.asarray(two.state.colloids.R, np.float64)
    Lx, Ly = two.static.box[:2]
    np.testing.assert_allclose(R[1, :2], [Lx - R[0, 0], Ly - R[0, 1]], atol=1e-5)
    np.testing.assert_allclose(R[1, 1] - R[0, 1], one.static.box[1], atol=1e-5)
    m = np.asarray(two.bodies.moment_body, np.float64)
    np.testing.assert_allclose(m[1], m[0] * [-1.0, -1.0, 1.0], rtol=1e-6)
    np.testing.assert_allclose(m[0], np.asarray(one.bodies.moment_body, np.float64)[0], rtol=1e-6)
    assert two.static.n_colloid == 2 * one.static.n_colloid and two.static.n_fluid == 2 * one.static.n_fluid

    P = two.state.sim.particles
    r = np.asarray(P.r, np.float64)[np.asarray(P.kind) == S.FLUID]
    turned = np.column_stack([(Lx - r[:, 0]) % Lx, (Ly - r[:, 1]) % Ly, r[:, 2]])
    key = lambda x: np.round(x, 4)[np.lexsort(np.round(x, 4).T)]
    np.testing.assert_allclose(key(turned), key(r), atol=2e-4)


def _initial_hydro_force_z(sc):
    """Vertical SPH force on each colloid of a scene's initial state."""

    return initial_hydro_force(sc)[:, 2]


def test_pressure_closure_removes_the_push_of_a_uniform_pressure_into_the_wall():
    """A uniform pressure exerts no net force on a closed body. No SPH fluid particle fits in the
    rest gap under a sphere near the wall (0.096 a < dx), so the plain pair-force reaction pushes a
    held sphere down by ~0.5 a^2 per unit of pressure; pressure_closure removes it (rigid docstring)."""
    sc = roller_cases.wall_rolling(n_radius=2, gap=0.096, drive="spin_held", omega=1e-6, box_x=8.0, box_y=4.0,
                                   box_z=3.0, c_ratio=1e7, pair=False)
    sc = sc._replace(params=sc.params._replace(p_background=jnp.asarray(1.0, sc.params.c0.dtype)))
    plain = _initial_hydro_force_z(sc)
    closed = _initial_hydro_force_z(sc._replace(static=dataclasses.replace(sc.static, pressure_closure=True)))
    assert plain[0] < -0.2  # the artefact the closure is for (-0.53 a^2 at 3 dx)
    assert abs(closed[0]) < 1e-3 * abs(plain[0])


def test_pressure_closure_gives_a_buoyancy_that_does_not_depend_on_the_depth():
    """Hydrostatic start of the lone roller: the vertical SPH force is the buoyancy rho g V (4.19 in
    scene units). Without the closure the fluid missing from the gap takes its pressure share away,
    so the force depends on the depth of the lid (3 dx: 0.36 and 0.61 rho g V at 5 a and 3 a); with it the
    force is the same at both depths and 85 % of rho g V in this 4 x 4 a cell (the gap's share of the
    pressure gradient is what is left, so it stays below rho g V; 69 % at 2 dx, 90 % at 4 dx:
    experiments/rollers/roller_pressure_closure.py)."""
    rho_g_v = 4.0 / 3.0 * math.pi
    kw = dict(n_radius=3, box_x=4.0, box_y=4.0, heading=0.0)
    plain = {bz: _initial_hydro_force_z(roller_cases.single_roller(box_z=bz, **kw))[0] for bz in (3.0, 5.0)}
    closed = {bz: _initial_hydro_force_z(roller_cases.single_roller(box_z=bz, wall=WallModel(pressure_closure=True), **kw))[0]
              for bz in (3.0, 5.0)}
    assert plain[5.0] < 0.7 * rho_g_v and plain[3.0] - plain[5.0] > 0.1 * rho_g_v
    assert abs(closed[3.0] - closed[5.0]) < 0.01 * rho_g_v
    assert 0.8 < closed[5.0] / rho_g_v < 1.0
    with pytest.raises(ConfigError, match="pressure_closure") as e:
        WallModel(pressure_closure="yes")
    assert "\n" not in str(e.value)


def test_background_pressure_option_sets_the_tait_offset_and_the_closure_ignores_it():
    """scene.wall.background_pressure is in units of rho0 c0^2. With the pressure closure on, a uniform
    offset of the fluid pressure must not change the SPH force on the roller at the hydrostatic
    start; without the closure the same offset pushes it into the wall (the gap artefact)."""
    kw = dict(n_radius=2, box_x=4.0, box_y=4.0, box_z=3.0, heading=0.0)
    frac = 0.0065
    scenes = {(c, f): roller_cases.single_roller(wall=WallModel(background_pressure=f, pressure_closure=c), **kw)
              for c in (False, True) for f in (0.0, frac)}
    sc = scenes[True, frac]
    rho_c2 = float(sc.params.rho0) * float(sc.params.c0) ** 2
    assert float(sc.params.p_background) == pytest.approx(frac * rho_c2, rel=1e-6)
    fz = {key: _initial_hydro_force_z(s)[0] for key, s in scenes.items()}
    rho_g_v = 4.0 / 3.0 * math.pi
    assert abs(fz[True, frac] - fz[True, 0.0]) < 0.01 * rho_g_v  # measured 1e-6
    assert fz[False, frac] - fz[False, 0.0] < -0.5 * rho_g_v  # frac rho0 c0^2 ~ 17 rho g a here; measured -18.9
    for bad in (-0.01, float("nan"), "high"):
        with pytest.raises(ConfigError, match="background_pressure") as e:
            WallModel(background_pressure=bad)
        assert "\n" not in str(e.value)


def test_full_roller_preset_builds_the_wall_model_into_the_scene():
    """single_roller(**FULL_ROLLER.kwargs()) passes the preset's WallModel as ``wall``: the contact
    friction (zeta 0.94, load cap 1, load factor 1 at the rest height), the pressure closure, the
    volume hold and the background pressure reach Wall, Static and Params; the default WallModel is
    the builder's default scene (the same arrays), and roller_ensemble keeps its lid contact."""
    from jaxsph.scenes import presets

    kw = presets.FULL_ROLLER.kwargs()
    assert kw["wall"] is presets.FULL_ROLLER.wall and "wall_friction" not in kw
    sc = roller_cases.single_roller(n_radius=2, **kw)
    w = sc.ext.wall
    assert float(w.friction) == pytest.approx(0.94, rel=1e-6) and float(w.friction_load_max) == 1.0
    assert float(w.friction_height) == pytest.approx(contact.rest_height(1.0, 10.0, 1.0), rel=1e-6)
    assert w.z_top is None and float(w.h_res) == pytest.approx(contact.FILM_H_RES, rel=1e-6)
    assert sc.static.pressure_closure is True and sc.static.conserve_volume is True
    assert float(sc.params.p_background) == pytest.approx(0.0065 * float(sc.params.rho0 * sc.params.c0**2), rel=1e-6)
    plain, default = roller_cases.single_roller(n_radius=2), roller_cases.single_roller(n_radius=2, wall=WallModel())
    for x, y in zip(jax.tree_util.tree_leaves(plain), jax.tree_util.tree_leaves(default)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    assert plain.static == default.static and plain.ext.wall.friction is None
    assert presets.FULL_ROLLER.with_wall(wall_friction=1.24).wall == dataclasses.replace(presets.FULL_ROLLER.wall,
                                                                                         wall_friction=1.24)
    ens = roller_cases.roller_ensemble(n_colloids=4, n_lateral=16, n_height=5)
    assert ens.ext.wall.z_top is not None
