"""Order parameters and profiles of colloid trajectories (pure jnp, batch axes allowed).

Positions r and velocities v are (..., N, 2) in-plane arrays [m], [m/s]; leading axes
(frames, sweep points) broadcast. Definitions:

* rotational order (Kaiser et al. 2017; paper Fig. 7b):
      phi_R = (1/N) sum_i  ((rhat_i x v_i) . z) / |v_i|,
  rhat_i the unit vector from the centre (default: the centre of mass of the frame) to
  particle i. phi_R = +1 for a rigid counter-clockwise rotation (seen from +z), -1
  clockwise, ~0 for a gas; a translating flock gives ~0 too (use ``polar_order``).
* polar order  phi_P = |sum_i v_i / |v_i|| / N (1 for a flock moving as one).
* neighbour alignment  <vhat_i . vhat_j> over the pairs closer than a cutoff (1 when
  neighbours move together, ~0 for a gas; local flocks give it with phi_R and phi_P small).
* spinner imbalance I = (N+ - N-)/(N+ + N-), N+ = particles spinning clockwise
  (omega_z < -threshold, seen from +z), N- counter-clockwise (omega_z > threshold); 0 when
  no particle spins.
* azimuthal profile V(R): mean of v_theta = (z x rhat) . v over particles binned by their
  distance R from a centre: ``observe.particle_profile`` (hard or soft bins).
* velocity correlation C(R) = <v_i . v_j>_{|r_i - r_j| in bin} / <|v|^2> (i != j).
* slipping factor alpha_s = V_p / (omega a), omega = 2 pi f (paper Fig. 8b).
* vortex eye: the colloid centre of mass per frame (paper Fig. 10) and the peak of its
  power spectrum (``spectrum_peak``).
* stroboscopic cos(theta) = u_z of the moments, sampled once per field period
  (``stroboscopic_frames``), and the number of bands of its distribution
  (``count_bands``: 0 = uniform, paper Fig. 11).
* lift (z - a)/a of a colloid centre at height z above the wall (paper Fig. 9a).
* flock colours [R, G, B] = [(1 + sin phi)/2, (1 + cos phi)/2, 0], phi the angle of the
  in-plane velocity from the x axis (paper Fig. 5 caption).

Sign convention: everything is seen from +z; counter-clockwise is positive, so a
counter-clockwise vortex has phi_R > 0 and V(R) > 0 (same as observe.azimuthal_velocity).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def _safe_norm(x, eps):
    return jnp.sqrt(jnp.sum(x * x, axis=-1) + eps**2)


def centre_of_mass(r):
    """Mean position (..., 2) of the frame."""
    return jnp.mean(r, axis=-2)


def rotational_order(r, v, centre=None, eps=1e-12):
    """phi_R (...,) in [-1, 1]: mean normalised tangential velocity about ``centre``.

    centre: (..., 2) or None (centre of mass). eps [m, m/s] regularises |r|, |v| -> 0 so
    that the function stays finite and differentiable.
    """
    c = centre_of_mass(r) if centre is None else jnp.asarray(centre)
    d = r - c[..., None, :]
    cross = d[..., 0] * v[..., 1] - d[..., 1] * v[..., 0]
    return jnp.mean(cross / (_safe_norm(d, eps) * _safe_norm(v, eps)), axis=-1)


def polar_order(v, eps=1e-12):
    """phi_P (...,) in [0, 1]: length of the mean unit velocity."""
    e = v / _safe_norm(v, eps)[..., None]
    return jnp.linalg.norm(jnp.mean(e, axis=-2), axis=-1)


def neighbour_alignment(r, v, cutoff, eps=1e-12):
    """Mean cosine between the velocity directions of the pairs i != j with |r_i - r_j| < cutoff
    (...,) in [-1, 1]; 0 where no pair is that close."""
    e = v / _safe_norm(v, eps)[..., None]
    d = r[..., :, None, :] - r[..., None, :, :]
    n = r.shape[-2]
    near = (jnp.sum(d * d, axis=-1) < cutoff * cutoff) & ~jnp.eye(n, dtype=bool)
    cos = jnp.einsum("...ia,...ja->...ij", e, e)
    count = jnp.sum(near, axis=(-2, -1))
    return jnp.sum(jnp.where(near, cos, 0.0), axis=(-2, -1)) / jnp.maximum(count, 1)


def mean_speed(v):
    """Mean of |v_i| over particles (...,) [m/s]."""
    return jnp.mean(jnp.linalg.norm(v, axis=-1), axis=-1)


def spinner_imbalance(omega, threshold=0.0, soft_scale=None):
    """I = (N+ - N-)/(N+ + N-) from angular velocities omega_z (..., N) [rad/s].

    threshold [rad/s]: |omega| below it does not count as spinning. soft_scale [rad/s]: if
    given, counts are smooth (sigmoid((|omega| - threshold)/soft_scale)) for use inside
    differentiable code. Returns 0 when no particle spins.
    """
    if soft_scale is None:
        n_plus = jnp.sum(omega < -threshold, axis=-1).astype(omega.dtype)  # clockwise
        n_minus = jnp.sum(omega > threshold, axis=-1).astype(omega.dtype)
    else:
        n_plus = jnp.sum(jnp.where(omega < 0, 1.0, 0.0) * _sig((-omega - threshold) / soft_scale), axis=-1)
        n_minus = jnp.sum(jnp.where(omega > 0, 1.0, 0.0) * _sig((omega - threshold) / soft_scale), axis=-1)
    tot = n_plus + n_minus
    return jnp.where(tot > 0, (n_plus - n_minus) / jnp.where(tot > 0, tot, 1.0), 0.0)


def _sig(x):
    return 1.0 / (1.0 + jnp.exp(-x))


def velocity_correlation(r, v, r_max, n_bins=20):
    """C(R) = <v_i . v_j>_{pairs at distance in bin} / <|v|^2>, one frame (N, 2) each.

    Returns (R_mid (n_bins,) [m], C (n_bins,), pair counts (n_bins,)); C = 0 in empty bins.
    """
    n = r.shape[-2]
    d = r[None, :, :] - r[:, None, :]
    off = ~jnp.eye(n, dtype=bool)
    dist = jnp.sqrt(jnp.sum(jnp.where(off[..., None], d, 1.0) ** 2, axis=-1))
    dots = v @ v.T
    edges = jnp.linspace(0.0, r_max, n_bins + 1)
    idx = jnp.clip(jnp.searchsorted(edges, dist, side="right") - 1, 0, n_bins)
    idx = jnp.where(off & (dist < r_max), idx, n_bins)
    sums = jnp.zeros(n_bins + 1, v.dtype).at[idx.ravel()].add(dots.ravel())[:n_bins]
    counts = jnp.zeros(n_bins + 1, v.dtype).at[idx.ravel()].add(1.0)[:n_bins]
    norm = jnp.mean(jnp.sum(v * v, axis=-1))
    c = jnp.where(counts > 0, sums / jnp.where(counts > 0, counts, 1.0), 0.0) / jnp.where(norm > 0, norm, 1.0)
    return 0.5 * (edges[1:] + edges[:-1]), c, counts


def stroboscopic_cos_theta(u):
    """cos(theta) = u_z of 3D moment directions (..., N, 3): the paper's Fig. 11 quantity."""
    return u[..., 2]


