"""``jaxsph run CONFIG.toml [--out FILE.h5] [--set TABLE.KEY=VALUE] [--dry-run] [--resume] [--overwrite] [--quiet]``.

What a run does:

0. load and validate the config (``jaxsph.config``; ``--set`` items applied first), then,
   before anything is built (``jaxsph.resources``): every scene float finite in the run's
   float type, the estimated memory against MemAvailable, an explicit dt's step count
   (finite, an int32, resolvable by the float time), the output folder (exists, writable, free
   disk) and the lock ``FILE.h5.lock`` (a second run on the same output is refused; a lock
   left by a killed run is taken over). ``--dry-run`` prints the estimate and the resolved
   config and stops. Without ``--out`` the output is ``out/<config stem>.h5`` beside the config;
1. build the scene it names and check its floats and derived scales against the dtype's range;
2. compute the time-step limits on the initial (primed) state and print them and the chosen
   dt (one line each); dt is then shrunk, if needed, to ``t_end / n_steps`` with
   ``n_steps = ceil(t_end / dt)`` so the run ends exactly at ``t_end``;
   Scenes with rigid colloids (``jaxsph.scenes.COLLOID_SCENES``: ``single_roller``,
   ``roller_ensemble``, ``sedimentation``, ...) run the coupled fluid-colloid step of
   ``jaxsph.colloids.rigid``; their limits add the field and contact limits of
   ``timestep.colloid_time_step_limits``, with the colloid speed bound 2 pi f a_max when an
   AC field drives them (a roller's no-slip rolling speed), and after every chunk the run
   checks the limits that move during a run (contact range with the fastest colloid speed of
   any step of the chunk, contact damping with the present gap) against dt; if dt exceeds
   one it stops as unstable (exit 3) asking for a smaller time.dt. A dt forced with
   time.force_dt is not re-checked, nor is a run resumed with ``--force-dt`` (from its checkpoint
   on; the output's ``limits_unchecked_from_step`` says where). (A scene with no field whose colloids start at rest has
   no speed bound at t = 0, so its contact-range limit starts at inf; such a run may stop
   this way partway and say which dt to use.) Their output also holds the colloids' rigid
   state per snapshot (``/colloids/...``) and the bodies and the external drive once
   (``/setup/...``, see ``jaxsph.io``); the checkpoint holds a SHA-256 of those, and a resume
   whose scene builds different ones is refused;
3. step in chunks of ``output.snapshot_every`` steps (one jitted ``lax.scan`` per chunk),
   appending a snapshot after each chunk (and at step 0) to ``FILE.h5.partial``, and every
   ``output.checkpoint_every`` steps (and at step 0) writing ``FILE.ckpt.h5`` atomically;
4. at the end: mark the output complete, rename it to ``FILE.h5``, write ``FILE.xmf`` and
   delete the checkpoint.

``--resume`` continues from ``FILE.ckpt.h5`` (or, when that one is missing or damaged, from
the spare ``FILE.ckpt.h5.prev``, saying so on stderr; ``jaxsph.checkpoint``): the config must resolve to the same values
as the checkpoint's, the snapshots written after the checkpoint are dropped from the partial
file, and the run continues with the checkpoint's dt. Every run rebuilds its neighbour list
right after writing a checkpoint, from the checkpointed state and with the capacity stored
in it, which is what a resumed run does first; so a resumed run repeats the uninterrupted
one bit for bit (same compiled program, same inputs).

Failures: an unstable run (NaN, density out of bounds, neighbour-list blow-up) stops at the
chunk in which it happened; the partial output is marked ``status = "unstable: ..."`` and
kept with the last good checkpoint, and ``jaxsph.errors.UnstableRunError`` propagates (exit
status 3). Bad configs and inputs raise ``ConfigError``/``InputError`` (exit status 2).
SIGTERM (a batch scheduler's warning) is handled like Ctrl-C: the partial output is marked
``status = "interrupted"`` and the checkpoint is kept (exit status 130).
Without ``--resume`` an existing ``FILE.h5`` or an unfinished ``FILE.h5.partial`` is never
overwritten unless ``--overwrite`` is given; even then the old ``FILE.h5`` stays until the
new run has completed.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np

from jaxsph import __version__
from jaxsph import checkpoint as jck
from jaxsph import io as jio
from jaxsph import resources
from jaxsph.config import RunConfig, load_config, run_scenes
from jaxsph.errors import ConfigError, InputError, UnstableRunError

# The SPH and colloid modules (jaxsph.sph, jaxsph.colloids; they load jax-md, ~10 s on a busy
# CPU) are imported inside the functions that need them, so ``jaxsph run --help`` answers at once.


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", help="TOML run configuration (see jaxsph.config for the schema)")
    parser.add_argument("--out", default=None, metavar="FILE.h5",
                        help="output file (default: out/<config name>.h5 beside the config); "
                             "FILE.h5.partial while running, FILE.ckpt.h5 (and its spare FILE.ckpt.h5.prev) "
                             "holds the checkpoint, FILE.h5.lock marks the running job, FILE.xmf is the "
                             "ParaView sidecar")
    parser.add_argument("--set", action="append", default=[], metavar="TABLE.KEY=VALUE",
                        help="override a config key (repeatable; VALUE in TOML syntax, a bare word is a "
                             "string), e.g. --set scene.n=40 --set time.t_end=0.1")
    parser.add_argument("--dry-run", action="store_true",
                        help="print the resource estimate and the resolved config; run nothing")
    parser.add_argument("--resume", action="store_true",
                        help="continue an interrupted run from FILE.ckpt.h5")
    parser.add_argument("--devices", type=int, default=1, metavar="N",
                        help="split the fluid's particles over the first N devices (default 1; fluid "
                             "scenes only; see docs/multi_device.md)")
    parser.add_argument("--force-dt", action="store_true",
                        help="with --resume: continue a coupled run that stopped because an in-run "
                             "time-step limit (contact range / damping) fell below dt; those checks "
                             "stay off from the checkpoint on, and the output records the step")
    parser.add_argument("--overwrite", action="store_true",
                        help="start afresh even if FILE.h5 or an unfinished FILE.h5.partial exists")


def default_output(config_path) -> Path:
    """``out/<config stem>.h5`` in the config file's folder (the folder is created when used)."""
    p = Path(config_path)
    return p.parent / "out" / (p.stem + ".h5")


