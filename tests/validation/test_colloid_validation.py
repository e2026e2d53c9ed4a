"""Validation of the fluid-colloid coupling against published / independently computed Stokes results
(periodic-array drag, sedimentation, confined shear spin, rotating disk and sphere), the rigid
co-rotation identity behind the torque, angular-momentum drift, and bad colloid input.

Measured numbers per resolution: docs/notes/2026-12-24-core-history.md."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.sph import neighbors

from jaxsph.colloids import rigid

from jaxsph.validation import colloids as vc
from jaxsph.errors import ConfigError
from jaxsph.scenes import colloid_cases as cc
from jaxsph.sph.timestep import time_step_limits
from jaxsph.cli import main


# ----------------------------------------------------------------------------- references
def test_square_array_series_reproduces_sangani_acrivos_table():
    # Sangani & Acrivos (1982) Table 1: F / (mu U) = 15.56 (c = 0.05), 24.83 (c = 0.1)
    for c, table in [(0.05, 15.56), (0.10, 24.83)]:
        assert abs(4 * math.pi * vc.hasimoto_drag(c) / table - 1) < 1e-3


def test_cubic_array_series_reproduces_zick_homsy_table():
    # Zick & Homsy (1982) Table 2: K = 2.008, 2.810, 4.292 at c = 0.027, 0.064, 0.125
    for c, table in [(0.027, 2.008), (0.064, 2.810), (0.125, 4.292)]:
        assert abs(vc.hasimoto_drag_3d(c) / table - 1) < 1e-3
    # dilute limit: Stokes drag of an isolated sphere
    assert abs(vc.hasimoto_drag_3d(1e-9) - 1) < 2e-3


def test_confined_shear_reference_is_converged_and_tends_to_half_the_shear_rate():
    r8 = vc.confined_shear_reference(8.0, 8.0)
    r8_fine = vc.confined_shear_reference(8.0, 8.0, n_body=96, per_length=12)
    for k in ("torque_fixed", "resistance", "spin"):
        assert abs(r8[k] - r8_fine[k]) < 1e-6
    r20 = vc.confined_shear_reference(20.0, 20.0, per_length=6)
    # walls and neighbours matter less as they recede: unbounded values -1, -1, 1
    assert r8["spin"] < r20["spin"] < 1.0 and abs(r20["spin"] - 1) < 0.005
    assert abs(r20["torque_fixed"] + 1) < 0.01 and abs(r20["resistance"] + 1) < 0.01


# ----------------------------------------------------------------------------- torque identity
@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_rigid_corotation_exerts_no_torque(dim):
    """Body and all fluid in rigid rotation: the Newtonian stress vanishes, so must the torque
    (the Laplacian-form viscosity alone gave 1.6 x 2 mu V Omega here before the rigid-motion
    reference was introduced)."""
    sc = cc.colloid_box(dim=dim, n=12 if dim == 3 else 24, centres=((0.5,) * dim,), velocities=((0.0,) * dim,),
                        radius=0.25)
    st, b = sc.static, sc.bodies
    om = 0.3 if dim == 2 else np.array([0.1, -0.2, 0.3])
    P = sc.state.sim.particles
    d = np.asarray(P.r) - 0.5
    v = om * np.stack([-d[:, 1], d[:, 0]], -1) if dim == 2 else np.cross(om, d)
    P = P._replace(v=jnp.asarray(v, P.v.dtype))
    col = sc.state.colloids._replace(omega=jnp.asarray(np.broadcast_to(om, sc.state.colloids.omega.shape),
                                                       P.v.dtype))
    nbrs = neighbors.make_neighbor_fn(st, neighbors.default_settings(st)).allocate(P.r)
    geometry, _, forces, hydro = rigid.make_coupled_terms(st, st.n_colloid)

    @jax.jit
    def evaluate(P, col, idx, params):
        geo = geometry(P.r, idx, params)
        f = forces(geo, P.v, P.rho, P.mass, params, col.omega[b.member_of])
        _, arm, _ = rigid.member_kinematics(col, b, jnp.asarray(st.box, P.r.dtype), dim)
        return hydro(P.r, idx, f, arm, col.omega, b, params)

    F, T = evaluate(P, col, nbrs.idx, sc.params)
    scale = float(sc.params.rho0 * sc.params.nu) * float(b.volume[0]) * float(np.max(np.abs(om)))
    assert np.max(np.abs(np.asarray(T))) < 1e-5 * scale
    assert np.max(np.abs(np.asarray(F))) < 1e-5 * scale


# ----------------------------------------------------------------------------- 2D cases
def test_stokes_drag_disk_small_box():
    """Fixed disk (a = 4 dx) in a periodic 6 a box: F / ((1 - c) 4 pi mu U) within 5 % of the
    square-array series (measured -0.29 %, force balance 0.34 %), force balance within 1 %."""
    res = vc.stokes_drag(n_radius=4, box_ratio=6.0)
    assert res["passed"], res
    assert res["error"] < 0.02, res  # regression bound: the old comparison convention was 3.5 % off


def test_sedimentation_disk_small_box():
    """Free disk (a = 4 dx, density 2 rho0) settling in a periodic 6 a box: terminal speed relative to
    the fluid within 5 % of the square-array value (measured +0.21 %; +0.26 % in the 10 a box);
    total momentum stays ~0 and the disk does not spin."""
    res = vc.sedimentation(n_radius=4, box_ratio=6.0)
    assert res["passed"], res
    assert res["error"] < 0.02, res  # regression bound (measured +0.21 %)
    assert res["total_momentum_over_body_momentum"] < 1e-3
    assert res["spin_over_relative_speed"] < 1e-2
    assert res["body_velocity"] < 0 < res["fluid_superficial_velocity"]  # settles along -y, back-flow up


@pytest.mark.slow
def test_sedimentation_sphere_coarse_3d():
    """a = 3 dx, cube 4 a: terminal speed within 10 % of the simple-cubic array value (measured
    -7.2 %, as coarse as the +7.7 % drag of the same sphere); momentum stays ~0."""
    res = vc.sedimentation(dim=3, n_radius=3, box_ratio=4.0)
    assert res["error"] < 0.10, res
    assert res["total_momentum_over_body_momentum"] < 1e-3


@pytest.mark.slow
def test_sedimentation_sphere_3d():
    """a = 4 dx, cube 5 a (8000 particles, 218 s): within 5 % (measured +0.43 % at t = 10 a^2/nu)."""
    res = vc.sedimentation(dim=3, n_radius=4, box_ratio=5.0, t_end=10.0)
    assert res["passed"], res


@pytest.mark.slow
def test_sedimentation_disk_box10():
    res = vc.sedimentation(n_radius=4)
    assert res["passed"], res


def test_shear_spin_against_confined_stokes_reference():
    """Torque-free disk (a = 4 dx) at the centre of plane Couette flow, gap = period = 8 a, channel
    Re = 1: Omega within 5 % of the Stokes value for that confined periodic row (method of
    fundamental solutions, 0.971 x gamma/2) and within 5 % of gamma/2 itself."""
    res = vc.shear_spin(n_radius=4, gap_ratio=8.0, period_ratio=8.0, t_end=8.0)
    assert res["passed"], res
    assert res["error"] < 0.01, res  # against the confined reference (measured +0.15 %)
    assert abs(res["spin_over_half_shear"] - 1) < 0.05
    assert res["omega"] < 0


@pytest.mark.slow
def test_shear_spin_fine():
    """a = 6 dx, gap = period = 8 a: measured +0.16 % against the reference (0.97264 vs 0.97113)."""
    res = vc.shear_spin(n_radius=6, gap_ratio=8.0, period_ratio=8.0, t_end=8.0)
    assert res["passed"], res


@pytest.mark.slow
def test_rotating_disk_torque_at_the_case_defaults():
    """The 2D case at its defaults, a = 8 dx, R_o = 3 a: within 5 % of the circular-Couette torque
    (measured 2.7 % low; 8.7 % at a = 4 dx, 9.0 % at 6 dx, 4.9 % at 7 dx)."""
    res = vc.rotating_sphere()
    assert (res["dim"], res["n_radius"], res["outer_ratio"]) == (2, 8, 3.0)
    assert res["passed"], res


# ----------------------------------------------------------------------------- 3D cases
@pytest.mark.slow
def test_stokes_drag_sphere_coarse_3d():
    """Fixed sphere, a = 3 dx, periodic 4 a cube (~90 s on 2 busy cores): the 3D machinery against
    the simple-cubic array (measured +7.7 %: the 3 dx lattice sphere holds 1.20 x its volume;
    asserted at 10 %)."""
    res = vc.stokes_drag(dim=3, n_radius=3, box_ratio=4.0)
    assert res["error"] < 0.10, res
    assert res["steady_imbalance"] < 0.01


@pytest.mark.slow
def test_stokes_drag_sphere_3d():
    """a = 4 dx, periodic 5 a cube (8000 particles, 1171 s on 2 busy cores): within 5 % of
    Hasimoto / Sangani-Acrivos (measured -0.68 % at t = 10 a^2/nu, force balance 0.54 %)."""
    res = vc.stokes_drag(dim=3, n_radius=4, box_ratio=5.0, t_end=10.0)
    assert res["passed"], res


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="at a = 4 dx the spherical-Couette torque is more than 5 % low: the "
                   "rotational no-slip surface of a lattice sphere sits inside r = a at this resolution")
def test_rotating_sphere_3d():
    """Sphere a = 4 dx spun inside a concentric no-slip sphere R_o = 2.5 a: torque vs
    8 pi mu Omega a^3 R_o^3 / (R_o^3 - a^3) within 5 %."""
    res = vc.rotating_sphere(dim=3, n_radius=4, outer_ratio=2.5)
    assert res["passed"], res


@pytest.mark.slow
def test_rotating_sphere_3d_a5dx():
    """a = 5 dx, R_o = 2.5 a (15,408 particles, 503 s on 2 busy cores): within 5 % of the
    spherical-Couette torque (measured 2.5 % low)."""
    res = vc.rotating_sphere(dim=3, n_radius=5, outer_ratio=2.5)
    assert res["passed"], res


@pytest.mark.slow
def test_rotating_sphere_3d_coarse_sign_and_size():
    """a = 3 dx: torque opposes the spin and is within 10 % of the spherical-Couette value
    (measured +3.1 %)."""
    res = vc.rotating_sphere(dim=3, n_radius=3, outer_ratio=2.5)
    assert res["error"] < 0.10 and res["torque"] > 0, res


# ----------------------------------------------------------------------------- momentum
# linear momentum to round-off with free rotation, 2D and 3D: tests/colloids/test_rigid.py


def spin_down(dim, n_steps):
    """A free disk/sphere spun at Omega0 in fluid at rest (periodic box, centre): returns the colloid's
    angular-momentum loss and the drift of the total angular momentum about its centre."""
    n, na = (32, 4.0) if dim == 2 else (12, 3.0)
    sc = cc.colloid_box(dim=dim, n=n, radius=na / n, centres=((0.5,) * dim,), velocities=((0.0,) * dim,))
    P = sc.state.sim.particles
    om0 = 1.0 if dim == 2 else [0.0, 0.0, 1.0]
    col = sc.state.colloids._replace(omega=jnp.asarray(np.broadcast_to(om0, sc.state.colloids.omega.shape),
                                                       P.v.dtype))
    r_m, _, v_m = rigid.member_kinematics(col, sc.bodies, jnp.asarray(sc.static.box, P.r.dtype), dim)
    P = P._replace(v=jnp.zeros_like(P.v).at[sc.static.colloid_slice].set(v_m))
    state = sc.state._replace(sim=sc.state.sim._replace(particles=P), colloids=col)
    dt = time_step_limits(state.sim, sc.params, sc.static)["dt"]
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt)
    out, _, _ = sim.advance(state, sim.allocate(state), n_steps)
    L = lambda cs: np.atleast_1d(np.asarray(rigid.total_angular_momentum(cs, sc.static, sc.bodies), np.float64))
    inertia = float(sc.bodies.inertia[0])
    lost = inertia * (np.atleast_1d(np.asarray(om0, float)) - np.atleast_1d(np.asarray(out.colloids.omega[0])))
    return np.abs(lost).max(), np.abs(L(out) - L(state)).max(), n_steps * dt, sc


@pytest.mark.parametrize("dim", [2, pytest.param(3, marks=pytest.mark.slow)])
def test_angular_momentum_drift_of_a_spin_down(dim):
    """Total angular momentum is not conserved by Morris viscosity (pair forces along v_ij, not r_ij)
    nor by the body torque taken relative to the rigid motion; the drift is measured (a fraction
    of the angular momentum the body hands to the fluid) and
    asserted only below that transferred amount, i.e. the exchange has the right sign and most
    of the transferred angular momentum is found in the fluid."""
    lost, drift, t, _ = spin_down(dim, 300 if dim == 2 else 150)
    assert lost > 0
    # measured 6.3 % (2D, a = 4 dx) and 16.9 % (3D, a = 3 dx) of the transferred amount
    assert drift < (0.15 if dim == 2 else 0.3) * lost, (drift, lost)


# ----------------------------------------------------------------------------- bad input
def test_colloid_bad_inputs_each_one_line_error():
    cases = [
        (lambda: cc.colloid_box(n=16, centres=((0.3, 0.3), (0.35, 0.3))), "overlap"),
        (lambda: cc.colloid_box(n=16, radius=0.001), "too small to hold any member"),
        (lambda: cc.colloid_box(n=16, moment=-1.0), "moment"),
        (lambda: cc.colloid_box(n=16, field_axis="q"), "field_axis"),
        (lambda: cc.colloid_box(dim=2, n=16, field_axis="z"), "field_axis"),
        (lambda: cc.colloid_box(n=16, moment_axis="w"), "moment_axis"),
        (lambda: cc.colloid_box(n=16, radius=-0.1), "radius"),
        (lambda: cc.colloid_box(n=16, centres=((0.5, 0.5, 0.5),)), "centres"),
        (lambda: rigid.carve(np.stack(np.meshgrid(np.arange(10) + 0.5, np.arange(10) + 0.5, indexing="ij"),
                                      -1).reshape(-1, 2), [[9.0, 5.0]], 2.0, (20.0, 20.0), 1.0, 2,
                             (False, False)), "not inside the fluid domain"),
        (lambda: rigid.make_external(3, axis="w"), "field_axis"),
        (lambda: rigid.make_external(2, axis=(0.0, 0.0)), "field_axis"),
        (lambda: rigid.make_external(2, force=(1.0, math.nan)), "force"),
        (lambda: cc.sedimentation(density_ratio=0.0), "density_ratio"),
        (lambda: cc.stokes_drag(dim=3, box_ratio=2.0), "box_ratio"),
    ]
    for make, match in cases:
        with pytest.raises(ConfigError, match=match) as e:
            make()
        assert "\n" not in str(e.value), str(e.value)


@pytest.mark.parametrize("case,key,value,match", [
    ("dipole_pair", "moment_emu", "0", "moment_emu"),
    ("dipole_pair", "distance_um", "-5", "distance_um"),
    ("sedimentation", "density_ratio", "1", "density_ratio"),
    ("stokes_drag", "t_end", "nan", "t_end"),
    ("single_roller", "n_periods", "0", "n_periods"),
    ("couette", "times", "0.05,0.02", "times"),
    ("poiseuille", "times", "-1", "times"),
    ("taylor_green", "t_end", "-1", "t_end"),
])
def test_validate_bad_case_options_are_one_line_errors(capsys, case, key, value, match):
    assert main(["validate", case, "--set", f"{key}={value}"]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err


def test_validate_sets_a_wall_model_field_with_a_dotted_key(capsys):
    """--set wall.FIELD=VALUE changes one field of the roller scenes' WallModel; an unknown field
    is a one-line error naming the allowed ones (nothing is run)."""
    from jaxsph.scenes import roller_cases
    from jaxsph.scenes.wall_model import WallModel
    from jaxsph.validation import _overrides
    from jaxsph.validation.common import _split

    o = _overrides("single_roller", ["wall.wall_friction=1", "wall.pressure_closure=true", "pair=true"])
    kw, _ = _split(roller_cases.single_roller, o, {})
    assert kw == {"pair": True, "wall": WallModel(wall_friction=1.0, pressure_closure=True)}
    assert isinstance(kw["wall"].wall_friction, float)
    assert main(["validate", "wall_rolling", "--set", "wall.zeta=1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "wall.zeta" in err and "wall.wall_friction" in err and "\n" not in err