def imbalance_histogram(imbalance, n_bins=20):
    """Histogram of spinner-imbalance values I (any shape, pooled) on [-1, 1] (paper Fig. 3b).

    Returns (centres (n_bins,), density (n_bins,)) with density normalised so that
    sum(density) * (2 / n_bins) = 1 (a probability density in I; dimensionless).
    I = +1 falls in the last bin.
    """
    x = jnp.ravel(jnp.asarray(imbalance))
    edges = jnp.linspace(-1.0, 1.0, n_bins + 1)
    idx = jnp.clip(jnp.floor((x + 1.0) / 2.0 * n_bins).astype(jnp.int32), 0, n_bins - 1)
    counts = jnp.zeros(n_bins, x.dtype).at[idx].add(1.0)
    width = 2.0 / n_bins
    return 0.5 * (edges[1:] + edges[:-1]), counts / (jnp.maximum(x.size, 1) * width)


def mean_velocity_correlation(r, v, r_max, n_bins=20):
    """C(R) of ``velocity_correlation`` pooled over frames: r, v (T, N, 2) [m], [m/s].

    Pair sums and counts are added over frames, and the normalisation <|v|^2> is taken over
    all frames. Returns (R_mid (n_bins,) [m], C (n_bins,), pair counts (n_bins,)).
    """
    def one(ri, vi):
        rm, c, n = velocity_correlation(ri, vi, r_max, n_bins)
        norm = jnp.mean(jnp.sum(vi * vi, axis=-1))
        return rm, c * n * norm, n  # un-normalised pair sums

    rm, sums, counts = jax.vmap(one)(r, v)
    tot = jnp.sum(counts, axis=0)
    norm = jnp.mean(jnp.sum(v * v, axis=-1))
    c = jnp.where(tot > 0, jnp.sum(sums, axis=0) / jnp.where(tot > 0, tot, 1.0), 0.0)
    return rm[0], c / jnp.where(norm > 0, norm, 1.0), tot


def profile_peak(radii, profile):
    """(R_peak [m], V_peak [m/s]) of the largest |V| of a binned profile (sign kept)."""
    i = jnp.argmax(jnp.abs(profile))
    return radii[i], profile[i]


def slipping_factor(v_peak, f, radius):
    """alpha_s = V_p / (omega a) [-]: V_p [m/s] a peak speed, f [Hz] the field frequency
    (omega = 2 pi f, one turn per period), radius a [m] (paper Fig. 8b)."""
    return v_peak / (2.0 * jnp.pi * f * radius)


