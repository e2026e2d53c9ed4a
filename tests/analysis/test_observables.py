"""Observables (jaxsph.analysis.observables) against constructed inputs with known answers.

Each test builds an input whose observable is known in closed form (a rigid rotation, a
uniform flock, a ring of particles, a sinusoid) and checks the value with a stated
tolerance; tolerances are float32 round-off unless a discretisation error is named.
"""

import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph.analysis import observables as obs
from jaxsph.analysis import observe


def ring(n, radius, centre=(0.0, 0.0), phase=0.0):
    th = phase + 2 * np.pi * np.arange(n) / n
    return np.stack([centre[0] + radius * np.cos(th), centre[1] + radius * np.sin(th)], -1), th


def rigid_rotation(r, w, centre=(0.0, 0.0)):
    """v = w z x (r - c): counter-clockwise for w > 0 [m/s]."""
    d = r - np.asarray(centre)
    return w * np.stack([-d[..., 1], d[..., 0]], -1)


# ----------------------------------------------------------------------------- order parameters

def test_rotational_order_rigid_rotation_flock_and_sign():
    rng = np.random.default_rng(0)
    r = rng.uniform(-1e-3, 1e-3, (50, 2)) + np.array([2e-3, -1e-3])
    com = r.mean(0)
    v = rigid_rotation(r, 3.0, com)
    assert float(obs.rotational_order(jnp.asarray(r), jnp.asarray(v))) == pytest.approx(1.0, abs=1e-5)
    assert float(obs.rotational_order(jnp.asarray(r), jnp.asarray(-v))) == pytest.approx(-1.0, abs=1e-5)
    # a flock translating as one on a ring about its centre: phi_R = 0 exactly by symmetry
    rr, _ = ring(40, 1e-3)
    flock = np.tile([1e-3, 0.0], (40, 1))
    assert abs(float(obs.rotational_order(jnp.asarray(rr), jnp.asarray(flock)))) < 1e-6
    assert float(obs.polar_order(jnp.asarray(flock))) == pytest.approx(1.0, abs=1e-6)
    # a rigid rotation has zero polar order (ring: exactly)
    assert float(obs.polar_order(jnp.asarray(rigid_rotation(rr, 1.0)))) < 1e-6


def test_rotational_order_batches_over_frames():
    rr, _ = ring(12, 1e-3)
    r = np.stack([rr, rr])
    v = np.stack([rigid_rotation(rr, 1.0), rigid_rotation(rr, -2.0)])
    phi = np.asarray(obs.rotational_order(jnp.asarray(r), jnp.asarray(v)))
    np.testing.assert_allclose(phi, [1.0, -1.0], atol=1e-5)


def test_spinner_imbalance_counts_and_threshold():
    w = 2 * np.pi * 50.0
    omega = jnp.asarray([-w, -w, -w, w, 0.001])  # 3 clockwise (N+), 1 ccw (N-), 1 at rest
    assert float(obs.spinner_imbalance(omega, threshold=1.0)) == pytest.approx(0.5)
    assert float(obs.spinner_imbalance(jnp.zeros(4), threshold=1.0)) == 0.0  # nobody spins
    soft = float(obs.spinner_imbalance(omega, threshold=1.0, soft_scale=0.1))
    assert soft == pytest.approx(0.5, abs=1e-4)


def test_imbalance_histogram_density():
    vals = jnp.asarray([-1.0, -0.95, 0.02, 0.03, 0.04, 1.0])
    c, d = obs.imbalance_histogram(vals, n_bins=20)
    c, d = np.asarray(c), np.asarray(d)
    assert np.sum(d) * 0.1 == pytest.approx(1.0, rel=1e-6)
    # bin [0.0, 0.1) holds 3 of 6 values -> density 0.5 / 0.1 = 5
    assert d[np.argmin(np.abs(c - 0.05))] == pytest.approx(5.0, rel=1e-6)
    assert d[0] == pytest.approx((2 / 6) / 0.1, rel=1e-6)  # -1 and -0.95
    assert d[-1] == pytest.approx((1 / 6) / 0.1, rel=1e-6)  # +1 lands in the last bin


# ----------------------------------------------------------------------------- correlations, profiles