def main(args) -> int:
    cfg = load_config(args.config, overrides=args.set)
    quiet = getattr(args, "quiet", False)
    say = (lambda *a: None) if quiet else (lambda msg: print(msg, flush=True))
    if args.devices < 1:
        raise ConfigError(f"--devices: must be a positive number of devices, got {args.devices}")
    if args.resume and args.overwrite:
        raise ConfigError("--resume and --overwrite exclude each other")
    force_dt = getattr(args, "force_dt", False)
    if force_dt and not args.resume:
        raise ConfigError("--force-dt only goes with --resume; for a new run set time.force_dt = true "
                          "with an explicit time.dt")
    resources.check_config_floats(cfg)
    est = resources.estimate_run(cfg)
    out = Path(args.out) if args.out is not None else default_output(args.config)
    if args.dry_run:
        for line in est.lines():
            print(line)
        print(f"resolved config ({cfg.source}):")
        print(cfg.to_toml(), end="")
        resources.check_estimate(est, resources.existing_parent(out.parent))
        return 0
    if args.out is None:
        resources.check_output_folder(out.parent)
        resources.check_estimate(est, resources.existing_parent(out.parent))
        out.parent.mkdir(parents=True, exist_ok=True)
    resources.check_output_path(out)
    resources.check_estimate(est, out.parent)
    paths = jio.OutputPaths.for_output(out)
    with resources.OutputLock(paths.final), _sigterm_as_interrupt():
        if args.resume:
            return _resume(cfg, paths, say=say, quiet=quiet, force_dt=force_dt, devices=args.devices)
        _check_fresh_start(paths, overwrite=args.overwrite)
        return _fresh(cfg, paths, say=say, quiet=quiet, devices=args.devices)


_SIGTERM_SEEN = threading.Event()


