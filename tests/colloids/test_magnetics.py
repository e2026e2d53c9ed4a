"""Dipole, steric and confinement terms against closed forms (float64 via the x64 fixture)."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.colloids import magnetics as mag
from jaxsph import units
from jaxsph.cli import main
from jaxsph.validation.colloids import dipole_pair, dipole_reference

MU0 = 4e-7 * math.pi
M_TABLE2 = 2e-8  # 2e-5 emu in A m^2


def ref_force_field(pos, m):
    """Independent double loop (numpy float64) of the SI point-dipole force and field (the
    reference of ``jaxsph validate dipole_pair``; it does not use ``magnetics``)."""
    return dipole_reference(pos, m)


def random_config(seed, n=7, dim=3):
    rng = np.random.default_rng(seed)
    pos = rng.uniform(-400e-6, 400e-6, size=(n, dim))
    m = rng.normal(size=(n, dim))
    m *= M_TABLE2 / np.linalg.norm(m, axis=1, keepdims=True)
    return pos, m


@pytest.mark.parametrize("dim", [2, 3])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_force_field_closed_form(x64, seed, dim):
    pos, m = random_config(seed, dim=dim)
    f_ref, b_ref = ref_force_field(pos, m)
    f = np.asarray(mag.dipole_forces(jnp.asarray(pos), jnp.asarray(m)))
    b = np.asarray(mag.dipole_fields(jnp.asarray(pos), jnp.asarray(m)))
    np.testing.assert_allclose(f, f_ref, rtol=1e-6, atol=1e-6 * np.abs(f_ref).max())
    np.testing.assert_allclose(b, b_ref, rtol=1e-6, atol=1e-6 * np.abs(b_ref).max())


@pytest.mark.parametrize("dim", [2, 3])
def test_force_is_minus_grad_energy(x64, dim):
    pos, m = random_config(3, dim=dim)
    pos, m = jnp.asarray(pos), jnp.asarray(m)
    g = jax.grad(mag.dipole_energy)(pos, m)
    f = mag.dipole_forces(pos, m)
    np.testing.assert_allclose(np.asarray(f), -np.asarray(g), rtol=1e-6, atol=1e-9 * np.abs(f).max())
    assert np.all(np.isfinite(np.asarray(jax.grad(mag.dipole_energy, argnums=1)(pos, m))))


def test_field_is_minus_grad_energy_wrt_moment(x64):
    """B at j = -dU/dm_j, the field that enters the torque m x B."""
    pos, m = map(jnp.asarray, random_config(4))
    g = jax.grad(mag.dipole_energy, argnums=1)(pos, m)
    np.testing.assert_allclose(np.asarray(mag.dipole_fields(pos, m)), -np.asarray(g), rtol=1e-6,
                               atol=1e-9 * float(jnp.abs(g).max()))


def test_torque_is_minus_derivative_of_energy_under_rotation(x64):
    """T_j . n = -dU/dalpha for m_j rotated by alpha about n (sign check of m x B)."""
    pos, m = map(jnp.asarray, random_config(5))
    b_ext = jnp.array([0.3e-3, -1.0e-3, 2e-3])
    torque = mag.dipole_torques(pos, m, b_ext)
    j, n_axis = 2, jnp.array([0.6, 0.0, 0.8])

    def energy(alpha):
        k = n_axis
        mj = m[j]
        rot = mj * jnp.cos(alpha) + jnp.cross(k, mj) * jnp.sin(alpha) + k * (k @ mj) * (1 - jnp.cos(alpha))
        mm = m.at[j].set(rot)
        return mag.dipole_energy(pos, mm) + mag.zeeman_energy(mm, b_ext)

    np.testing.assert_allclose(float(torque[j] @ n_axis), -float(jax.grad(energy)(0.0)), rtol=1e-6)
    np.testing.assert_allclose(np.asarray(torque), np.asarray(jnp.cross(m, mag.dipole_fields(pos, m) + b_ext)),
                               rtol=1e-12)


def test_2d_torque_is_z_of_3d(x64):
    pos, m = random_config(6, dim=2)
    b = jnp.array([1e-3, 2e-4])
    t2 = mag.dipole_torques(jnp.asarray(pos), jnp.asarray(m), b)
    pad = lambda x: np.concatenate([x, np.zeros((len(x), 1))], axis=1)
    t3 = mag.dipole_torques(jnp.asarray(pad(pos)), jnp.asarray(pad(m)), jnp.array([1e-3, 2e-4, 0.0]))
    np.testing.assert_allclose(np.asarray(t2), np.asarray(t3[:, 2]), rtol=1e-10)
    np.testing.assert_allclose(np.asarray(t3[:, :2]), 0.0, atol=1e-30)


def _pair(d, m_dir):
    pos = jnp.array([[0.0, 0.0, 0.0], [d, 0.0, 0.0]])
    m = M_TABLE2 * jnp.array([m_dir, m_dir])
    return mag.dipole_forces(pos, m)


def test_design_numbers_side_by_side_and_head_to_tail(x64):
    d = 120e-6
    f_side = _pair(d, [0.0, 0.0, 1.0])
    f_head = _pair(d, [1.0, 0.0, 0.0])
    # particle 1 sits at +x: repulsion pushes it to +x, attraction to -x
    assert float(f_side[1, 0]) == pytest.approx(5.79e-7, rel=1e-3)
    assert float(f_head[1, 0]) == pytest.approx(-2 * 5.79e-7, rel=1e-3)
    assert float(f_side[1, 0]) == pytest.approx(3 * MU0 * M_TABLE2**2 / (4 * math.pi * d**4), rel=1e-12)


def test_lab_units_agree_with_si(x64):
    m_si = units.emu_to_Am2(2e-5)
    d_si = units.um_to_m(120.0)
    f_lab = mag.dipole_forces(jnp.array([[0.0, 0.0], [d_si, 0.0]]), m_si * jnp.array([[0.0, 1.0], [0.0, 1.0]]))
    f_si = mag.dipole_forces(jnp.array([[0.0, 0.0], [120e-6, 0.0]]), 2e-8 * jnp.array([[0.0, 1.0], [0.0, 1.0]]))
    np.testing.assert_allclose(np.asarray(f_lab), np.asarray(f_si), rtol=1e-12)
    assert units.parse_quantity("50 Oe", "field") == pytest.approx(float(mag.ac_field(0.25 / 40, 5e-3, 40.0,
                                                                                    jnp.array([0.0, 1.0]))[1]))


def test_newton_third_law(x64):
    pos, m = map(jnp.asarray, random_config(7, n=9))
    f = mag.dipole_forces(pos, m) + mag.steric_forces(pos, M_TABLE2, 60e-6)
    scale = float(jnp.abs(mag.dipole_forces(pos, m)).max())
    np.testing.assert_allclose(np.asarray(jnp.sum(f, axis=0)), 0.0, atol=1e-10 * scale)


def test_moment_relaxes_towards_static_field(x64):
    """Overdamped rotation with the torque m x B turns the moment onto B (energy decreases)."""
    b = jnp.array([0.0, 0.0, 5e-3])
    u = jnp.array([[1.0, 0.0, 0.1]]) / jnp.sqrt(1.01)
    alpha_r, dt = 5.4e-15, 1e-6

    def body(u, _):
        omega = mag.magnetic_torques(M_TABLE2 * u, b) / alpha_r
        u = u + dt * jnp.cross(omega, u)
        u = u / jnp.linalg.norm(u)
        return u, mag.zeeman_energy(M_TABLE2 * u, b)

    u, energies = jax.lax.scan(body, u, None, length=2000)
    assert float(u[0, 2]) > 0.999
    assert np.all(np.diff(np.asarray(energies)) <= 1e-25)


def test_steric_force_minus_grad_and_contact(x64):
    a = 60e-6
    pos, _ = random_config(8, n=6, dim=2)
    pos = jnp.asarray(pos) * 0.5
    g = jax.grad(mag.steric_energy)(pos, M_TABLE2, a)
    f = mag.steric_forces(pos, M_TABLE2, a)
    np.testing.assert_allclose(np.asarray(f), -np.asarray(g), rtol=1e-6, atol=1e-12 * float(jnp.abs(f).max()))
    # at contact (r = 2a) steric repulsion balances the head-to-tail attraction exactly
    for d, ratio in [(2 * a, 1.0), (3 * a, (2 / 3) ** 21)]:
        two = jnp.array([[0.0, 0.0], [d, 0.0]])
        fs = mag.steric_forces(two, M_TABLE2, a)[1, 0]
        fd = mag.dipole_forces(two, M_TABLE2 * jnp.array([[1.0, 0.0], [1.0, 0.0]]))[1, 0]
        assert float(fs / -fd) == pytest.approx(ratio, rel=1e-9)


def test_confinement_gravity_wall(x64):
    r = jnp.array([[1e-3, -2e-3], [0.0, 5e-4]])
    k = 3e-7
    np.testing.assert_allclose(np.asarray(mag.confinement_forces(r, k)),
                               -np.asarray(jax.grad(mag.confinement_energy)(r, k)), rtol=1e-12)
    a, rho_p, rho_f = 60e-6, 8900.0, 1000.0
    w = (rho_p - rho_f) * 4 / 3 * math.pi * a**3 * 9.80665
    np.testing.assert_allclose(np.asarray(mag.gravity_buoyancy_force(a, rho_p, rho_f)), [0, 0, -w], rtol=1e-12)
    assert float(mag.kappa_from_lens(a, rho_p, rho_f, 52e-3)) == pytest.approx(w / (2 * 52e-3), rel=1e-12)
    fz = mag.wall_contact_force(jnp.array([a - 1e-6, a, a + 1e-6]), a, 10.0)
    np.testing.assert_allclose(np.asarray(fz), [1e-5, 0.0, 0.0], atol=1e-18)


def test_ac_field():
    b = mag.ac_field(jnp.array([0.0, 1 / 160.0, 1 / 80.0])[:, None], 5e-3, 40.0, jnp.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(np.asarray(b[:, 2]), [0.0, 5e-3, 0.0], atol=1e-9)


def test_gradients_finite_with_coincident_self_pair_and_jit_vmap():
    pos, m = map(lambda x: jnp.asarray(x, jnp.float32), random_config(9, n=5))
    e = jax.jit(jax.vmap(mag.dipole_energy))(jnp.stack([pos, pos * 1.1]), jnp.stack([m, m]))
    assert e.shape == (2,) and np.all(np.isfinite(np.asarray(e)))
    g = jax.grad(lambda p: mag.dipole_energy(p, m) + mag.steric_energy(p, M_TABLE2, 60e-6))(pos)
    assert np.all(np.isfinite(np.asarray(g)))


def test_dipole_pair_validation_case(x64):
    """`jaxsph validate dipole_pair`: two 2e-5 emu moments side by side at 120 um repel with
    5.79e-7 N and attract with twice that head to tail; random pairs match the closed form."""
    res = dipole_pair()
    assert res["passed"] and res["error"] < 1e-6
    assert res["side_by_side_force"] == pytest.approx(5.79e-7, rel=1e-3)
    assert res["head_to_tail_force"] == pytest.approx(-2 * res["side_by_side_force"], rel=1e-12)


def test_dipole_pair_unknown_option_is_one_line_error(capsys):
    assert main(["validate", "dipole_pair", "--set", "radius=3"]) == 2
    err = capsys.readouterr().err.strip()
    assert "radius" in err and "allowed" in err and "\n" not in err


def test_pair_terms_use_the_minimum_image_in_a_periodic_box():
    """Two moments on either side of a periodic boundary (x = 0.3 and L - 0.3 d, L = 10 d)
    interact as the same pair 0.6 d apart in the open; along an open axis nothing wraps."""
    d = 1.2e-4
    m = jnp.asarray([[0.0, 0.0, 2e-8], [0.0, 0.0, 2e-8]])
    L = 10 * d
    wrapped = jnp.asarray([[0.3 * d, 0.0, 0.0], [L - 0.3 * d, 0.0, 0.0]])
    open_pair = jnp.asarray([[0.3 * d, 0.0, 0.0], [-0.3 * d, 0.0, 0.0]])
    period = jnp.asarray([L, L, 0.0])
    for f in (lambda p, **k: mag.dipole_forces(p, m, **k), lambda p, **k: mag.steric_forces(p, 2e-8, d / 2, **k),
              lambda p, **k: mag.dipole_torques(p, jnp.asarray([[1e-8, 0.0, 2e-8], [0.0, 0.0, 2e-8]]),
                                              jnp.zeros(3), **k)):
        np.testing.assert_allclose(f(wrapped, period=period), f(open_pair), rtol=2e-4)  # float32 wrap rounding
        assert float(jnp.max(jnp.abs(f(wrapped)))) < 1e-3 * float(jnp.max(jnp.abs(f(open_pair))))  # no wrap: far apart
    # z is open: a pair 9.4 d apart along z stays 9.4 d apart
    tall = jnp.asarray([[0.0, 0.0, 0.3 * d], [0.0, 0.0, 9.7 * d]])
    np.testing.assert_allclose(mag.dipole_forces(tall, m, period=period), mag.dipole_forces(tall, m), rtol=1e-6)
