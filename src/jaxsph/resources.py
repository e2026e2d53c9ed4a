"""Checks made before a run allocates or writes anything.

* ``estimate_run``: particles, neighbour-list width, memory, disk and step count of a run config,
  from the resolved config alone (arithmetic on the scene's keys, no arrays built, nothing
  compiled), so ``jaxsph run --dry-run`` answers at once; ``check_estimate`` compares it with
  the machine's available memory (``/proc/meminfo`` MemAvailable) and the free disk of the
  output folder.
* ``check_steps``: a step count ``t_end / dt`` that is finite, fits the int32 step counter and
  that the time accumulator of the run's float type can still resolve (t + dt > t up to t_end).
* ``check_sweep_memory``: the same for a ``jaxsph sweep`` batch of reduced-model runs.
* ``check_scene_range``: every float of the built scene finite in its dtype, and the derived
  scales (sound speed over smoothing length, pressure scale rho0 c0^2, kinetic pressure
  rho0 |v|^2) well inside the dtype's range.
* ``check_output_path`` and ``OutputLock``: the output folder exists and is writable, and a lock
  file ``FILE.h5.lock`` (the pid and host of the run) beside the partial output keeps a second
  ``jaxsph run`` off the same ``--out``; a lock whose process is gone (killed) is taken over.

Every failure is a ``ConfigError`` with one line that says what to change.
"""

from __future__ import annotations

import dataclasses
import math
import os
import shutil
import socket
from pathlib import Path

import numpy as np

from jaxsph.errors import ConfigError

MAX_STEPS = 2**31 - 1  # the state's step counter is an int32
# Measured peak memory of `jaxsph run` (taylor_green, 160,000 and 640,000 particles, float32, 2 cores):
# +4.65 kB per particle at a 50-slot neighbour list, i.e. ~93 bytes per list slot (the list and
# the per-pair intermediates of one force evaluation; docs/settings.md). Scaled by the float size.
BYTES_PER_SLOT_PER_ITEM = 24
HOST_BYTES_PER_PARTICLE_PER_DIM = 16 * 8  # float64 lattices and temporaries while the scene is built
SKIN = 0.18  # neighbour-list skin as a fraction of the cutoff (jaxsph.sph.neighbors.default_settings)
CAPACITY = 1.25  # list width / fullest row at allocation (NeighborSettings.capacity_multiplier)
RANGE_MARGIN = 1e6  # derived scales must stay this far below the dtype's largest finite value
GiB = 2.0**30


def fmt_bytes(b: float) -> str:
    for unit, size in (("TiB", 2.0**40), ("GiB", GiB), ("MiB", 2.0**20), ("kiB", 2.0**10)):
        if b >= size:
            return f"{b / size:.3g} {unit}"
    return f"{b:.0f} B"


def _fmt_count(n: float) -> str:
    return f"{n:,.0f}" if n < 1e9 else f"{n:.3g}"


# --------------------------------------------------------------------------- scene sizes


def _h_over_dx(kw) -> float:
    from jaxsph.scenes.fluid_cases import H_OVER_DX

    kernel = kw.get("kernel", "quintic")
    return float(kw.get("h_factor") or H_OVER_DX.get(kernel, 1.3))


def _support(kw) -> float:
    from jaxsph.sph.kernels import KERNELS

    k = KERNELS.get(kw.get("kernel", "quintic"))
    return k.support if k is not None else 3.0


def _layers(kw) -> int:
    """Wall layers: the kernel support in lattice spacings."""
    return int(math.ceil(_support(kw) * _h_over_dx(kw) - 1e-9))


def _r(x) -> int:
    return max(1, int(round(x)))


def _channel(kw):
    d = kw.get("dim", 2)
    return kw["n_periodic"] ** (d - 1) * (kw["n"] + 2 * _layers(kw)), d


def _hydrostatic(kw):
    d, n, nl = kw.get("dim", 2), kw["n"], _layers(kw)
    w = _r(kw["width_ratio"] * n) + 2 * nl
    return w ** (d - 1) * (n + nl), d


def _rotating_sphere(kw):
    """Fluid and wall fill a ball of radius outer_ratio a + the wall layers (one spacing added)."""
    d, nr, nl = kw.get("dim", 2), kw["n_radius"], _layers(kw)
    r = kw["outer_ratio"] * nr + nl + 1
    return int(math.ceil((math.pi * r**2) if d == 2 else (4.0 / 3.0 * math.pi * r**3))), d