def test_velocity_correlation_uniform_flow_and_ring_rotation():
    rng = np.random.default_rng(1)
    r = rng.uniform(0, 1e-3, (60, 2))
    v = np.tile([2e-3, 1e-3], (60, 1))
    rm, c, n = obs.velocity_correlation(jnp.asarray(r), jnp.asarray(v), 1.5e-3, n_bins=10)
    c, n = np.asarray(c), np.asarray(n)
    np.testing.assert_allclose(c[n > 0], 1.0, rtol=1e-5)
    assert n.sum() == 60 * 59  # every ordered pair once (all within 1.5 mm < sqrt(2) mm)
    # rigid rotation of a ring of radius R0: v_i . v_j / |v|^2 = cos(dtheta) = 1 - d^2/(2 R0^2)
    R0, N = 1e-3, 400
    rr, _ = ring(N, R0)
    rm, c, n = obs.velocity_correlation(jnp.asarray(rr), jnp.asarray(rigid_rotation(rr, 5.0)),
                                        2.0 * R0, n_bins=20)
    rm, c, n = map(np.asarray, (rm, c, n))
    # reference: bin means of cos(dtheta) over the ring's pairs, d = 2 R0 sin(dtheta/2)
    k = np.arange(1, N)
    dth = 2 * np.pi * k / N
    d = 2 * R0 * np.abs(np.sin(dth / 2))
    b = np.floor(d / (0.1 * R0)).astype(int)
    ref = np.array([np.cos(dth[b == i]).mean() if np.any(b == i) else 0.0 for i in range(20)])
    np.testing.assert_allclose(c, ref, atol=2e-4)
    # ... which is close to 1 - R^2/(2 R0^2) at the bin centres except near the antipode
    np.testing.assert_allclose(c[:15], (1 - rm**2 / (2 * R0**2))[:15], atol=6e-3)
    assert c[-1] < -0.9  # diametrically opposite particles move oppositely


def test_mean_velocity_correlation_pools_frames():
    rr, _ = ring(100, 1e-3)
    v = rigid_rotation(rr, 1.0)
    one = obs.velocity_correlation(jnp.asarray(rr), jnp.asarray(v), 2e-3, n_bins=8)
    # second frame: same geometry, velocities doubled -> normalised C unchanged
    two = obs.mean_velocity_correlation(jnp.asarray(np.stack([rr, rr])), jnp.asarray(np.stack([v, 2 * v])),
                                        2e-3, n_bins=8)
    np.testing.assert_allclose(np.asarray(two[1]), np.asarray(one[1]), atol=1e-5)
    np.testing.assert_allclose(np.asarray(two[2]), 2 * np.asarray(one[2]))


def test_particle_profile_hard_and_soft_bins_of_a_rankine_vortex_and_its_peak():
    w, rc = 7.0, 0.7e-3
    radii = (np.arange(10) + 0.5) * 0.2e-3  # bin centres of 10 bins out to 2 mm
    pts = np.concatenate([ring(16, R, centre=(1e-3, 2e-3), phase=0.3 * k)[0] for k, R in enumerate(radii)])
    d = np.linalg.norm(pts - [1e-3, 2e-3], axis=1)
    # Rankine vortex: V = w R inside the core, w rc^2 / R outside; counter-clockwise
    vt = np.where(d < rc, w * d, w * rc**2 / d)
    v = rigid_rotation(pts, 1.0, (1e-3, 2e-3)) / d[:, None] * vt[:, None]
    edges = jnp.linspace(0.0, 2e-3, 11)  # hard bins: 10 annuli out to 2 mm
    V, cnt, reff = observe.particle_profile(jnp.asarray(pts), jnp.asarray(v), centre=jnp.asarray([1e-3, 2e-3]),
                                            edges=edges)
    R, V = np.asarray(0.5 * (edges[1:] + edges[:-1])), np.asarray(V)
    np.testing.assert_allclose(R, radii, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(reff), radii, rtol=1e-5)  # each ring's mean radius
    exact = np.where(radii < rc, w * radii, w * rc**2 / radii)
    np.testing.assert_allclose(V, exact, rtol=1e-4)
    np.testing.assert_array_equal(np.asarray(cnt), 16)
    rp, vp = obs.profile_peak(jnp.asarray(R), jnp.asarray(V))
    assert float(rp) == pytest.approx(0.7e-3, rel=1e-4)  # the bin at the core radius
    assert float(vp) == pytest.approx(w * 0.7e-3, rel=1e-4)
    # observe.particle_profile agrees at the ring radii (narrow Gaussian bins, centre given)
    Vg, _, _ = observe.particle_profile(jnp.asarray(pts), jnp.asarray(v), jnp.asarray(radii), 1e-5,
                                        centre=jnp.asarray([1e-3, 2e-3]))
    np.testing.assert_allclose(np.asarray(Vg), exact, rtol=1e-3)

    # per-frame centre of mass (default), several frames, an empty outer bin
    V2, cnt2, _ = observe.particle_profile(jnp.asarray(np.stack([pts, pts + 1e-4])), jnp.asarray(np.stack([v, v])),
                                           edges=jnp.linspace(0.0, 2.2e-3, 12))
    np.testing.assert_allclose(np.asarray(V2[:10]), exact, rtol=1e-4)
    assert float(cnt2[10]) == 0 and float(V2[10]) == 0.0