@contextlib.contextmanager
def _sigterm_as_interrupt():
    """Turn SIGTERM into KeyboardInterrupt while the run goes (main thread only). The handler also
    sets a flag that the loop checks after every chunk (``_stop_if_signalled``): Python drops an
    exception raised while it runs a weakref callback or a ``__del__`` ("Exception ignored in ..."), so a
    signal that lands there would otherwise be lost and the run would go on to the end (seen once in CI)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        _SIGTERM_SEEN.set()
        raise KeyboardInterrupt(f"signal {signum}")

    _SIGTERM_SEEN.clear()
    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)
        _SIGTERM_SEEN.clear()


def _stop_if_signalled():
    """Raise the KeyboardInterrupt of a SIGTERM whose own exception was swallowed."""
    if _SIGTERM_SEEN.is_set():
        raise KeyboardInterrupt(f"signal {int(signal.SIGTERM)}")


# --------------------------------------------------------------------------- setup


def _build_scene(cfg: RunConfig):
    """The scene; an overflow while it is built (numpy or Python floats) is a ConfigError."""
    try:
        with np.errstate(over="raise"):
            return run_scenes()[cfg.scene_name](**cfg.scene_kwargs)
    except (OverflowError, FloatingPointError) as exc:
        raise ConfigError(f"scene {cfg.scene_name}: a value overflowed while the scene was built "
                          f"({_one_line(exc)}); lower the scene's values or run in float64") from None


class _CoupledRun:
    """``integrate.Simulator``'s interface (allocate, prime, advance, limits) for a
    ``rigid.ColloidScene``: fluid and rigid colloids stepped together by
    ``rigid.CoupledSimulator``, with the driver's stability checks after each chunk."""

    # limits that change during a run (speed, gap) and are re-checked after every chunk; the
    # contact stiffness is fixed by the scene, so dt can only exceed it when forced
    CHECKED = ("contact_range", "contact_damping")

    def __init__(self, scene, dt, *, check_limits=True):
        import jax

        from jaxsph.colloids import rigid

        self.static, self.params, self.bodies, self.ext = scene.static, scene.params, scene.bodies, scene.ext
        self._sim = rigid.CoupledSimulator(scene.static, scene.bodies, scene.params, scene.ext, dt,
                                           record=_max_colloid_speed)
        self._prime = jax.jit(rigid.make_coupled_prime(scene.static, scene.bodies))
        self.check_limits = check_limits
        radius = float(np.max(np.asarray(scene.bodies.radius)))
        driven = float(scene.ext.freq) > 0 and float(scene.ext.b0) != 0
        self.speed_bound = 2.0 * math.pi * float(scene.ext.freq) * radius if driven else 0.0

    dt = property(lambda self: self._sim.dt, lambda self, v: setattr(self._sim, "dt", v))
    extra_capacity = property(lambda self: self._sim.extra_capacity,
                              lambda self, v: setattr(self._sim, "extra_capacity", v))

    def allocate(self, state):
        return self._sim.allocate(state)

    def prime(self, state, nbrs):
        return self._prime(state, nbrs, self.params, self.ext)

    def limits(self, state, speed: float = 0.0) -> dict:
        from jaxsph.sph.timestep import colloid_time_step_limits

        return colloid_time_step_limits(state, self.params, self.static, self.bodies, self.ext,
                                        speed=max(self.speed_bound, speed))

    def advance(self, state, nbrs, n_steps):
        out, nbrs, vmax = self._sim.advance(state, nbrs, n_steps)
        step = int(out.sim.step)
        P = out.sim.particles
        nf = self.static.n_fluid
        lo, hi = self.static.density_bounds
        rho = np.asarray(P.rho[:nf]) / float(self.params.rho0)
        if not (np.all(np.isfinite(np.asarray(out.colloids.R))) and np.all(np.isfinite(rho))):
            raise UnstableRunError(f"coupled run went non-finite in the chunk ending at step {step}", step)
        if rho.min() < lo or rho.max() > hi:
            raise UnstableRunError(f"fluid density outside {self.static.density_bounds} x rho0 at step {step}; "
                                   "likely cause: dt too large or sound speed c0 too low", step)
        outside = colloids_outside_walls(np.asarray(out.colloids.R), getattr(self.ext, "wall", None))
        if outside:
            raise UnstableRunError(f"at step {step} {outside}; the run is stopped rather than continued with a "
                                   "colloid inside the wall particles", step)
        speed = float(np.max(np.asarray(vmax)))  # the fastest colloid at any step of the chunk
        if self.check_limits:
            lim = self.limits(out, speed)
            for name in self.CHECKED:
                if self.dt > lim[name] * (1 + 1e-6):
                    raise UnstableRunError(
                        f"in the chunk ending at step {step} the {name} limit fell to {lim[name]:.4g} s, below "
                        f"dt = {self.dt:.4g} s (colloid speed up to {speed:.4g} m/s, or a colloid closer to the "
                        f"wall than at the start); set time.dt <= {lim[name]:.4g} (or time.force_dt = true)", step)
        return out, nbrs, {"capacity": int(nbrs.idx.shape[1]), "max_colloid_speed": speed}

    def setup_fingerprint(self) -> str:
        """SHA-256 of every leaf of the colloid bodies and the external drive (field, wall):
        what ``params``/``static`` do not cover; a resumed run must see the same."""
        import hashlib

        h = hashlib.sha256()
        for name, leaf in jio._leaves_with_names({"bodies": self.bodies, "ext": self.ext}):
            arr = np.asarray(leaf)
            h.update(f"{name}:{arr.dtype}:{arr.shape}:".encode())
            h.update(np.ascontiguousarray(arr).tobytes())
        return h.hexdigest()


