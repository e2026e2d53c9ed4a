"""Rigid colloids coupled to the fluid: momentum, rigid members, torque on a spun disk (coarse),
magnetic torque sign, differentiability, configuration errors. The validation cases against
published / reference numbers are in test_colloid_validation.py."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.colloids import rigid

from jaxsph.validation import colloids as validation_colloids
from jaxsph.errors import ConfigError
from jaxsph.scenes.colloid_cases import colloid_box
from jaxsph.sph.timestep import time_step_limits
from jaxsph.sph.fluid import tait_pressure
from jaxsph.scenes.colloid_cases import rotating_sphere


def _sim(sc, **kw):
    dt = time_step_limits(sc.state.sim, sc.params, sc.static)["dt"]
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt, **kw)
    return sim, sim.allocate(sc.state), dt


def test_fluid_plus_colloids_conserve_linear_momentum():
    sc = colloid_box(dim=2, n=40)
    sim, nbrs, _ = _sim(sc)
    p0 = np.asarray(rigid.total_momentum(sc.state, sc.static, sc.bodies), np.float64)
    P = sc.state.sim.particles
    nf = sc.static.n_fluid
    scale = float(jnp.sum(P.mass[:nf] * jnp.linalg.norm(P.v[:nf], axis=-1)))
    out, _, _ = sim.advance(sc.state, nbrs, 300)
    p1 = np.asarray(rigid.total_momentum(out, sc.static, sc.bodies), np.float64)
    assert np.abs(p1 - p0).max() / scale < 1e-5, (p0, p1)
    # the colloids really exchanged momentum with the fluid (drag slowed them by > 30 %)
    V0 = np.asarray(sc.state.colloids.V)
    V1 = np.asarray(out.colloids.V)
    assert np.all(np.linalg.norm(V1, axis=1) < 0.7 * np.linalg.norm(V0, axis=1))
    assert np.all(np.abs(np.asarray(out.colloids.f_hydro)) > 0)


def test_members_move_rigidly():
    sc = colloid_box(dim=2, n=40)
    sim, nbrs, _ = _sim(sc)
    out, _, _ = sim.advance(sc.state, nbrs, 50)
    col, b, st = out.colloids, sc.bodies, sc.static
    r = np.asarray(out.sim.particles.r[st.colloid_slice])
    v = np.asarray(out.sim.particles.v[st.colloid_slice])
    R = np.asarray(col.R)[np.asarray(b.member_of)]
    arm = r - R
    arm -= np.asarray(st.box) * np.round(arm / np.asarray(st.box))
    # distances to the centre are the body-frame ones, velocities V + Omega x arm
    np.testing.assert_allclose(np.linalg.norm(arm, axis=1), np.linalg.norm(np.asarray(b.offsets), axis=1),
                               atol=1e-5)
    om = np.asarray(col.omega)[np.asarray(b.member_of)]
    v_rigid = np.asarray(col.V)[np.asarray(b.member_of)] + om[:, None] * np.stack([-arm[:, 1], arm[:, 0]], 1)
    np.testing.assert_allclose(v, v_rigid, atol=1e-5)


def test_rotating_disk_torque_coarse():
    """Disk spun at fixed Omega in a circular outer wall (R_o = 3 a), a = 4 dx: torque within 10 % of
    4 pi mu Omega a^2 R_o^2 / (R_o^2 - a^2) (measured 8.7 % low: the lattice disk's no-slip surface
    sits inside r = a at this resolution; 2.7 % at a = 8 dx, the 5 % acceptance resolution, in
    tests/validation/test_colloid_validation.py)."""
    res = validation_colloids.rotating_sphere(n_radius=4)
    assert res["error"] < 0.10, res
    assert res["torque"] > 0


def test_magnetic_torque_turns_moment_towards_field():
    # moment along x, field b0 sin(2 pi f t) along +y (positive for t < 1/(2f)): m x B = +z
    sc = colloid_box(dim=2, n=32, centres=((0.5, 0.5),), velocities=((0.0, 0.0),), U=0.05, radius=0.15,
                     moment=1e-3, b0=0.05, freq=0.05, field_axis="y")
    sim, nbrs, _ = _sim(sc)
    out, _, _ = sim.advance(sc.state, nbrs, 100)
    assert float(out.colloids.omega[0]) > 0
    assert float(out.colloids.orient[0]) > 0
    # and the fluid is dragged along: hydrodynamic torque opposes the spin
    assert float(out.colloids.t_hydro[0]) < 0


def test_coupled_rollout_is_differentiable():
    sc = colloid_box(dim=2, n=16, centres=((0.5, 0.5),), velocities=((0.2, 0.0),), radius=0.25)
    dt = time_step_limits(sc.state.sim, sc.params, sc.static)["dt"]
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt)
    nbrs = sim.neighbor_fn.allocate(sc.state.sim.particles.r, extra_capacity=8)
    roll = rigid.make_coupled_rollout(sc.static, sc.bodies, 10)

    def speed(nu):
        cs, _, _ = roll(sc.state, nbrs, sc.params._replace(nu=nu), sc.ext, dt)
        return cs.colloids.V[0, 0]

    g = float(jax.jit(jax.grad(speed))(sc.params.nu))
    assert np.isfinite(g) and g < 0  # more viscous -> slower colloid


# ----------------------------------------------------------------------------- config errors
@pytest.mark.parametrize("kw,match", [
    (dict(centres=((0.3, 0.3), (0.35, 0.3))), "overlap"),
    (dict(radius=0.001), "too small to hold any member"),
    (dict(moment=-1.0), "moment"),
    (dict(field_axis="q"), "field_axis"),
    (dict(dim=2, field_axis="z"), "field_axis"),
])
def test_colloid_box_bad_inputs(kw, match):
    with pytest.raises(ConfigError, match=match):
        colloid_box(n=16, **kw)


def test_colloid_outside_domain_is_refused():
    fluid = np.stack(np.meshgrid(np.arange(10) + 0.5, np.arange(10) + 0.5, indexing="ij"), -1).reshape(-1, 2)
    with pytest.raises(ConfigError, match="not inside the fluid domain"):
        rigid.carve(fluid, [[9.0, 5.0]], 2.0, (20.0, 20.0), 1.0, 2, (False, False))
    with pytest.raises(ConfigError, match="not inside the fluid domain"):
        rigid.carve(fluid, [[15.0, 5.0]], 2.0, (20.0, 20.0), 1.0, 2, (True, True))


def test_messages_are_one_line():
    for kw in [dict(centres=((0.3, 0.3), (0.35, 0.3))), dict(radius=0.001), dict(moment=-1.0),
               dict(field_axis="q")]:
        with pytest.raises(ConfigError) as e:
            colloid_box(n=16, **kw)
        assert "\n" not in str(e.value)


# shear spin, Stokes drag and the periodic-array references: tests/validation/test_colloid_validation.py


def test_3d_colloids_conserve_momentum_and_keep_unit_quaternions():
    sc = colloid_box(dim=3, n=12, radius=0.2, centres=((0.3, 0.3, 0.3), (0.7, 0.7, 0.7)),
                     velocities=((0.3, 0.1, 0.0), (-0.3, 0.0, 0.1)))
    sc = sc._replace(state=sc.state._replace(colloids=sc.state.colloids._replace(
        omega=jnp.asarray([[0.0, 0.0, 2.0], [1.0, 0.0, 0.0]], sc.state.colloids.omega.dtype))))
    sim, nbrs, _ = _sim(sc)
    p0 = np.asarray(rigid.total_momentum(sc.state, sc.static, sc.bodies), np.float64)
    P = sc.state.sim.particles
    nf = sc.static.n_fluid
    scale = float(jnp.sum(P.mass[:nf] * jnp.linalg.norm(P.v[:nf], axis=-1)))
    out, _, _ = sim.advance(sc.state, nbrs, 100)
    p1 = np.asarray(rigid.total_momentum(out, sc.static, sc.bodies), np.float64)
    assert np.abs(p1 - p0).max() / scale < 1e-5
    q = np.asarray(out.colloids.orient)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-6)
    assert np.all(np.abs(q[:, 0]) < 1.0 - 1e-6)  # they did turn
    # 3D torque on a spinning sphere opposes its spin
    assert float(out.colloids.t_hydro[0, 2]) < 0 and float(out.colloids.t_hydro[1, 0]) < 0


def test_conserve_volume_stops_the_mean_pressure_rise_around_a_spun_disk():
    """A disk spun at fixed Omega inside a concentric fixed wall (2D circular Couette, a = 6 dx,
    R_o = 3 a, the closed cell of ``validation_colloids.rotating_sphere``), to t = 0.4 R_o^2 / nu.
    Plain continuity: the fluid's mean pressure rises to 2.4e-4 rho0 c0^2 (and is still speeding
    up) although nothing enters or leaves the cell. With Static.conserve_volume the SPH volume
    stays within 1e-6 (float32) and the mean pressure within 2e-5 rho0 c0^2, and the torque on
    the disk, which a uniform pressure does not change, is the same within 0.5 % (measured 0.04 %)."""
    import dataclasses

    out = {}
    for on in (False, True):
        sc = rotating_sphere(dim=2, n_radius=6, omega=0.1)
        sc = sc._replace(static=dataclasses.replace(sc.static, conserve_volume=on))
        sim, nbrs, dt = _sim(sc, record=lambda cs: cs.colloids.t_hydro[0])
        nf = sc.static.n_fluid
        cs, nbrs, torque = sim.advance(sc.state, nbrs, int(3.6 / dt))
        rho = lambda s: np.asarray(s.sim.particles.rho[:nf], np.float64)
        mass = np.asarray(sc.state.sim.particles.mass[:nf], np.float64)
        p = float(np.mean(np.asarray(tait_pressure(cs.sim.particles.rho[:nf], sc.params))))
        out[on] = dict(p=p / float(sc.params.rho0 * sc.params.c0**2),
                       dvol=np.sum(mass / rho(cs)) / np.sum(mass / rho(sc.state)) - 1,
                       torque=float(np.mean(np.asarray(torque)[-100:])))
    assert out[False]["p"] > 1e-4, out
    assert abs(out[True]["p"]) < 2e-5 and abs(out[True]["dvol"]) < 1e-6, out
    assert abs(out[True]["torque"] / out[False]["torque"] - 1) < 5e-3, out