def test_particle_profile_components_of_a_spiral_flow():
    """v_theta = w r, v_r = s r, |v| = sqrt(w^2 + s^2) r about the centre of mass, soft and hard bins."""
    w, s_ = 5.0, -2.0
    radii = (np.arange(6) + 0.5) * 0.2e-3
    pts = np.concatenate([ring(24, R, phase=0.1 * k)[0] for k, R in enumerate(radii)])
    v = np.stack([-w * pts[:, 1] + s_ * pts[:, 0], w * pts[:, 0] + s_ * pts[:, 1]], -1)
    expect = {"v_theta": w * radii, "v_r": s_ * radii, "speed": np.hypot(w, s_) * radii}
    for comp, ex in expect.items():
        Vs, _, _ = observe.particle_profile(jnp.asarray(pts), jnp.asarray(v), jnp.asarray(radii), 1e-5, component=comp)
        np.testing.assert_allclose(np.asarray(Vs), ex, rtol=1e-4)
        Vh, cnt, _ = observe.particle_profile(jnp.asarray(pts), jnp.asarray(v), edges=jnp.linspace(0.0, 1.2e-3, 7),
                                              component=comp)
        np.testing.assert_allclose(np.asarray(Vh), ex, rtol=1e-4)
        np.testing.assert_array_equal(np.asarray(cnt), 24)
    with pytest.raises(ValueError):
        observe.particle_profile(jnp.asarray(pts), jnp.asarray(v), jnp.asarray(radii))  # no width, no edges
    with pytest.raises(ValueError):
        observe.particle_profile(jnp.asarray(pts), jnp.asarray(v), component="vorticity", edges=jnp.ones(3))


def test_slipping_factor():
    a, f = 60e-6, 40.0
    v_p = 0.3 * 2 * math.pi * f * a  # alpha_s = 0.3 -> V_p = 4.52 mm/s
    assert float(obs.slipping_factor(v_p, f, a)) == pytest.approx(0.3, rel=1e-6)


# ----------------------------------------------------------------------------- time series

def test_vortex_eye_spectrum_peak_at_the_oscillation_frequency():
    dt, T = 0.05, 2000  # 100 s of frames -> resolution 0.01 Hz
    t = np.arange(T) * dt
    f0, amp = 0.22, 0.1e-3
    eye = np.stack([amp * np.cos(2 * np.pi * f0 * t), amp * np.sin(2 * np.pi * f0 * t)], -1)
    rng = np.random.default_rng(2)
    base, _ = ring(20, 1e-3)
    r = eye[:, None, :] + base[None] + 1e-6 * rng.normal(size=(T, 20, 2))
    track = np.asarray(obs.vortex_eye(jnp.asarray(r)))
    np.testing.assert_allclose(track, eye, atol=2e-6)
    freqs, power, fp = obs.spectrum_peak(jnp.asarray(track), dt)
    assert abs(float(fp) - f0) <= 0.01  # within one frequency bin
    # a constant offset (mean) is removed: never a zero-frequency peak
    _, _, fp2 = obs.spectrum_peak(jnp.asarray(track[:, 0] + 5e-3), dt)
    assert abs(float(fp2) - f0) <= 0.01


def test_stroboscopic_frames_and_cos_theta():
    f = 40.0
    t = np.arange(1, 41) / (4 * f)  # four frames per period
    idx = obs.stroboscopic_frames(t, f)
    np.testing.assert_array_equal(idx, np.arange(3, 40, 4))  # t = 1/f, 2/f, ...
    idx_half = obs.stroboscopic_frames(t, f, phase=0.5)
    np.testing.assert_array_equal(idx_half, np.arange(1, 40, 4))
    th = np.linspace(0, np.pi, 7)
    u = np.stack([np.sin(th), np.zeros_like(th), np.cos(th)], -1)
    np.testing.assert_allclose(np.asarray(obs.stroboscopic_cos_theta(jnp.asarray(u))), np.cos(th), atol=1e-6)