def colloids_outside_walls(R, wall) -> str:
    """'' if every colloid centre lies between the contact wall plane and its lid (when set),
    else a message naming the first one outside and its height. R: (nc, D) centres [m]."""
    if wall is None:
        return ""
    z = R[:, -1]
    lo, hi = float(wall.z), (float(wall.z_top) if getattr(wall, "z_top", None) is not None else math.inf)
    bad = np.flatnonzero((z <= lo) | (z >= hi))
    if bad.size == 0:
        return ""
    i = int(bad[0])
    where = f"below the wall plane z = {lo:.4g}" if z[i] <= lo else f"above the lid plane z_top = {hi:.4g}"
    return f"colloid {i} (of {bad.size} outside) has its centre at z = {z[i]:.4g} m, {where}"


def _max_colloid_speed(cs):
    import jax.numpy as jnp

    return jnp.sqrt(jnp.max(jnp.sum(cs.colloids.V ** 2, axis=-1)))


def _make_runner(scene, dt, devices: int = 1):
    """The stepping driver for a fluid ``Scene`` (over ``devices`` devices) or a ``ColloidScene``."""
    from jaxsph.sph.integrate import Simulator
    from jaxsph.colloids.rigid import ColloidScene

    if isinstance(scene, ColloidScene):
        if devices > 1:
            raise ConfigError(f"--devices {devices}: scenes with rigid colloids run on one device")
        return _CoupledRun(scene, dt)
    if devices > 1:
        from jaxsph.sph.sharding import ShardedSimulator

        return ShardedSimulator(scene.static, scene.params, dt, devices=devices)
    return Simulator(scene.static, scene.params, dt)


def _limits(runner, state) -> dict:
    if isinstance(runner, _CoupledRun):
        return runner.limits(state)
    from jaxsph.sph.timestep import time_step_limits

    return time_step_limits(state, runner.params, runner.static)


def plan_steps(t_end: float, dt: float, itemsize: int = 4) -> tuple[float, int]:
    """(dt', n) with n = ceil(t_end / dt) steps and dt' = t_end / n <= dt; ConfigError when n is
    not finite or too large (``resources.check_steps``)."""
    n = resources.check_steps(t_end, dt, itemsize=itemsize)
    return t_end / n, n


def _check_fresh_start(paths: jio.OutputPaths, *, overwrite: bool) -> None:
    if overwrite:
        return
    if paths.final.exists():
        state = "a complete" if jio.is_complete(paths.final) else "an"
        raise ConfigError(f"--out {paths.final}: {state} output file already exists; "
                          "pass --overwrite to replace it")
    if paths.partial.exists() or paths.checkpoint.exists() or jck.spare_path(paths.checkpoint).exists():
        raise ConfigError(f"--out {paths.final}: an unfinished run left {paths.partial.name} / "
                          f"{paths.checkpoint.name}; pass --resume to continue it or --overwrite "
                          "to start again")


def _describe_scene(cfg, static, state) -> str:
    sim = jio.fluid_state(state)
    parts = [f"{static.n_fluid} fluid"]
    if static.n_wall:
        parts.append(f"{static.n_wall} wall")
    if static.n_colloid:
        parts.append(f"{static.n_colloid} colloid")
    col = jio.colloid_state(state)
    bodies = "" if col is None else f" ({col.R.shape[0]} rigid colloids)"
    return (f"scene {cfg.scene_name}: {static.dim}D, {' + '.join(parts)} particles{bodies}, "
            f"{sim.particles.r.dtype}")


