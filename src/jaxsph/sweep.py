"""``jaxsph sweep``: the reduced model vmapped over an (f, H0) grid -> phase diagram.

    jaxsph sweep calibrate/sweep_rollers.toml --grid f=10,20,30,40 --grid H0=25,50 \
        [--out DIR] [--batch-size B] [--set TABLE.KEY=VALUE] [--dry-run] [--quiet]

The grid points are flattened, padded to whole batches of ``B`` (so every batch has the
same shape and the simulation compiles once), and the batch axis is sharded over all local
devices with a 1-D ``jax.sharding.Mesh`` / ``NamedSharding``. Per grid point it records,
averaged over the last ``window_periods`` field periods:

* ``phi_R``      mean over frames of |rotational order| (observables.rotational_order)
* ``phi_R_signed`` time mean of the signed rotational order
* ``polar``      mean polar order of the velocities
* ``flock_order`` mean neighbour alignment (observables.neighbour_alignment) of the pairs
  closer than FLOCK_RANGE radii: local flocks (the paper's flocking state) show here while
  phi_R and the global polar order stay small
* ``speed``      mean speed [m/s] (per-frame velocities are displacements over one record
  interval, i.e. one field period by default)
* ``imbalance``  spinner imbalance of the window-averaged spins (spinners only;
  threshold 1 % of the field's angular frequency)

and writes ``DIR/sweep.h5`` (default DIR: ``out/<config stem>`` beside the config; h5py; arrays of shape (n_f, n_H0), the grids, the config
text) and ``DIR/phase_diagram.png`` (matplotlib, without pyplot).

Config (TOML; the tables are declared in ``TABLES`` with ``jaxsph.schema``, reference in
docs/config_reference.md; quantities as "<value> <unit>" strings or bare SI numbers)::

    [model]   kind = "rollers" | "spinners", n = 64, seed = 0
    [params]  radius = "60 um", moment = "2e-5 emu", alpha_s = 0.3, viscosity = "1 mPa s",
              alpha_t = 1.1e-6 (N s/m, optional), alpha_r = 5.4e-15 (N m s, optional),
              alpha_r_factor = 1.0, inertia_factor = 1.0 (multiplies I = 2/5 m a^2),
              kappa = 6.7e-7 (N/m, optional), noise = 0.0 (rad^2/s),
              disc_radius = "1.2 mm" (optional),
              noise_mode = "isotropic" (rollers: or "heading", noise about the wall normal only),
              align = 0.0, selfalign = 0.0 (rollers: heading alignment with the neighbours'
              rolling and toward the confinement force, reduced.HeadingAlignment; > 0
              adds the term)
    [time]    steps_per_period = 40 (spinners: 320), n_sub = 10, n_periods = 60, window_periods = 20
              (n_sub is a minimum: build_model raises it to reduced.required_n_sub of the
              grid's fastest point, min f and max H0, and prints the value used)
    [grid]    f = [10, 20, 30, 40]  (Hz), H0 = [25, 50]  (Oe)   (``--grid`` overrides)
    [phases]  gas = [10, 50], flock = [40, 50], vortex = [60, 50]  ([f in Hz, H0 in Oe]; optional,
              rollers; not used by the sweep: the (f, H0) at which ``jaxsph reproduce --params``
              runs each roller phase with these parameters, all three or none)
"""

from __future__ import annotations

import dataclasses
import inspect
import os
import time
from pathlib import Path
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph.analysis import observables as obs
from jaxsph import plotting
from jaxsph import reduced as R
from jaxsph import schema as S
from jaxsph import units
from jaxsph.errors import ConfigError

GRID_KEYS = ("f", "H0")
NOISE_MODES = ("isotropic", "heading")  # [params] noise_mode
TRACE_COUNT = {"batch": 0}  # incremented each time the batched simulation is traced (see trace_count)

