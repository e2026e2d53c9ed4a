"""The no-slip-wall Stokes flow of point forces and torques (jaxsph.colloids.wall_flow), float64.

Checks the Green's function against properties it must have whatever its closed form: zero on
the wall, divergence-free, reciprocal (G_ij(x, y) = G_ji(y, x), Lorentz), the free Oseen tensor
far above the wall and Blake's far field near it; the torque part against a separately derived
closed form of the wall rotlet (Blake & Chwang 1974); and the rollers' flow on a turning ring.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.colloids import wall_flow as W

A = 60e-6  # roller radius [m]


@pytest.fixture(autouse=True)
def _float64(x64):
    yield


def _points(rng, n, scale):
    p = rng.normal(size=(n, 3)) * scale
    p[:, 2] = np.abs(p[:, 2]) + 0.3 * A
    return jnp.asarray(p)


def test_green_function_no_slip_divergence_free_and_reciprocal():
    rng = np.random.default_rng(0)
    y = jnp.array([0.0, 0.0, A])
    f = jnp.array([1.0, 0.3, -0.5])
    for x, x2 in zip(_points(rng, 4, 5 * A), _points(rng, 4, 5 * A)):
        g = W.blake_tensor(x, x2)
        np.testing.assert_allclose(g, W.blake_tensor(x2, x).T, rtol=1e-12, atol=1e-12 * float(jnp.abs(g).max()))
        jac = jax.jacfwd(lambda p: W.point_flow(p, y, f, A * jnp.array([0.2, -1.0, 0.4])))(x)
        scale = float(jnp.abs(jac).max())
        assert abs(float(jnp.trace(jac))) < 1e-10 * scale
        on_wall = x.at[2].set(0.0)
        assert float(jnp.abs(W.point_flow(on_wall, y, f, A * jnp.array([0.2, -1.0, 0.4]))).max()) < 1e-12 * scale * A


def test_free_space_limit_and_blake_far_field():
    # far above the wall (h = 1e5 a, the wall's share ~ r / h = 1e-5): the Oseen tensor and the free rotlet L x r / r^3
    y = jnp.array([0.0, 0.0, 1e5 * A])
    r = A * jnp.array([0.7, -0.3, 0.5])
    rn = jnp.linalg.norm(r)
    np.testing.assert_allclose(W.blake_tensor(y + r, y), jnp.eye(3) / rn + jnp.outer(r, r) / rn**3, rtol=1e-4)
    lvec = jnp.array([0.2, 1.0, 0.4])
    np.testing.assert_allclose(W.point_flow(y + r, y, jnp.zeros(3), lvec), jnp.cross(lvec, r) / rn**3, rtol=1e-4)
    # a force F parallel to the wall at height h, seen at rho >> h, z: u = 12 h z rho (rho . F) / rho^5
    # (Blake 1971's far field, 8 pi mu times), parallel to the wall; 200 a away it holds to 0.1 %
    h, z, rho = A, 2 * A, 200 * A
    f = jnp.array([1.0, 0.0, 0.0])
    for ang in (0.3, 1.1, 2.5):
        x = jnp.array([rho * np.cos(ang), rho * np.sin(ang), z])
        u = W.blake_tensor(x, jnp.array([0.0, 0.0, h])) @ f
        pred = 12 * h * z * x[:2] * (x[:2] @ f[:2]) / rho**5
        np.testing.assert_allclose(u[:2], pred, rtol=2e-3)
        assert abs(float(u[2])) < 0.02 * float(jnp.linalg.norm(pred))


def _wall_rotlet_at_source_height(rho, omega, h):
    """In-plane flow at height h of a rotlet of torque 8 pi mu a^3 Omega (a^3 = 1 here) at height
    h above a no-slip wall, rho the in-plane offset from the source: 6 h rho (rho . (Omega x z))/R^5,
    R^2 = rho^2 + 4 h^2 (the closed form of Blake's image system at the source height)."""
    q = jnp.array([omega[1], -omega[0]])  # Omega x z, in-plane part
    big2 = rho @ rho + 4.0 * h * h
    return 6.0 * h * rho * (rho @ q) / big2**2.5


def test_torque_part_is_the_closed_form_wall_rotlet():
    """At another roller's centre height the torque's flow is the closed form of the wall rotlet."""
    rng = np.random.default_rng(5)
    for dist in (2.05, 4.0, 15.0):
        phi = rng.uniform(0, 2 * np.pi)
        om = jnp.asarray(rng.normal(size=3) * 100.0).at[2].set(0.0)
        rho = jnp.array([dist * A * np.cos(phi), dist * A * np.sin(phi)])
        u_ref = A**3 * _wall_rotlet_at_source_height(rho, om, A)
        x = jnp.array([rho[0], rho[1], A])
        u = W.point_flow(x, jnp.array([0.0, 0.0, A]), jnp.zeros(3), A**3 * om)
        np.testing.assert_allclose(u[:2], u_ref, rtol=1e-9)


def test_roller_flow_is_the_sum_of_its_force_and_torque():
    rng = np.random.default_rng(2)
    r = jnp.asarray(rng.normal(size=(3, 2)) * 4 * A)
    v = jnp.asarray(rng.normal(size=(3, 2)) * 1e-3)
    pts = _points(rng, 5, 6 * A)
    alpha_s = 0.3
    u = W.roller_flow(pts, r, v, A, alpha_s)
    ref = np.zeros((5, 3))
    for j in range(3):
        y = jnp.array([r[j, 0], r[j, 1], A])
        v3 = jnp.array([v[j, 0], v[j, 1], 0.0])
        om = jnp.cross(jnp.array([0.0, 0.0, 1.0]), v3) / (alpha_s * A)
        # the rolling kinematics the torque was built from: v = alpha_s a Omega x z
        np.testing.assert_allclose(alpha_s * A * jnp.cross(om, jnp.array([0.0, 0.0, 1.0])), v3, rtol=1e-12)
        for i in range(5):
            ref[i] += np.asarray(W.point_flow(pts[i], y, 0.75 * A * v3, A**3 * om))
    np.testing.assert_allclose(u, ref, rtol=1e-10)
    # inside a roller (0.5 a from a centre) there is no fluid: NaN, not a number from the singularity
    probe = jnp.array([[r[0, 0] + 0.5 * A, r[0, 1], A]])
    assert np.isnan(np.asarray(W.roller_flow(probe, r, v, A, alpha_s))).all()


def test_a_turning_ring_of_rollers_turns_the_fluid_the_same_way():
    """32 rollers on a ring of radius 20 a, each rolling anticlockwise along the ring at 1 mm/s
    (alpha_s = 0.3: their tops move at v + Omega a = 4.33 mm/s): at 3 a above the wall the fluid
    over the ring turns anticlockwise, slower than the rollers' tops (measured 1.7-1.9 mm/s)."""
    n, big = 32, 20 * A
    ang = 2 * np.pi * np.arange(n) / n
    r = jnp.asarray(big * np.stack([np.cos(ang), np.sin(ang)], 1))
    v = jnp.asarray(1e-3 * np.stack([-np.sin(ang), np.cos(ang)], 1))
    phis = np.linspace(0, 2 * np.pi, 7, endpoint=False) + 0.05
    pts = jnp.asarray(np.stack([big * np.cos(phis), big * np.sin(phis), np.full(7, 3 * A)], 1))
    u = W.roller_flow(pts, r, v, A, 0.3)
    vt, rho = W.azimuthal_component(pts, u, jnp.zeros(2))
    np.testing.assert_allclose(rho, big, rtol=1e-12)
    assert np.all(np.asarray(vt) > 0.2e-3) and np.all(np.asarray(vt) < (1.0 + 1.0 / 0.3) * 1e-3), np.asarray(vt)