def _slab(nx, ny, nz, kw):
    return nx * ny * (nz + 2 * _layers(kw)), 3


# name -> kw -> (upper bound of the particle count, dimension), by the lattices the builder makes
SCENE_SIZES = {
    "taylor_green": lambda kw: (kw["n"] ** 2, 2),
    "periodic_box": lambda kw: (kw["n"] ** kw.get("dim", 3), kw.get("dim", 3)),
    "poiseuille": _channel,
    "couette": _channel,
    "hydrostatic": _hydrostatic,
    "colloid_box": lambda kw: (kw["n"] ** kw.get("dim", 2), kw.get("dim", 2)),
    "rotating_sphere": _rotating_sphere,
    "shear_spin": lambda kw: (_r(kw["period_ratio"] * kw["n_radius"])
                              * (_r(kw["gap_ratio"] * kw["n_radius"]) + 2 * _layers(kw)), 2),
    "stokes_drag": lambda kw: (_r(kw["box_ratio"] * kw["n_radius"]) ** kw.get("dim", 2), kw.get("dim", 2)),
    "sedimentation": lambda kw: (_r(kw["box_ratio"] * kw["n_radius"]) ** kw.get("dim", 2), kw.get("dim", 2)),
    "single_roller": lambda kw: _slab(_r(kw["box_x"] * kw["n_radius"]),
                                      _r(kw["box_y"] * kw["n_radius"]) * (2 if kw.get("pair") else 1),
                                      _r(kw["box_z"] * kw["n_radius"]), kw),
    "wall_rolling": lambda kw: _slab(_r(kw["box_x"] * kw["n_radius"]), _r(kw["box_y"] * kw["n_radius"]),
                                     _r(kw["box_z"] * kw["n_radius"]), kw),
    "roller_ensemble": lambda kw: _slab(kw["n_lateral"], kw["n_lateral"], kw["n_height"], kw),
}
# the keys that set a scene's size, for the advice in the error message
SIZE_KEYS = {
    "taylor_green": "scene.n", "periodic_box": "scene.n", "colloid_box": "scene.n",
    "poiseuille": "scene.n or scene.n_periodic", "couette": "scene.n or scene.n_periodic",
    "hydrostatic": "scene.n or scene.width_ratio", "rotating_sphere": "scene.n_radius or scene.outer_ratio",
    "shear_spin": "scene.n_radius, scene.gap_ratio or scene.period_ratio",
    "stokes_drag": "scene.n_radius or scene.box_ratio", "sedimentation": "scene.n_radius or scene.box_ratio",
    "single_roller": "scene.n_radius or the box sizes", "wall_rolling": "scene.n_radius or the box sizes",
    "roller_ensemble": "scene.n_lateral or scene.n_height",
}
SIZE_INPUTS = ("dim", "n", "n_periodic", "width_ratio", "n_radius", "outer_ratio", "period_ratio", "gap_ratio",
               "box_ratio", "box_x", "box_y", "box_z", "n_lateral", "n_height")
SNAPSHOT_FLOATS = lambda dim: 2 * dim + 2  # noqa: E731  r, v, rho, p per particle (jaxsph.io)
CHECKPOINT_FLOATS = lambda dim: 3 * dim + 3  # noqa: E731  r, v, acc, rho, mass, kind


def neighbour_width(kw, dim: int) -> int:
    """Slots per particle of the neighbour list at allocation: the lattice sites within the list
    radius (cutoff + skin) times the capacity multiplier."""
    radius = _support(kw) * _h_over_dx(kw) * (1 + SKIN)  # in lattice spacings
    ball = math.pi * radius**2 if dim == 2 else 4.0 / 3.0 * math.pi * radius**3
    return int(math.ceil(CAPACITY * ball))