_PHASES = ("gas", "flock", "vortex")
MODEL = S.Table("model", (
    S.Key("kind", "choice", "rollers", "the reduced model", choices=tuple(R.KINDS)),
    S.Key("n", "int", 64, "number of colloids", low=1),
    S.Key("seed", "int", 0, "seed of the initial positions and moments", low=0),
), doc="The model and its size.")
PARAMS = S.Table("params", (
    S.Key("radius", "length", 60e-6, "colloid radius", low=0.0, open_low=True),
    S.Key("moment", "moment", 2e-8, "magnetic moment", low=0.0, open_low=True),
    S.Key("alpha_s", "float", 0.3, "slipping factor", low=0.0, unit="-"),
    S.Key("viscosity", "viscosity", 1e-3, "fluid viscosity", low=0.0, open_low=True),
    S.Key("alpha_t", "float", None, "translational drag (unset: 6 pi mu a)", low=0.0, unit="N s/m"),
    S.Key("alpha_r", "float", None, "rotational drag (unset: 8 pi mu a^3)", low=0.0, unit="N m s"),
    S.Key("alpha_r_factor", "float", 1.0, "multiplies alpha_r", low=0.0),
    S.Key("inertia_factor", "float", 1.0, "multiplies the moment of inertia 2/5 m a^2", low=0.0,
          open_low=True),
    S.Key("kappa", "float", None, "trap stiffness (unset: rollers from the lens, spinners 0)", low=0.0,
          unit="N/m"),
    S.Key("noise", "float", 0.0, "rotational noise", low=0.0, unit="rad^2/s"),
    S.Key("disc_radius", "length", None, "disc of the initial positions (unset: area fraction 0.1)",
          low=0.0, open_low=True),
    S.Key("noise_mode", "choice", "isotropic", "rollers: `heading` turns the rolling direction only",
          choices=NOISE_MODES),
    S.Key("align", "float", 0.0, "rollers: heading alignment with the neighbours' rolling", low=0.0),
    S.Key("selfalign", "float", 0.0, "rollers: heading turn toward the confinement force", low=0.0),
), doc="Physical parameters of the reduced model.")
TIME = S.Table("time", (
    S.Key("steps_per_period", "int", None, "time steps per field period (unset: 40, spinners 320)", low=1),
    S.Key("n_sub", "int", 10, "rotational sub-steps per step (a minimum, raised for the grid's "
          "fastest point)", low=1),
    S.Key("n_periods", "int", 60, "field periods simulated", low=1),
    S.Key("window_periods", "int", 20, "last periods averaged (<= n_periods)", low=1),
), doc="Time stepping and the averaging window.")
GRID = S.Table("grid", (
    S.Key("f", "floats", [10.0, 20.0, 30.0, 40.0], "field frequencies", low=0.0, open_low=True, unit="Hz"),
    S.Key("H0", "floats", [25.0, 50.0], "field amplitudes", low=0.0, unit="Oe"),
), doc="The (f, H0) grid (`--grid` overrides it).")
PHASES = S.Table("phases", tuple(
    S.Key(name, "floats", None, f"[f in Hz, H0 in Oe] of the {name} phase", low=0.0, open_low=True)
    for name in _PHASES),
    doc="Optional, rollers; all three or none. Not used by the sweep: the (f, H0) at which "
        "`jaxsph reproduce --params` runs each roller phase with these parameters.")
TABLES = (MODEL, PARAMS, TIME, GRID, PHASES)
RENAMED = {"params": {"radius_um": "radius", "moment_emu": "moment"}}  # the keywords of reduced.rollers_scene

@dataclasses.dataclass(frozen=True)
class SweepConfig:
    kind: str = "rollers"
    n: int = 64
    seed: int = 0
    radius: float = 60e-6  # [m]
    moment: float = 2e-8  # [A m^2]
    alpha_s: float = 0.3
    viscosity: float = 1e-3  # [Pa s]
    alpha_t: Optional[float] = None
    alpha_r: Optional[float] = None
    alpha_r_factor: float = 1.0
    inertia_factor: float = 1.0  # effective moment of inertia / (2/5 m a^2)
    kappa: Optional[float] = None
    noise: float = 0.0
    noise_mode: str = "isotropic"  # "heading": the noise is a reduced.HeadingNoise term (rollers)
    align: float = 0.0  # heading alignment with the neighbours (rollers, reduced.HeadingAlignment)
    selfalign: float = 0.0  # heading turn toward the confinement force (rollers)
    disc_radius: Optional[float] = None
    steps_per_period: int = 40
    n_sub: int = 10
    n_periods: int = 60
    window_periods: int = 20
    f: tuple = (10.0, 20.0, 30.0, 40.0)  # [Hz]
    H0: tuple = (25.0, 50.0)  # [Oe]
    phases: Optional[tuple] = None  # ((name, f [Hz], H0 [Oe]), ...) for jaxsph reproduce --params