def rotation_frequency(r, v):
    """Rate at which the colloids turn together about their centre of mass, (...,) [Hz]:
    Omega / (2 pi) with Omega = sum_i (d_i x v_i).z / sum_i |d_i|^2 (their angular momentum over
    their moment of inertia, equal masses), d_i = r_i - centre of mass; r (..., N, 2) [m], v [m/s].
    Signed (positive counter-clockwise); a rigid rotation at Omega gives Omega / (2 pi)."""
    d = r - centre_of_mass(r)[..., None, :]
    lz = jnp.sum(d[..., 0] * v[..., 1] - d[..., 1] * v[..., 0], axis=-1)
    return lz / (2 * jnp.pi * jnp.maximum(jnp.sum(d * d, axis=(-2, -1)), 1e-300))


def vortex_eye(r):
    """Vortex-eye track (..., T, 2) [m]: the colloid centre of mass of every frame of r (..., T, N, 2)."""
    return centre_of_mass(r)


def spectrum_peak(x, dt, f_min=0.0):
    """Power spectrum of a sampled signal and the frequency of its highest peak.

    x: (T,) or (T, C) samples every dt [s] (columns, e.g. the x and y of the vortex eye,
    are summed in power). The mean is removed and a Hann window applied. Returns
    (freqs (T//2+1,) [Hz], power (T//2+1,) [x^2 s, up to a constant], f_peak [Hz]) where
    f_peak is the frequency of the largest power at f > max(f_min, 0) (the zero bin is
    never a peak). The resolution is 1/(T dt): a peak at 0.22 Hz needs T dt >> 5 s.
    """
    x = jnp.asarray(x)
    if x.ndim == 1:
        x = x[:, None]
    n = x.shape[0]
    w = 0.5 - 0.5 * jnp.cos(2.0 * jnp.pi * jnp.arange(n) / max(n - 1, 1))
    xf = jnp.fft.rfft((x - jnp.mean(x, axis=0)) * w[:, None], axis=0)
    power = jnp.sum(jnp.abs(xf) ** 2, axis=1) * dt / n
    freqs = jnp.fft.rfftfreq(n, dt)
    ok = (freqs > 0) & (freqs > f_min)
    return freqs, power, freqs[jnp.argmax(jnp.where(ok, power, -jnp.inf))]


def stroboscopic_frames(t, f, phase=0.0, tol=0.02):
    """Indices of frames at a fixed phase of the field: |frac(t f - phase)| < tol (in periods).

    t: (T,) frame times [s] (numpy), f [Hz], phase in periods [0, 1). Returns an int numpy
    array (host side; use it to index trajectories). Frames recorded every whole period
    (the reduced model's default) are all selected.
    """
    import numpy as np

    ph = np.asarray(t, float) * float(f) - phase
    d = np.abs(ph - np.round(ph))
    return np.flatnonzero(d < tol)


LOCK_STD = 0.1  # spread (std over periods) of a stroboscopic cos(theta) below which a roller is phase-locked


def phase_locked(c, max_std=LOCK_STD):
    """(N,) bool: colloids whose stroboscopic cos(theta) c (frames, N) has a std over the frames
    below ``max_std``: they meet the field's zero crossing at the same phase of their turn every
    period (host side, numpy)."""
    import numpy as np

    return np.std(np.asarray(c, float), axis=0) < max_std


def count_bands(values, n_bins=20, lo=-1.0, hi=1.0, factor=2.0):
    """Number of bands of a distribution on [lo, hi]: runs of adjacent histogram bins whose
    density exceeds ``factor`` x the uniform density (0 for a uniform distribution).

    For the stroboscopic cos(theta) of the moments (paper Fig. 11): 0 bands = uniform
    (gas), 2 = flocking (two rolling senses), 1 = vortex. Host side (numpy); returns
    (n_bands, centres, density).
    """
    import numpy as np

    x = np.ravel(np.asarray(values, float))
    dens, edges = np.histogram(x, bins=n_bins, range=(lo, hi), density=True)
    high = dens > factor / (hi - lo)
    n_bands = int(np.sum(high[1:] & ~high[:-1]) + high[0])
    return n_bands, 0.5 * (edges[1:] + edges[:-1]), dens


def lift(z, radius):
    """Height of a colloid centre above contact, (z - a)/a [-]: z [m] the centre height
    above the wall, a [m] the radius (0 when touching; paper Fig. 9a)."""
    return (z - radius) / radius


def flock_colours(v):
    """RGB (..., N, 3) in [0, 1] of in-plane velocities v (..., N, 2) (paper Fig. 5 rule):
    [(1 + sin phi)/2, (1 + cos phi)/2, 0] with phi = atan2(v_y, v_x) the direction of motion
    from the x axis (a resting particle, v = 0, gets phi = 0: green-yellow)."""
    phi = jnp.arctan2(v[..., 1], v[..., 0])
    return jnp.stack([0.5 * (1 + jnp.sin(phi)), 0.5 * (1 + jnp.cos(phi)), jnp.zeros_like(phi)], axis=-1)