@dataclasses.dataclass(frozen=True)
class Estimate:
    """What a run needs, from its config. Counts are upper bounds (lattice sites before the
    builder carves bodies out); ``n_steps`` is None while dt is chosen at start (``dt = "auto"``)."""

    scene: str
    particles: int | None
    dim: int | None
    width: int | None  # neighbour-list slots per particle
    itemsize: int  # bytes of the run's float type
    n_steps: int | None
    n_snapshots: int | None
    memory: float | None  # bytes
    disk: float | None  # bytes (output, checkpoint, its spare and temporary copy)

    def lines(self) -> list[str]:
        dtype = "float64" if self.itemsize == 8 else "float32"
        if self.particles is None:
            size = f"scene {self.scene}: no size estimate for this scene"
        else:
            size = (f"scene {self.scene}: {self.dim}D, up to {_fmt_count(self.particles)} particles, "
                    f"{self.width} neighbour slots each, {dtype}; memory ~{fmt_bytes(self.memory)}")
        if self.n_steps is None:
            steps = "steps: set at start by the stability limit (time.dt = \"auto\"); disk not estimated"
        else:
            disk = "" if self.disk is None else f", disk ~{fmt_bytes(self.disk)}"
            steps = f"steps: {self.n_steps:,} ({self.n_snapshots:,} snapshots){disk}"
        return [size, steps]


def check_steps(t_end: float, dt: float, *, itemsize: int = 4) -> int:
    """The step count ``ceil(t_end / dt)``, or a ConfigError when it is not finite, exceeds the
    int32 step counter or is too large for the time accumulator t += dt of the float type."""
    ratio = t_end / dt if dt > 0 else math.inf
    resolvable = 2 ** (24 if itemsize == 4 else 53)  # t + dt == t once t_end / dt exceeds 2^(mantissa+1)
    limit = min(MAX_STEPS, resolvable)
    if not math.isfinite(ratio) or ratio > limit:
        why = ("the step counter is an int32" if limit == MAX_STEPS
               else "float32 time t + dt stops advancing beyond 2^24 steps; --x64 with scene.dtype = \"float64\" "
                    "allows more")
        shown = "inf" if not math.isfinite(ratio) else f"{ratio:.3g}"
        raise ConfigError(f"time: t_end / dt = {t_end:.4g} s / {dt:.4g} s = {shown} steps, more than "
                          f"{limit:,} ({why}); lower time.t_end or raise time.dt")
    return max(1, math.ceil(ratio * (1.0 - 1e-12)))


def check_config_floats(cfg) -> None:
    """ConfigError for a float of ``[scene]`` (sub-tables included) that is not finite or lies
    beyond the run's float type; checked before the scene is built, so the builder never sees a
    value whose square or product overflows Python's floats."""
    kw = cfg.resolved["scene"]
    dtype = np.float64 if kw.get("dtype") == "float64" else np.float32
    top = float(np.finfo(dtype).max)

    def walk(prefix, value):
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}", v)
        elif isinstance(value, (list, tuple)):
            for i, v in enumerate(value):
                walk(f"{prefix}[{i}]", v)
        elif isinstance(value, float) and not (math.isfinite(value) and abs(value) <= top):
            raise ConfigError(f"{prefix}: {value!r} is not a finite {np.dtype(dtype).name} value "
                              f"(|x| <= {top:.3g})")

    walk("scene", {k: v for k, v in kw.items() if k != "name"})


def estimate_run(cfg) -> Estimate:
    """Estimate of a validated ``RunConfig`` (no scene built)."""
    from jaxsph.io import n_snapshots_planned

    kw = cfg.resolved["scene"]
    itemsize = 8 if kw.get("dtype") == "float64" else 4
    sizer = SCENE_SIZES.get(cfg.scene_name)
    n = dim = width = memory = None
    # a size key <= 0 is the builder's to refuse (its message names the key): no estimate
    bad_size = any(k in SIZE_INPUTS and isinstance(v, (int, float)) and not isinstance(v, bool) and v <= 0
                   for k, v in kw.items())
    if sizer is not None and not bad_size:
        try:
            n, dim = sizer(kw)
        except (ArithmeticError, ValueError, TypeError, KeyError):  # values the builder itself refuses
            n = None
    if n is not None:
        width = neighbour_width(kw, dim)
        memory = float(n) * (width * BYTES_PER_SLOT_PER_ITEM * itemsize + HOST_BYTES_PER_PARTICLE_PER_DIM * dim)
    n_steps = n_snap = disk = None
    if cfg.dt is not None:
        n_steps = check_steps(cfg.t_end, cfg.dt, itemsize=itemsize)
        n_snap = n_snapshots_planned(n_steps, cfg.snapshot_every)
        memory = None if memory is None else memory + 16.0 * n_snap  # time and step columns
        if n is not None:
            disk = float(n) * itemsize * (n_snap * SNAPSHOT_FLOATS(dim) + 3 * CHECKPOINT_FLOATS(dim))
    return Estimate(scene=cfg.scene_name, particles=n, dim=dim, width=width, itemsize=itemsize,
                    n_steps=n_steps, n_snapshots=n_snap, memory=memory, disk=disk)