def test_count_bands_uniform_two_and_one():
    rng = np.random.default_rng(3)
    assert obs.count_bands(rng.uniform(-1, 1, 20000))[0] == 0
    two = np.concatenate([rng.normal(-0.6, 0.05, 5000), rng.normal(0.6, 0.05, 5000)])
    assert obs.count_bands(np.clip(two, -1, 1))[0] == 2
    assert obs.count_bands(np.clip(rng.normal(0.8, 0.05, 5000), -1, 1))[0] == 1


def test_lift_and_flock_colours():
    a = 60e-6
    np.testing.assert_allclose(np.asarray(obs.lift(jnp.asarray([a, 1.1 * a]), a)), [0.0, 0.1], atol=1e-6)
    v = jnp.asarray([[1.0, 0.0], [0.0, 2.0], [-3.0, 0.0], [0.0, -1.0]])
    rgb = np.asarray(obs.flock_colours(v))
    np.testing.assert_allclose(rgb, [[0.5, 1.0, 0], [1.0, 0.5, 0], [0.5, 0.0, 0], [0.0, 0.5, 0]], atol=1e-6)
    assert rgb.min() >= 0 and rgb.max() <= 1


def test_neighbour_alignment_counts_only_close_pairs():
    """<vhat_i . vhat_j> over pairs closer than the cutoff: co-moving pair +1, head-on -1, a far
    third particle ignored, 0 when no pair is close; leading (frame) axes broadcast."""
    r = jnp.asarray([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0]])
    co = jnp.asarray([[1.0, 0.0], [2.0, 0.0], [0.0, 1.0]])
    head_on = jnp.asarray([[1.0, 0.0], [-3.0, 0.0], [1.0, 0.0]])
    out = obs.neighbour_alignment(jnp.stack([r, r]), jnp.stack([co, head_on]), cutoff=2.0)
    np.testing.assert_allclose(np.asarray(out), [1.0, -1.0], atol=1e-6)
    assert float(obs.neighbour_alignment(r, co, cutoff=0.5)) == 0.0
    # perpendicular close pair: 0; with a third close particle the pair mean of the 3 pairs
    r3 = jnp.asarray([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    v3 = jnp.asarray([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    np.testing.assert_allclose(float(obs.neighbour_alignment(r3, v3, cutoff=1.5)), (0.0 + 1.0 + 0.0) / 3, atol=1e-6)


def test_rotation_frequency_of_a_rigid_rotation_and_a_translation():
    """A cloud turning rigidly at Omega = 2 pi x 0.42 rad/s about a point off the origin reads 0.42 Hz
    (signed: -0.42 clockwise); the same cloud translating reads 0."""
    rng = np.random.default_rng(3)
    r = rng.normal(size=(2, 50, 2)) * 1e-3 + np.array([2e-3, -1e-3])
    d = r - r.mean(axis=-2, keepdims=True)
    om = 2 * np.pi * 0.42
    v = om * np.stack([-d[..., 1], d[..., 0]], axis=-1)
    got = np.asarray(obs.rotation_frequency(jnp.asarray(r), jnp.asarray(v)))
    np.testing.assert_allclose(got, 0.42, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(obs.rotation_frequency(jnp.asarray(r), -jnp.asarray(v))), -0.42, rtol=1e-5)
    trans = np.broadcast_to(np.array([3e-3, 1e-3]), r.shape)
    assert np.all(np.abs(np.asarray(obs.rotation_frequency(jnp.asarray(r), jnp.asarray(trans)))) < 1e-6)


def test_phase_locked_separates_locked_from_drifting_rollers():
    """fig11's lock diagnostic: a roller whose stroboscopic cos(theta) stays put (spread 0.02) is
    locked; one whose cos(theta) drifts over [-1, 1] (a turn slower than the field) is not."""
    rng = np.random.default_rng(0)
    k = np.arange(200)[:, None]
    locked = -0.9 + 0.02 * rng.normal(size=(200, 3))
    drifting = np.cos(2 * np.pi * 0.013 * k + rng.uniform(0, 2 * np.pi, 2))
    got = obs.phase_locked(np.concatenate([locked, drifting], axis=1))
    assert got.tolist() == [True, True, True, False, False]