# ---------------------------------------------------------------------------- config
def config_from_dict(d: dict) -> SweepConfig:
    """Validate a parsed TOML dict into a :class:`SweepConfig` (ConfigError on bad input)."""
    doc = S.check_document(d, TABLES, renamed=RENAMED)
    kw = {**doc["model"], **doc["params"], **doc["time"]}
    if kw["steps_per_period"] is None:
        # the model's own default: spinners take 320 (resolves their underdamped contacts, see
        # reduced.spinners_scene), rollers 40
        scene = R.spinners_scene if kw["kind"] == "spinners" else R.rollers_scene
        kw["steps_per_period"] = inspect.signature(scene).parameters["steps_per_period"].default
    kw.update({k: tuple(v) for k, v in doc["grid"].items()})
    ph = d.get("phases")
    if ph:
        given = [name for name in _PHASES if doc["phases"][name] is not None]
        if len(given) != len(_PHASES):
            raise ConfigError(f"phases: give all of {', '.join(_PHASES)} as [f_Hz, H0_Oe], "
                              f"got {', '.join(sorted(ph))}")
        out = []
        for name in _PHASES:
            v = doc["phases"][name]
            if len(v) != 2:
                raise ConfigError(f"phases.{name}: expected [f_Hz, H0_Oe], got {ph[name]!r}")
            out.append((name, v[0], v[1]))
        kw["phases"] = tuple(out)
    cfg = SweepConfig(**kw)
    if cfg.window_periods > cfg.n_periods:
        raise ConfigError(f"time.window_periods: {cfg.window_periods} exceeds time.n_periods = {cfg.n_periods}")
    return cfg


def load_config(path, overrides=()) -> SweepConfig:
    """Read and validate a sweep TOML (ConfigError, one line, on any problem); ``overrides``:
    ``--set TABLE.KEY=VALUE`` items (``schema.apply_overrides``)."""
    return config_from_dict(S.read_toml(path, "sweep config", overrides)[0])


def _grid_values(vals, key):
    return tuple(GRID.key(key).check(f"grid.{key}", list(vals)))


def parse_grid_args(items) -> dict:
    """``["f=10,20", "H0=25"]`` -> {"f": (10.0, 20.0), "H0": (25.0,)} (ConfigError if bad)."""
    out = {}
    for item in items or ():
        key, sep, vals = item.partition("=")
        key = key.strip()
        if not sep or key not in GRID_KEYS:
            raise ConfigError(f"--grid: expected KEY=v1,v2,... with KEY one of {', '.join(GRID_KEYS)}, got {item!r}")
        try:
            values = [float(v) for v in vals.split(",") if v.strip()]
        except ValueError:
            raise ConfigError(f"--grid {key}: values must be numbers separated by commas, got {vals!r}") from None
        out[key] = _grid_values(values, key)
    return out