def available_memory() -> float | None:
    """MemAvailable of /proc/meminfo [bytes], or None where there is none."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except OSError:
        pass
    return None


def free_disk(folder) -> float | None:
    try:
        return float(shutil.disk_usage(folder).free)
    except OSError:
        return None


def check_estimate(est: Estimate, out_folder=None) -> None:
    """ConfigError if the estimate exceeds the available memory or the output folder's free disk."""
    mem = available_memory()
    if est.memory is not None and mem is not None and est.memory > mem:
        raise ConfigError(f"scene {est.scene}: ~{_fmt_count(est.particles)} particles need ~{fmt_bytes(est.memory)} "
                          f"of memory, {fmt_bytes(mem)} available: lower "
                          f"{SIZE_KEYS.get(est.scene, 'the scene size')}")
    free = None if out_folder is None else free_disk(out_folder)
    if est.disk is not None and free is not None and est.disk > free:
        raise ConfigError(f"output: {est.n_snapshots:,} snapshots of {_fmt_count(est.particles)} particles need "
                          f"~{fmt_bytes(est.disk)}, {fmt_bytes(free)} free in {out_folder}: raise "
                          "output.snapshot_every, lower time.t_end or write elsewhere")


def check_output_disk(n_particles: int, dim: int, itemsize: int, n_snapshots: int, folder) -> None:
    """The disk check once the scene is built and dt chosen (exact counts)."""
    need = float(n_particles) * itemsize * (n_snapshots * SNAPSHOT_FLOATS(dim) + 3 * CHECKPOINT_FLOATS(dim))
    free = free_disk(folder)
    if free is not None and need > free:
        raise ConfigError(f"output: {n_snapshots:,} snapshots of {n_particles:,} particles need ~{fmt_bytes(need)}, "
                          f"{fmt_bytes(free)} free in {folder}: raise output.snapshot_every, lower time.t_end "
                          "or write elsewhere")


# the reduced model's pair terms: ~30 floats per colloid pair and grid point (jaxsph.reduced.pairs);
# a recorded frame: position, velocity, moment, spin, ... ~12 floats per colloid
SWEEP_PAIR_FLOATS = 30
SWEEP_FRAME_FLOATS = 12


def check_sweep_memory(n: int, points: int, steps: int, itemsize: int = 4) -> float:
    """Memory [bytes] of ``points`` grid points run at once (one batch) of ``n`` colloids over
    ``steps`` steps (every step recorded: an upper bound); ConfigError beyond MemAvailable."""
    need = float(points) * (float(n) ** 2 * SWEEP_PAIR_FLOATS + float(steps) * n * SWEEP_FRAME_FLOATS) * itemsize
    mem = available_memory()
    if mem is not None and need > mem:
        raise ConfigError(f"sweep: {points} grid points of {_fmt_count(n)} colloids at once need ~{fmt_bytes(need)} "
                          f"of memory, {fmt_bytes(mem)} available: lower model.n, time.n_periods or --batch-size")
    return need


# --------------------------------------------------------------------------- float range