def _fresh(cfg: RunConfig, paths: jio.OutputPaths, *, say, quiet: bool, devices: int = 1) -> int:
    from jaxsph.sph.timestep import choose_dt

    scene = _build_scene(cfg)
    resources.check_scene_range(scene, f"scene {cfg.scene_name}")
    static, params = scene.static, scene.params
    say(_describe_scene(cfg, static, scene.state))
    # The force limit needs the accelerations of the initial state: prime it first. dt is
    # a traced argument of the Simulator's chunk, so setting it afterwards is safe.
    sim = _make_runner(scene, 1.0, devices)
    nbrs = sim.allocate(scene.state)
    state = sim.prime(scene.state, nbrs)
    limits = _limits(sim, state)
    say(_describe_limits(limits))
    dt = choose_dt(limits, cfg.dt, force=cfg.force_dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ConfigError(f"time.dt: no finite stability limit for this scene ({limits}); set time.dt")
    itemsize = np.asarray(params.c0).dtype.itemsize
    dt_used, n_steps = plan_steps(cfg.t_end, dt, itemsize)
    n_particles = int(jio.fluid_state(state).particles.r.shape[0])
    resources.check_output_disk(n_particles, static.dim, itemsize,
                                jio.n_snapshots_planned(n_steps, cfg.snapshot_every), paths.final.parent)
    sim.dt = dt_used
    if isinstance(sim, _CoupledRun):
        sim.check_limits = not (cfg.force_dt and dt > limits["dt"] * (1 + 1e-9))
    say(_describe_dt(cfg, dt, dt_used, n_steps, limits))

    run_id = jio.new_run_id()
    jck.remove_checkpoints(paths.checkpoint)  # --overwrite: the old run's checkpoints must not survive
    writer = jio.OutputWriter.create(paths, config=cfg, static=static, params=params, state=state,
                                     dt=dt_used, n_steps=n_steps, run_id=run_id,
                                     n_snapshots=jio.n_snapshots_planned(n_steps, cfg.snapshot_every),
                                     jaxsph_version=__version__, setup=_setup_trees(sim))
    n_snap = writer.append(state, _pressure(state, params))
    jck.write_checkpoint(paths.checkpoint, state=state, params=params, static=static, config=cfg,
                         dt=dt_used, n_steps=n_steps, n_snapshots=n_snap, run_id=run_id,
                         extra=_sim_bookkeeping(sim))
    return _loop(cfg, paths, sim, writer, state, nbrs, n_steps=n_steps, dt=dt_used,
                 ckpt_step=0, quiet=quiet, say=say)


def _resume(cfg: RunConfig, paths: jio.OutputPaths, *, say, quiet: bool, force_dt: bool = False,
            devices: int = 1) -> int:
    if not (paths.checkpoint.exists() or jck.spare_path(paths.checkpoint).exists()):
        if paths.final.exists() and jio.is_complete(paths.final):
            _same_config(cfg, _stored_config(paths.final), where=str(paths.final))
            if not paths.xdmf.exists():
                jio.write_xdmf(paths.final, paths.xdmf)
            say(f"{paths.final} is already complete; nothing to resume")
            return 0
        raise InputError(f"cannot resume: no checkpoint {paths.checkpoint} (start the run again "
                         "with --overwrite)")
    ckpt = jck.read_latest(paths.checkpoint, say=lambda msg: print(f"jaxsph run: {msg}", file=sys.stderr))
    _same_config(cfg, json.loads(ckpt.config_json), where=str(paths.checkpoint))
    if paths.partial.exists() and _partial_marked_complete(paths.partial, ckpt.run_id):
        # died between marking the output complete and renaming it
        jio.finalize_partial(paths)
        jck.remove_checkpoints(paths.checkpoint)
        say(f"finished {paths.final}")
        return 0
    if not paths.partial.exists() and _run_id(paths.final) == ckpt.run_id and jio.is_complete(paths.final):
        # died after the rename, before the checkpoint was removed
        if not paths.xdmf.exists():
            jio.write_xdmf(paths.final, paths.xdmf)
        jck.remove_checkpoints(paths.checkpoint)
        say(f"{paths.final} is already complete; nothing to resume")
        return 0

    scene = _build_scene(cfg)
    static, params = scene.static, scene.params
    if jio.static_to_json(static) != ckpt.static_json:
        raise InputError(f"cannot resume: the scene built from {cfg.source} has different static "
                         f"settings than {paths.checkpoint} (the code changed since the run started?)")
    for name, leaf in jio._leaves_with_names(params):
        stored = ckpt.params_leaves.get(name)
        if stored is None or not np.array_equal(np.asarray(leaf), stored):
            raise InputError(f"cannot resume: params.{name} of the scene differs from the "
                             f"checkpoint's (the code changed since the run started?)")
    state = ckpt.restore_state(scene.state)
    say(_describe_scene(cfg, static, state))
    say(f"resuming from {paths.checkpoint} at step {ckpt.step} of {ckpt.n_steps} "
        f"(t = {float(jio.fluid_state(state).t):.6g} s, dt = {ckpt.dt:.6g} s)")
    # every refusal comes before the partial output is reopened, so that it keeps its status
    sim = _make_runner(scene, ckpt.dt, devices)
    switch_off = False
    if isinstance(sim, _CoupledRun):
        if ckpt.extra.get("colloid_setup_sha256") != sim.setup_fingerprint():
            raise InputError(f"cannot resume: the colloid bodies or external drive (field, wall, trap) of the "
                             f"scene differ from {paths.checkpoint}'s (the code changed since the run started?)")
        sim.check_limits = bool(ckpt.extra.get("check_limits", True))
        switch_off = force_dt and sim.check_limits
    elif force_dt:
        raise ConfigError(f"--force-dt: {cfg.source} is not a coupled colloid run; there are no in-run "
                          "limit checks to switch off")
    writer = jio.OutputWriter.reopen(paths, run_id=ckpt.run_id, n_snapshots=ckpt.n_snapshots)
    if switch_off:
        sim.check_limits = False
        writer.record_forced_dt(ckpt.step)
        say(f"--force-dt: the in-run contact-range and contact-damping checks are off from step "
            f"{ckpt.step} on (recorded in the output as limits_unchecked_from_step)")
    _restore_bookkeeping(sim, ckpt.extra)
    nbrs = sim.allocate(state)
    return _loop(cfg, paths, sim, writer, state, nbrs, n_steps=ckpt.n_steps, dt=ckpt.dt,
                 ckpt_step=ckpt.step, quiet=quiet, say=say)


# Simulator attributes that decide the neighbour-list layout after a rebuild; a resumed run
# needs them to rebuild the same list as the uninterrupted run did at the checkpoint.
_SIM_BOOKKEEPING = ("extra_capacity", "n_reallocations")


def _sim_bookkeeping(sim) -> dict:
    out = {k: int(getattr(sim, k)) for k in _SIM_BOOKKEEPING if hasattr(sim, k)}
    if isinstance(sim, _CoupledRun):
        out.update(colloid_setup_sha256=sim.setup_fingerprint(), check_limits=bool(sim.check_limits))
    return out


def _setup_trees(sim) -> dict:
    """What the output records beside params: the colloid bodies and the external drive."""
    if isinstance(sim, _CoupledRun):
        return {"bodies": sim.bodies, "external": sim.ext}
    return {}


def _restore_bookkeeping(sim, extra: dict) -> None:
    for k in _SIM_BOOKKEEPING:
        if k in extra and hasattr(sim, k):
            setattr(sim, k, int(extra[k]))


def _same_config(cfg: RunConfig, stored: dict, *, where: str) -> None:
    now = cfg.resolved
    for table in sorted(set(now) | set(stored)):
        a, b = now.get(table, {}), stored.get(table, {})
        for key in sorted(set(a) | set(b)):
            if a.get(key) != b.get(key):
                raise ConfigError(f"{table}.{key}: {a.get(key)!r} in {cfg.source} but {b.get(key)!r} "
                                  f"in {where}; a resumed run needs the same config")


def _stored_config(path) -> dict:
    import h5py

    with h5py.File(path, "r") as f:
        return json.loads(f.attrs["config_json"])


def _run_id(path):
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return f.attrs.get("run_id")
    except OSError:
        return None


def _partial_marked_complete(path, run_id: str) -> bool:
    import h5py

    try:
        with h5py.File(path, "r") as f:
            return bool(f.attrs.get("complete", False)) and f.attrs.get("run_id") == run_id
    except OSError:
        return False


# --------------------------------------------------------------------------- the loop


def _pressure(state, params):
    from jaxsph.sph.fluid import tait_pressure

    return tait_pressure(jio.fluid_state(state).particles.rho, params)


def _loop(cfg, paths, sim, writer, state, nbrs, *, n_steps, dt, ckpt_step, quiet, say) -> int:
    from tqdm import tqdm

    params, static = sim.params, sim.static
    snap_every, ckpt_every = cfg.snapshot_every, cfg.checkpoint_every
    step = int(jio.fluid_state(state).step)
    n_particles = int(jio.fluid_state(state).particles.r.shape[0])
    bar = tqdm(total=n_steps, initial=step, unit="step", disable=quiet, file=sys.stderr,
               dynamic_ncols=True, mininterval=0.5, smoothing=0.3)
    t0 = time.perf_counter()
    steps_done = 0
    try:
        while step < n_steps:
            k = min(snap_every, n_steps - step)
            try:
                state, nbrs, info = sim.advance(state, nbrs, k)
            except UnstableRunError as exc:
                writer.set_status(f"unstable: {exc}")
                raise UnstableRunError(
                    _one_line(f"{exc}. Kept the last good checkpoint {paths.checkpoint} (step "
                              f"{ckpt_step}) and the partial output {paths.partial}"),
                    exc.step) from None
            step = int(jio.fluid_state(state).step)
            steps_done += k
            n_snap = writer.append(state, _pressure(state, params))
            if step % ckpt_every == 0 and step < n_steps:
                # Rebuild the neighbour list from the checkpointed state, exactly as a resumed
                # run does: then a resumed run repeats this one bit for bit.
                nbrs = sim.allocate(state)
                jck.write_checkpoint(paths.checkpoint, state=state, params=params, static=static,
                                     config=cfg, dt=dt, n_steps=n_steps, n_snapshots=n_snap,
                                     run_id=writer.run_id, extra=_sim_bookkeeping(sim))
                ckpt_step = step
            elapsed = time.perf_counter() - t0
            bar.set_postfix_str(f"t={float(jio.fluid_state(state).t):.4g} s, "
                                f"{n_particles * steps_done / max(elapsed, 1e-9):.3g} particle-steps/s",
                                refresh=False)
            bar.update(k)
            _stop_if_signalled()
    except KeyboardInterrupt:
        writer.set_status("interrupted")
        raise
    except UnstableRunError:
        raise
    except Exception as exc:  # e.g. disk full: say so in the file, keep the checkpoint
        writer.set_status(_one_line(f"failed: {type(exc).__name__}: {exc}"))
        raise
    finally:
        bar.close()
    elapsed = time.perf_counter() - t0
    writer.finalize()
    jck.remove_checkpoints(paths.checkpoint)
    sidecars = [x for x in (paths.xdmf, jio.colloid_xdmf_path(paths.xdmf)) if x.exists()]
    say(f"wrote {paths.final} ({writer_snapshots(paths.final)} snapshots, t = {float(jio.fluid_state(state).t):.6g} s) "
        f"and {' and '.join(x.name for x in sidecars)}; {steps_done} steps in {elapsed:.1f} s "
        f"({n_particles * steps_done / max(elapsed, 1e-9):.3g} particle-steps/s)")
    return 0


def writer_snapshots(path) -> int:
    import h5py

    with h5py.File(path, "r") as f:
        return int(f["time"].shape[0])


def _describe_limits(limits: dict) -> str:
    try:
        from jaxsph.sph.timestep import describe, describe_colloid

        return describe_colloid(limits) if "field" in limits else describe(limits)
    except ImportError:  # pragma: no cover
        return "time-step limits [s]: " + ", ".join(f"{k} {v:.4g}" for k, v in limits.items())


def _describe_dt(cfg, dt, dt_used, n_steps, limits) -> str:
    if cfg.dt is None:
        src = "the stability limit"
    elif dt > limits["dt"] * (1 + 1e-9):
        src = f"time.dt, FORCED above the stable {limits['dt']:.4g} s"
    else:
        src = "time.dt"
    note = "" if dt_used == dt else f" (from {dt:.6g} s, so that t_end is a whole number of steps)"
    return (f"dt = {dt_used:.6g} s{note} [{src}]; {n_steps} steps to t_end = {cfg.t_end:.6g} s; "
            f"snapshot every {cfg.snapshot_every}, checkpoint every {cfg.checkpoint_every} steps")


def _one_line(text: str) -> str:
    return " ".join(str(text).split())