# ---------------------------------------------------------------------------- model
def build_model(cfg: SweepConfig, dtype=None):
    """(state0, base params, static) for the config (the grid fills in f and b0)."""
    common = dict(f=cfg.f[0], h0_oe=cfg.H0[0], radius_um=cfg.radius * 1e6,
                  moment_emu=units.Am2_to_emu(cfg.moment), viscosity=cfg.viscosity,
                  alpha_t=cfg.alpha_t, alpha_r=cfg.alpha_r, noise=cfg.noise, disc_radius=cfg.disc_radius,
                  seed=cfg.seed, steps_per_period=cfg.steps_per_period, n_sub=cfg.n_sub,
                  n_periods=cfg.n_periods, dtype=dtype)
    if cfg.kind == "rollers":
        s0, p, st = R.rollers_scene(cfg.n, alpha_s=cfg.alpha_s, kappa=cfg.kappa, **common)
    else:
        s0, p, st = R.spinners_scene(cfg.n, kappa=cfg.kappa or 0.0, **common)
    p = p._replace(alpha_r=p.alpha_r * cfg.alpha_r_factor, inertia=p.inertia * cfg.inertia_factor)
    terms = []
    if cfg.align > 0 or cfg.selfalign > 0:
        if cfg.kind != "rollers":
            raise ConfigError("params.align/selfalign: the heading alignment is a rollers term; use 0 for spinners")
        terms.append(R.heading_alignment(cfg.align, cfg.selfalign, dtype=p.f.dtype))
    if cfg.noise_mode == "heading":
        if cfg.kind != "rollers":
            raise ConfigError("params.noise_mode: 'heading' noise is a rollers option; spinners take 'isotropic'")
        # the noise turns the rolling direction only: a HeadingNoise term instead of the isotropic noise
        p = p._replace(noise=jnp.zeros_like(p.noise))
        st = dataclasses.replace(st, rotational_noise=False)
        if cfg.noise > 0:
            terms.append(R.heading_noise(cfg.noise, dtype=p.f.dtype))
    p = p._replace(terms=tuple(terms))
    # every grid point shares one static (one compilation): raise n_sub so that the sub-step
    # resolves the fastest rotation of the grid (reduced.required_n_sub; under-resolved
    # sub-steps made lone rollers roll spuriously at low f / high H0)
    st = R.resolve_n_sub(p, st, [(f, units.oe_to_tesla(h)) for f in cfg.f for h in cfg.H0])
    return s0, p, st


def grid_params(base: R.ReducedParams, f_values, h0_values):
    """Batched params (G = n_f * n_H0 leading axis, f-major) with f and b0 from the grid."""
    ff, hh = np.meshgrid(np.asarray(f_values, float), np.asarray(h0_values, float), indexing="ij")
    g = ff.size
    batch = jax.tree_util.tree_map(lambda x: jnp.broadcast_to(x, (g,) + x.shape), base)
    dt = base.f.dtype
    return batch._replace(f=jnp.asarray(ff.ravel(), dt), b0=jnp.asarray(units.oe_to_tesla(hh.ravel()), dt))


FLOCK_RANGE = 4.0  # radii: centre distance of the pairs whose alignment is ``flock_order``


def point_metrics(traj: R.Trajectory, params: R.ReducedParams, static: R.ReducedStatic, n_window: int):
    """Order parameters of one run over its last ``n_window`` frames (dict of scalars)."""
    r, v = traj.r[-n_window:], traj.v[-n_window:]
    phi = obs.rotational_order(r, v)
    out = dict(phi_R=jnp.mean(jnp.abs(phi)), phi_R_signed=jnp.mean(phi),
               polar=jnp.mean(obs.polar_order(v)), speed=jnp.mean(obs.mean_speed(v)),
               flock_order=jnp.mean(obs.neighbour_alignment(r, v, FLOCK_RANGE * params.radius)))
    if static.kind == "spinners":
        spin = jnp.mean(traj.spin[-n_window:], axis=0)  # interval means: no aliasing
        out["imbalance"] = obs.spinner_imbalance(spin, threshold=0.01 * 2 * jnp.pi * params.f)
    return out


_RUNNERS = {}


def trace_count() -> int:
    """How many times a batched simulation has been traced (compiled) in this process."""
    return TRACE_COUNT["batch"]


def clear_runner_cache():
    """Forget the jitted batch runners (the next ``run_sweep`` traces again)."""
    _RUNNERS.clear()


def batch_runner(static: R.ReducedStatic, n_window: int):
    """Jitted (state0, params_batch) -> metrics dict, cached per (static, n_window)."""
    key = (static, n_window)
    if key not in _RUNNERS:
        def run(state0, pbatch):
            TRACE_COUNT["batch"] += 1  # Python side effect: runs only while tracing

            def one(p):
                _, traj = R.simulate(state0, p, static)
                return point_metrics(traj, p, static, n_window)

            return jax.vmap(one)(pbatch)

        _RUNNERS[key] = jax.jit(run)
    return _RUNNERS[key]


def _pad_to(x, size):
    pad = size - x.shape[0]
    if pad == 0:
        return x
    return jnp.concatenate([x, jnp.broadcast_to(x[-1:], (pad,) + x.shape[1:])], axis=0)