def check_scene_range(scene, what: str) -> None:
    """ConfigError if a float of the built scene is not finite in its dtype, or a derived scale
    (c0 / h [1/s], rho0 c0^2 [Pa], rho0 |v|^2 [Pa], |g| [m/s^2]) is within ``RANGE_MARGIN`` of the
    dtype's largest finite value."""
    from jaxsph.io import _leaves_with_names

    trees = {"params": scene.params, "state": scene.state}
    for extra in ("bodies", "ext"):
        if hasattr(scene, extra):
            trees[extra] = getattr(scene, extra)
    dtype = np.asarray(scene.params.c0).dtype
    for name, leaf in _leaves_with_names(trees):
        arr = np.asarray(leaf)
        if arr.dtype.kind == "f" and arr.size and not np.all(np.isfinite(arr)):
            raise ConfigError(f"{what}: {name} is not finite in {arr.dtype} (a value beyond "
                              f"{np.finfo(arr.dtype).max:.3g}); lower the scene's values or run in float64 "
                              "(--x64 with scene.dtype = \"float64\")")
    p = {k: float(np.max(np.abs(np.asarray(getattr(scene.params, k), np.float64))))
         for k in ("rho0", "c0", "h", "body_force")}
    sim = getattr(scene.state, "sim", scene.state)
    v = np.asarray(sim.particles.v, np.float64)
    vmax2 = float(np.max(np.sum(v * v, axis=-1))) if v.size else 0.0
    scales = {"the pressure scale rho0 c0^2": (p["rho0"] * p["c0"] ** 2, "Pa"),
              "the kinetic pressure rho0 |v|^2": (p["rho0"] * vmax2, "Pa"),
              "the inverse acoustic time c0 / h": (p["c0"] / p["h"] if p["h"] > 0 else math.inf, "1/s"),
              "the body force |g|": (p["body_force"], "m/s^2")}
    top = float(np.finfo(dtype).max) / RANGE_MARGIN
    for label, (value, unit) in scales.items():
        if not value <= top:
            raise ConfigError(f"{what}: {label} = {value:.3g} {unit} is beyond what {dtype} carries "
                              f"({np.finfo(dtype).max:.3g}, less a {RANGE_MARGIN:.0e} margin for sums over "
                              "neighbours); lower the speeds, sound speed or density, or run in float64 "
                              "(--x64 with scene.dtype = \"float64\")")


# --------------------------------------------------------------------------- output paths


def check_output_path(final: Path, flag: str = "--out") -> None:
    """ConfigError unless ``final``'s folder exists, is a folder and is writable, and ``final``
    itself is not a folder."""
    final = Path(final)
    folder = final.parent if str(final.parent) else Path(".")
    if final.is_dir():
        raise ConfigError(f"{flag} {final}: is a directory; give a file name such as {final / 'run.h5'}")
    if not folder.exists():
        raise ConfigError(f"{flag} {final}: folder {folder} does not exist (create it first)")
    if not folder.is_dir():
        raise ConfigError(f"{flag} {final}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {final}: folder {folder} is not writable")


def existing_parent(folder) -> Path:
    """``folder`` or its nearest parent that exists."""
    base = Path(folder).absolute()
    while not base.exists() and base != base.parent:
        base = base.parent
    return base


def check_output_folder(folder, flag: str = "--out") -> None:
    """ConfigError unless ``folder`` is a writable folder or can be created (its nearest existing
    parent is a writable folder)."""
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"{flag} {folder}: exists and is not a folder")
    base = existing_parent(folder)
    if not base.is_dir():
        raise ConfigError(f"{flag} {folder}: {base} is not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {folder}: folder {base} is not writable")


def lock_path(final: Path) -> Path:
    final = Path(final)
    return final.with_name(final.name + ".lock")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # someone else's process
        return True
    return True


class OutputLock:
    """``FILE.h5.lock`` holding "<pid> <host>" while a run writes ``FILE.h5``.

    Taken with an exclusive create; a lock of a live process on this host (or of any process on
    another host, which cannot be checked) refuses the run with a ConfigError; a lock whose process
    is gone (a run killed with SIGKILL) is taken over. Released (deleted) on exit.
    """

    def __init__(self, final):
        self.final = Path(final)
        self.path = lock_path(self.final)
        self.held = False

    def __enter__(self):
        me = f"{os.getpid()} {socket.gethostname()}"
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                self._refuse_or_clear()
                continue
            with os.fdopen(fd, "w") as fh:
                fh.write(me + "\n")
            self.held = True
            return self
        raise ConfigError(f"--out {self.final}: could not take the lock {self.path.name}; another run "
                          "is starting on the same output")

    def _refuse_or_clear(self):
        try:
            text = self.path.read_text(encoding="utf-8", errors="replace").split()
        except OSError:
            return  # removed meanwhile: try again
        pid = int(text[0]) if text and text[0].isdigit() else None
        host = text[1] if len(text) > 1 else ""
        if pid is not None and (host != socket.gethostname() or _alive(pid)) and pid != os.getpid():
            where = "" if host == socket.gethostname() else f" on host {host}"
            raise ConfigError(f"--out {self.final}: another jaxsph run (pid {pid}{where}) is writing it "
                              f"({self.path.name}); wait for it to end or choose another --out (if no run is going, delete "
                              f"{self.path})")
        self.path.unlink(missing_ok=True)  # stale: its process is gone

    def __exit__(self, *exc):
        if self.held:
            self.path.unlink(missing_ok=True)
            self.held = False
        return False
