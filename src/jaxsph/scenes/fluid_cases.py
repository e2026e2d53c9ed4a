"""Scene builders for the fluid validation cases and the benchmark boxes.

Each builder takes keyword-only arguments (type-annotated, with defaults: the config
schema of ``jaxsph run`` is derived from these signatures) and returns a ``Scene``.
Unphysical values raise ``ConfigError`` naming the argument.

Geometry conventions: particles sit on a square/cubic lattice of spacing dx at cell
centres; walls are planes at y = 0 (and y = L), with ``n_layers`` rows of wall particles
behind each (enough to fill the kernel support). Periodic directions have lengths that are
multiples of dx; the non-periodic direction y is padded in the search box by twice the
cutoff so nothing interacts across it. All quantities in SI.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from jaxsph.errors import ConfigError
from jaxsph.sph.kernels import KERNELS, get_kernel
from jaxsph.sph.state import FLUID, WALL, Scene, Static, make_params, make_particles, make_state

# default smoothing length in units of dx, per kernel: each passes the poiseuille, couette and hydrostatic
# validation cases at it (Wendland C2 fails hydrostatic at 1.3-1.4 dx and 1.7-2 dx; docs/settings.md)
H_OVER_DX = {"cubic": 1.3, "quintic": 1.0, "wendland_c2": 1.5}
DTYPES = {"float32": jnp.float32, "float64": jnp.float64}


# ----------------------------------------------------------------------------- checks
def _positive(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"scene.{name} = {value!r}: must be a positive finite number")


def _nonneg(name, value):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
        raise ConfigError(f"scene.{name} = {value!r}: must be a finite number >= 0")


def _choice(name, value, allowed):
    if value not in allowed:
        raise ConfigError(f"scene.{name} = {value!r}: allowed values are {', '.join(map(str, allowed))}")


def _flag(name, value):
    if not isinstance(value, bool):
        raise ConfigError(f"scene.{name} = {value!r}: must be true or false")


def _int_at_least(name, value, low):
    if not isinstance(value, int) or isinstance(value, bool) or value < low:
        raise ConfigError(f"scene.{name} = {value!r}: must be an integer >= {low}")


def _common(kernel, dtype, dim):
    _choice("kernel", kernel, sorted(KERNELS))
    _choice("dtype", dtype, sorted(DTYPES))
    _choice("dim", dim, [2, 3])
    if dtype == "float64" and jnp.zeros(()).dtype != jnp.float64:
        raise ConfigError("scene.dtype = 'float64' needs float64 enabled: run `jaxsph --x64 ...` "
                          "or use jax.enable_x64(True)")
    return get_kernel(kernel), DTYPES[dtype]


# ----------------------------------------------------------------------------- lattices
def lattice(counts, dx, origin=None):
    """Cell-centred lattice: counts[d] points along axis d, spacing dx."""
    axes = [(np.arange(n) + 0.5) * dx for n in counts]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(counts))
    if origin is not None:
        grid = grid + np.asarray(origin)
    return grid


def _assemble(fluid_r, fluid_v, fluid_rho, wall_r, wall_v, rho0, dx, dim, dtype):
    wall_r, wall_v = np.reshape(wall_r, (-1, dim)), np.reshape(wall_v, (-1, dim))
    n_f, n_w = len(fluid_r), len(wall_r)
    r = np.concatenate([fluid_r, wall_r])
    v = np.concatenate([fluid_v, wall_v])
    rho = np.concatenate([fluid_rho, np.full(n_w, rho0)])
    mass = np.full(n_f + n_w, rho0 * dx**dim)
    kind = np.concatenate([np.full(n_f, FLUID), np.full(n_w, WALL)])
    return make_particles(r, v, rho, mass, kind, dtype=dtype), n_f, n_w


def _channel(dim, n, L, n_periodic, kernel_name, h_factor, *, top_wall_velocity=0.0):
    """Fluid between walls at y = 0 and y = L (periodic in x, and z in 3D)."""
    kern = get_kernel(kernel_name)
    dx = L / n
    h = (h_factor or H_OVER_DX[kernel_name]) * dx
    cutoff = kern.support * h
    n_layers = int(math.ceil(cutoff / dx - 1e-9))
    lx = n_periodic * dx
    if lx < 2.5 * cutoff:
        raise ConfigError(f"scene.n_periodic = {n_periodic}: the periodic length must exceed "
                          f"2.5 kernel supports, i.e. n_periodic >= {int(math.ceil(2.5 * cutoff / dx))}")
    pad = n_layers * dx + 2.0 * cutoff  # distance from y = 0 to the bottom of the search box
    counts_f = [n_periodic, n] + ([n_periodic] if dim == 3 else [])
    counts_w = [n_periodic, n_layers] + ([n_periodic] if dim == 3 else [])
    fluid = lattice(counts_f, dx, origin=[0.0, pad] + ([0.0] if dim == 3 else []))
    bottom = lattice(counts_w, dx, origin=[0.0, pad - n_layers * dx] + ([0.0] if dim == 3 else []))
    top = lattice(counts_w, dx, origin=[0.0, pad + L] + ([0.0] if dim == 3 else []))
    wall_v = np.zeros((2, len(bottom), dim))
    wall_v[1, :, 0] = top_wall_velocity
    box = [lx, L + 2 * pad] + ([lx] if dim == 3 else [])
    return dict(fluid=fluid, walls=np.stack([bottom, top]), wall_v=wall_v, dx=dx, h=h,
                cutoff=cutoff, box=tuple(float(b) for b in box))


def _channel_scene(name, dim, n, L, n_periodic, kernel, h_factor, rho0, nu, c0, body_force,
                   top_wall_velocity, dt_dtype):
    g = _channel(dim, n, L, n_periodic, kernel, h_factor, top_wall_velocity=top_wall_velocity)
    nf = len(g["fluid"])
    parts, n_f, n_w = _assemble(g["fluid"], np.zeros((nf, dim)), np.full(nf, rho0),
                                g["walls"], g["wall_v"], rho0, g["dx"], dim, dt_dtype)
    params = make_params(rho0=rho0, c0=c0, nu=nu, h=g["h"], body_force=body_force, dtype=dt_dtype)
    static = Static(dim=dim, n_fluid=n_f, n_wall=n_w, box=g["box"], periodic=(True, False, True)[:dim],
                    kernel=kernel, dx=g["dx"], cutoff=g["cutoff"], name=name)
    return Scene(make_state(parts), params, static)


# ----------------------------------------------------------------------------- builders
def poiseuille(*, dim: int = 2, n: int = 20, n_periodic: int = 10, L: float = 1e-3, nu: float = 1e-6,
               force: float = 2e-4, rho0: float = 1000.0, c0: float = 0.0, kernel: str = "quintic",
               h_factor: float = 0.0, dtype: str = "float32") -> Scene:
    """Body-force-driven flow between plates at y = 0, L (Morris et al. 1997).

    n: particles across the gap; force: body acceleration along x [m/s^2];
    c0 = 0 picks c0 = max(10 u_max, sqrt(force L / 0.01)) (density variation ~1 %).
    Steady centreline speed u_max = force L^2 / (8 nu).
    """
    _, dt_ = _common(kernel, dtype, dim)
    for k, val in dict(L=L, nu=nu, rho0=rho0).items():
        _positive(k, val)
    _nonneg("force", force), _nonneg("c0", c0), _nonneg("h_factor", h_factor)
    _int_at_least("n", n, 4), _int_at_least("n_periodic", n_periodic, 4)
    umax = force * L**2 / (8 * nu)
    c0 = c0 or max(10 * umax, math.sqrt(force * L / 0.01))
    bf = [force] + [0.0] * (dim - 1)
    return _channel_scene("poiseuille", dim, n, L, n_periodic, kernel, h_factor, rho0, nu, c0,
                          bf, 0.0, dt_)


def couette(*, dim: int = 2, n: int = 20, n_periodic: int = 10, L: float = 1e-3, nu: float = 1e-6,
            u_wall: float = 2.5e-5, rho0: float = 1000.0, c0: float = 0.0, kernel: str = "quintic",
            h_factor: float = 0.0, dtype: str = "float32") -> Scene:
    """Start-up Couette flow: the plate at y = L moves at u_wall along x from t = 0 (Morris et al. 1997).

    c0 = 0 picks c0 = max(10 u_wall, sqrt(nu u_wall / (L 0.01))).
    """
    _, dt_ = _common(kernel, dtype, dim)
    for k, val in dict(L=L, nu=nu, rho0=rho0, u_wall=u_wall).items():
        _positive(k, val)
    _nonneg("c0", c0), _nonneg("h_factor", h_factor)
    _int_at_least("n", n, 4), _int_at_least("n_periodic", n_periodic, 4)
    c0 = c0 or max(10 * u_wall, math.sqrt(nu * u_wall / (L * 0.01)))
    return _channel_scene("couette", dim, n, L, n_periodic, kernel, h_factor, rho0, nu, c0,
                          [0.0] * dim, u_wall, dt_)


def taylor_green(*, n: int = 50, re: float = 100.0, U: float = 1.0, L: float = 1.0, rho0: float = 1.0,
                 c0: float = 0.0, kernel: str = "quintic", h_factor: float = 0.0,
                 p_background: float = 0.0, density_diffusion: float = 0.0, shifting: float = 0.5,
                 conserve_volume: bool = False, dtype: str = "float32") -> Scene:
    """2D Taylor-Green vortex in the periodic box [0, L)^2, n x n particles.

    u = -U cos(k x) sin(k y), v = U sin(k x) cos(k y), k = 2 pi / L, nu = U L / re;
    the initial density follows the exact pressure p = -rho0 U^2 / 4 (cos 2kx + cos 2ky)
    through the Tait equation. Velocity decays as exp(-2 nu k^2 t) = exp(-8 pi^2 t / re)
    for L = U = 1. c0 = 0 picks c0 = 10 U. conserve_volume: hold sum m / rho fixed
    (``fluid.conserve_volume``); at the defaults the plain run's mean density rises 1.4 % by t = 1.
    """
    kern, dt_ = _common(kernel, dtype, 2)
    for k, val in dict(re=re, U=U, L=L, rho0=rho0).items():
        _positive(k, val)
    _nonneg("c0", c0), _nonneg("h_factor", h_factor), _nonneg("p_background", p_background)
    _nonneg("density_diffusion", density_diffusion), _nonneg("shifting", shifting)
    _flag("conserve_volume", conserve_volume)
    _int_at_least("n", n, 8)
    dx = L / n
    h = (h_factor or H_OVER_DX[kernel]) * dx
    c0 = c0 or 10.0 * U
    nu = U * L / re
    r = lattice([n, n], dx)
    k = 2 * np.pi / L
    x, y = r[:, 0], r[:, 1]
    v = np.stack([-U * np.cos(k * x) * np.sin(k * y), U * np.sin(k * x) * np.cos(k * y)], -1)
    params = make_params(rho0=rho0, c0=c0, nu=nu, h=h, body_force=[0.0, 0.0], p_background=p_background,
                         dtype=dt_)
    p = -rho0 * U**2 / 4 * (np.cos(2 * k * x) + np.cos(2 * k * y))
    b = rho0 * c0**2 / 7.0
    rho = rho0 * (1 + p / b) ** (1 / 7.0)
    parts, n_f, n_w = _assemble(r, v, rho, np.zeros((0, 2)), np.zeros((0, 2)), rho0, dx, 2, dt_)
    parts = parts._replace(mass=jnp.asarray(rho * dx**2, dt_))
    static = Static(dim=2, n_fluid=n_f, n_wall=0, box=(L, L), periodic=(True, True), kernel=kernel, dx=dx,
                    cutoff=kern.support * h, density_diffusion=density_diffusion, shifting=shifting,
                    conserve_volume=conserve_volume, name="taylor_green")
    return Scene(make_state(parts), params, static)


def hydrostatic(*, dim: int = 2, n: int = 30, width_ratio: float = 1.0, H: float = 1.0, g: float = 9.81,
                rho0: float = 1000.0, nu: float = 0.0, c0: float = 0.0, kernel: str = "quintic",
                h_factor: float = 0.0, density_diffusion: float = 0.0, dtype: str = "float32") -> Scene:
    """Water at rest in a tank (walls at the bottom and the sides, free surface on top).

    n: particles over the depth H; width = width_ratio H. Density initialised
    hydrostatically through the Tait equation. c0 = 0 picks 10 sqrt(g H); nu = 0 picks a
    viscosity giving a gravity Reynolds number sqrt(g H) H / nu = 10, which damps the
    start-up acoustic waves within ~0.3 s for H = 1 m. Density diffusion is off by default:
    the Molteni-Colagrossi term is not consistent with a hydrostatic density gradient next
    to the free surface and the bottom (it gave 1.9 % errors in those layers).
    """
    kern, dt_ = _common(kernel, dtype, dim)
    for k_, val in dict(H=H, g=g, rho0=rho0, width_ratio=width_ratio).items():
        _positive(k_, val)
    _nonneg("nu", nu), _nonneg("c0", c0), _nonneg("h_factor", h_factor)
    _nonneg("density_diffusion", density_diffusion)
    _int_at_least("n", n, 6)
    dx = H / n
    h = (h_factor or H_OVER_DX[kernel]) * dx
    cutoff = kern.support * h
    nl = int(math.ceil(cutoff / dx - 1e-9))
    nw_ = max(1, int(round(width_ratio * n)))
    c0 = c0 or 10.0 * math.sqrt(g * H)
    nu = nu or math.sqrt(g * H) * H / 10.0
    pad = 2 * cutoff
    # walls: a U-shaped block of layers around the fluid, open at the top
    hor = [nw_ + 2 * nl] + ([nw_ + 2 * nl] if dim == 3 else [])
    full = lattice([hor[0], n + nl] + hor[1:], dx, origin=[pad] * dim)  # block incl. walls
    rel = (full - pad) / dx  # in units of dx from the block corner
    inside = np.ones(len(full), bool)
    for d in [0] + ([2] if dim == 3 else []):
        inside &= (rel[:, d] > nl) & (rel[:, d] < nl + nw_)
    inside &= rel[:, 1] > nl
    fluid, wall = full[inside], full[~inside]
    depth = (pad + nl * dx + H) - fluid[:, 1]
    b = rho0 * c0**2 / 7.0
    rho = rho0 * (1 + rho0 * g * depth / b) ** (1 / 7.0)
    parts, n_f, n_w = _assemble(fluid, np.zeros_like(fluid), rho, wall, np.zeros_like(wall), rho0, dx, dim, dt_)
    parts = parts._replace(mass=parts.mass.at[:n_f].set(jnp.asarray(rho * dx**dim, dt_)))
    ext = [hor[0] * dx + 2 * pad, (n + nl) * dx + 2 * pad + 2 * cutoff] + ([hor[1] * dx + 2 * pad] if dim == 3 else [])
    bf = [0.0, -g] + ([0.0] if dim == 3 else [])
    params = make_params(rho0=rho0, c0=c0, nu=nu, h=h, body_force=bf, dtype=dt_)
    static = Static(dim=dim, n_fluid=n_f, n_wall=n_w, box=tuple(ext), periodic=(False,) * dim, kernel=kernel,
                    dx=dx, cutoff=cutoff, density_diffusion=density_diffusion, name="hydrostatic")
    return Scene(make_state(parts), params, static)


def periodic_box(*, dim: int = 3, n: int = 20, L: float = 1.0, U: float = 1.0, re: float = 100.0,
                 rho0: float = 1.0, c0: float = 0.0, kernel: str = "wendland_c2", h_factor: float = 0.0,
                 seed: int = 0, dtype: str = "float32") -> Scene:
    """Fluid in a fully periodic box, n^dim particles, stirred by a random divergence-free
    field of a few low Fourier modes of amplitude ~U (no body force). Used for the momentum
    conservation test and the 3D benchmark. c0 = 0 picks 10 U; nu = U L / re.
    """
    kern, dt_ = _common(kernel, dtype, dim)
    for k_, val in dict(L=L, U=U, re=re, rho0=rho0).items():
        _positive(k_, val)
    _nonneg("c0", c0), _nonneg("h_factor", h_factor)
    _int_at_least("n", n, 8)
    dx = L / n
    h = (h_factor or H_OVER_DX[kernel]) * dx
    r = lattice([n] * dim, dx)
    rng = np.random.default_rng(seed)
    v = np.zeros_like(r)
    k0 = 2 * np.pi / L
    for _ in range(4):  # random solenoidal modes: a x k with a random amplitude vector
        kvec = rng.integers(-2, 3, size=dim).astype(float)
        if not kvec.any():
            kvec[0] = 1.0
        amp = rng.normal(size=dim)
        amp -= amp @ kvec / (kvec @ kvec) * kvec  # orthogonal to k -> divergence free
        phase = rng.uniform(0, 2 * np.pi)
        v += np.outer(np.sin(k0 * r @ kvec + phase), amp)
    v *= U / np.sqrt((v**2).sum(-1)).max()
    c0 = c0 or 10.0 * U
    params = make_params(rho0=rho0, c0=c0, nu=U * L / re, h=h, body_force=[0.0] * dim, dtype=dt_)
    parts, n_f, _ = _assemble(r, v, np.full(len(r), rho0), np.zeros((0, dim)), np.zeros((0, dim)), rho0, dx,
                              dim, dt_)
    static = Static(dim=dim, n_fluid=n_f, n_wall=0, box=(L,) * dim, periodic=(True,) * dim, kernel=kernel,
                    dx=dx, cutoff=kern.support * h, name="periodic_box")
    return Scene(make_state(parts), params, static)