def run_sweep(state0, base, static, f_values, h0_values, *, n_window, batch_size=None, devices=None):
    """Run the grid in equal batches sharded over ``devices``; returns dict of (n_f, n_H0) arrays."""
    devices = list(devices or jax.local_devices())
    nd = len(devices)
    pgrid = grid_params(base, f_values, h0_values)
    g = pgrid.f.shape[0]
    b = g if batch_size is None else int(batch_size)
    if b < 1:
        raise ConfigError(f"--batch-size: must be >= 1, got {batch_size}")
    b = min(b, g)
    b = -(-b // nd) * nd  # whole multiple of the device count
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    shard = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    repl = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    state0 = jax.device_put(state0, repl)
    runner = batch_runner(static, n_window)
    chunks = []
    for start in range(0, g, b):
        pb = jax.tree_util.tree_map(lambda x: _pad_to(x[start:start + b], b), pgrid)
        pb = jax.device_put(pb, shard)
        res = runner(state0, pb)
        chunks.append({k: np.asarray(v)[: min(b, g - start)] for k, v in res.items()})
    out = {k: np.concatenate([c[k] for c in chunks]).reshape(len(f_values), len(h0_values)) for k in chunks[0]}
    return out


# ---------------------------------------------------------------------------- output
def write_outputs(out_dir, cfg: SweepConfig, f_values, h0_values, metrics, config_text=""):
    import h5py

    os.makedirs(out_dir, exist_ok=True)
    h5_path = os.path.join(out_dir, "sweep.h5")
    tmp = h5_path + ".tmp"
    with h5py.File(tmp, "w") as fh:
        fh.create_dataset("f", data=np.asarray(f_values))
        fh.create_dataset("H0", data=np.asarray(h0_values))
        fh["f"].attrs["units"] = "Hz"
        fh["H0"].attrs["units"] = "Oe"
        for k, v in metrics.items():
            fh.create_dataset(k, data=v)
            fh[k].attrs["axes"] = "f, H0"
            fh[k].attrs["units"] = "m/s" if k == "speed" else "1"  # the order parameters are pure numbers
        fh.attrs["kind"] = cfg.kind
        fh.attrs["config"] = config_text
        fh.attrs["settings"] = repr(cfg)
    os.replace(tmp, h5_path)

    keys = ["phi_R", "flock_order", "speed"] + (["imbalance"] if "imbalance" in metrics else [])
    fig, axes = plotting.subplots(1, len(keys), figsize=(4.2 * len(keys), 3.6), squeeze=False)
    for ax, k in zip(axes[0], keys):
        data = metrics[k] * (1e3 if k == "speed" else 1.0)
        im = ax.imshow(data.T, origin="lower", aspect="auto", cmap="viridis",
                       extent=_extent(f_values, h0_values))
        ax.set_xlabel("f [Hz]")
        ax.set_ylabel("H0 [Oe]")
        ax.set_title({"phi_R": "|phi_R|", "flock_order": f"neighbour alignment (< {FLOCK_RANGE:g} a)",
                      "speed": "mean speed [mm/s]", "imbalance": "spinner imbalance"}[k])
        fig.colorbar(im, ax=ax)
    fig.suptitle(f"reduced model sweep: {cfg.kind}, N = {cfg.n}")
    fig.tight_layout()
    png = os.path.join(out_dir, "phase_diagram.png")
    fig.savefig(png, dpi=110)
    plotting.close(fig)
    return h5_path, png


def _extent(xs, ys):
    def edges(v):
        v = np.asarray(v, float)
        if len(v) == 1:
            return v[0] - 0.5, v[0] + 0.5
        d = np.diff(v)
        return v[0] - d[0] / 2, v[-1] + d[-1] / 2
    return (*edges(xs), *edges(ys))


# ---------------------------------------------------------------------------- CLI
def add_arguments(parser):
    parser.add_argument("config", help="sweep TOML config (e.g. calibrate/sweep_rollers.toml)")
    parser.add_argument("--grid", action="append", default=[], metavar="KEY=v1,v2,...",
                        help="grid values for f [Hz] or H0 [Oe]; repeat for both (overrides [grid])")
    parser.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                        help="override a config key (repeatable; VALUE in TOML syntax), e.g. --set model.n=32")
    parser.add_argument("--out", default=None, help="output directory (default: out/<config name> beside the config)")
    parser.add_argument("--batch-size", type=int, default=None,
                        help="grid points per compiled batch (default: all at once)")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the grid, the step counts and the resolved settings; run nothing")


def _check_finite(params, state0) -> None:
    """ConfigError when a parameter or initial value overflowed the model's float type."""
    for tree, what in ((params, "params"), (state0, "initial state")):
        for path, leaf in jax.tree_util.tree_flatten_with_path(tree)[0]:
            arr = np.asarray(leaf)
            if arr.dtype.kind == "f" and arr.size and not np.all(np.isfinite(arr)):
                raise ConfigError(f"{what}{jax.tree_util.keystr(path)}: not finite in {arr.dtype} (a value beyond "
                                  f"{np.finfo(arr.dtype).max:.3g}); lower it, or run with --x64")


def default_output(config_path) -> str:
    """``out/<config stem>`` in the config file's folder."""
    p = Path(config_path)
    return str(p.parent / "out" / p.stem)


def main(args) -> int:
    from jaxsph import resources

    raw, text = S.read_toml(args.config, "sweep config", args.set)
    cfg = dataclasses.replace(config_from_dict(raw), **parse_grid_args(args.grid))
    if args.batch_size is not None and args.batch_size < 1:
        raise ConfigError(f"--batch-size: must be >= 1, got {args.batch_size}")
    out = args.out if args.out is not None else default_output(args.config)
    points = min(args.batch_size or len(cfg.f) * len(cfg.H0), len(cfg.f) * len(cfg.H0))
    need = resources.check_sweep_memory(cfg.n, points, cfg.n_periods * cfg.steps_per_period)
    if args.dry_run:
        steps = cfg.n_periods * cfg.steps_per_period
        print(f"sweep: {cfg.kind}, N = {cfg.n}, {len(cfg.f)} x {len(cfg.H0)} = {len(cfg.f) * len(cfg.H0)} grid points "
              f"(f = {list(cfg.f)} Hz, H0 = {list(cfg.H0)} Oe), {steps:,} steps each (n_sub >= {cfg.n_sub}); "
              f"would write {out}/sweep.h5 and phase_diagram.png")
        print(f"memory: ~{resources.fmt_bytes(need)} for a batch of {points} grid points (every step counted)")
        print(f"settings: {cfg}")
        return 0
    resources.check_output_folder(out)
    quiet = getattr(args, "quiet", False)
    s0, base, static = build_model(cfg)
    _check_finite(base, s0)
    sub_steps = static.n_sub * cfg.steps_per_period * cfg.n_periods
    if sub_steps > resources.MAX_STEPS:
        raise ConfigError(f"time: the grid's fastest rotation needs n_sub = {static.n_sub:.3g} sub-steps per step, "
                          f"{sub_steps:.3g} in all (more than {resources.MAX_STEPS:,}); lower params.moment or the "
                          "largest grid.H0, or raise time.steps_per_period")
    n_window = cfg.window_periods * cfg.steps_per_period // static.every
    t0 = time.perf_counter()
    metrics = run_sweep(s0, base, static, cfg.f, cfg.H0, n_window=n_window, batch_size=args.batch_size)
    wall = time.perf_counter() - t0
    h5, png = write_outputs(out, dataclasses.replace(cfg, n_sub=static.n_sub), cfg.f, cfg.H0, metrics, text)
    print(f"sweep: {cfg.kind}, N = {cfg.n}, n_sub = {static.n_sub}, {len(cfg.f)} x {len(cfg.H0)} points on "
          f"{len(jax.local_devices())} device(s) in {wall:.1f} s -> {h5}, {png}")
    if quiet:  # the table is in sweep.h5
        return 0
    print("   f[Hz]  H0[Oe]   |phi_R|   polar   flock   speed[mm/s]" + ("  imbalance" if "imbalance" in metrics else ""))
    for i, f in enumerate(cfg.f):
        for j, h in enumerate(cfg.H0):
            line = (f"{f:8.2f} {h:7.2f} {metrics['phi_R'][i, j]:9.3f} {metrics['polar'][i, j]:7.3f} "
                    f"{metrics['flock_order'][i, j]:7.3f} {1e3 * metrics['speed'][i, j]:12.3f}")
            if "imbalance" in metrics:
                line += f" {metrics['imbalance'][i, j]:10.3f}"
            print(line)
    return 0
