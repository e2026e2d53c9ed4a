"""Model runs shared by the figures of one ``jaxsph reproduce`` invocation.

``Runs`` runs each case once and caches it: the reduced rollers of a phase (``rollers``), the
reduced spinners (``spinners``), the full-model lone roller (``single_roller``) and the wall
Stokes flow of the reduced vortex (``vortex_flow``). A reduced run is a ``ReducedRun`` (the
numpy trajectory and the case), a full-model run a ``RollerRun`` (the roller's track, the
analysis of ``validation.rollers.analyse_roller`` and the scene setting).
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import sys
import time
from typing import Optional

import jax
import jax.numpy as jnp
import numpy as np

from jaxsph import reduced
from jaxsph import sweep, units
from jaxsph.errors import UnstableRunError
from jaxsph.reproduce.flow import vortex_flow
from jaxsph.reproduce.settings import FULL_ROLLER_SETTING, ROLLER_FRICTION, ROLLER_PHASES, SPINNER_PHASES, Scale
from jaxsph.scenes import roller_cases
from jaxsph.sph import state as S
from jaxsph.validation import progress_named
from jaxsph.validation import rollers as VR


class _Record:
    """Mapping-style read access (``run["f"]``) beside the attributes, for scripts."""

    def __getitem__(self, key):
        return getattr(self, key)


@dataclasses.dataclass(frozen=True)
class ReducedRun(_Record):
    """A reduced-model run (``Runs.rollers``, ``Runs.spinners``).

    traj: ``reduced.Trajectory`` as numpy arrays, frames every ``steps_per_period /
    frames_per_period`` steps (r (T, N, 2) [m], v (T, N, 2) [m/s], u (T, N, 3), omega, spin
    [rad/s], t (T,) [s]); f [Hz], h0 [Oe], radius [m]; periods: whole periods analysed
    (fewer than ``periods_asked`` when the run went non-finite in period ``unstable_at``);
    alpha_s: the rollers' slipping factor (None for spinners); params_note: the stated
    setting for the report; wall [s] includes compilation.
    """

    kind: str
    phase: str
    f: float
    h0: float
    traj: object
    radius: float
    n: int
    params_note: str
    alpha_s: Optional[float]
    n_sub: int
    steps_per_period: int
    wall: float
    frames_per_period: int
    periods: int
    unstable_at: Optional[int]
    seed: int
    periods_asked: int


@dataclasses.dataclass(frozen=True)
class RollerRun(_Record):
    """A full-model lone-roller run (``Runs.single_roller``), units a = rho0 = nu = 1.

    t (K,), R (K, 3) (unwrapped across the periodic cell), omega (K, 3): roller 0 at every
    step; R0, z_wall, period, drive (``roller_cases.drive_parameters``); res: the analysis of
    ``validation.rollers.analyse_roller`` (slip, turns per period, heights, ...); fluid_r,
    fluid_v (M, 3): the fluid particles at the end, R_end_in_box the roller's centre there;
    the scene setting (the WallModel's wall_friction ... background_pressure, pair, box) as run; dx = 1 / n_radius; wall [s].
    """

    t: np.ndarray
    R: np.ndarray
    omega: np.ndarray
    R0: np.ndarray
    z_wall: float
    period: float
    drive: dict
    res: dict
    dt: float
    n_steps: int
    wall: float
    n_particles: int
    dx: float
    n_radius: int
    heading: float
    fluid_r: np.ndarray
    fluid_v: np.ndarray
    R_end_in_box: np.ndarray
    wall_friction: float
    friction_load_max: float
    pressure_closure: bool
    conserve_volume: bool
    background_pressure: float
    pair: bool
    box: tuple
    unstable_at: Optional[int] = None
    kind: str = "single_roller"


class Runs:
    """The runs of one invocation, each made once: ``ReducedRun``s and ``RollerRun``s."""

    def __init__(self, scale: Scale, seed: int = 0, roller_params=None, params_source="", progress=False):
        """roller_params: an optional ``sweep.SweepConfig`` whose [params] (effective inertia,
        drag factors, heading alignment, kappa, ...) replace the Table II defaults of the roller runs.
        progress: say on stderr when each run starts and ends (a reduced run is one compiled scan)
        and show a step bar for the full-model roller."""
        self.scale, self.seed, self._cache, self.progress = scale, seed, {}, progress
        self.roller_params, self.params_source = roller_params, params_source
        # (f, H0) of each roller phase: ROLLER_PHASES, or the [phases] of the --params config
        phases = getattr(roller_params, "phases", None)
        self.roller_phases = ({n: (f, h) for n, f, h in phases} if phases else dict(ROLLER_PHASES))

    def rollers(self, phase: str) -> ReducedRun:
        if ("rollers", phase) not in self._cache:
            self._cache[("rollers", phase)] = self._run("rollers", phase)
        return self._cache[("rollers", phase)]

    def spinners(self, phase: str, setting=()) -> ReducedRun:
        """setting: (name, value) pairs replacing the defaults (e.g. ``FIG2_SPINNER_SETTING``):
        ``moment_emu``, ``initial_moments`` (spinners_scene keywords) and ``alpha_r_factor``
        (multiplies the bulk rotational drag)."""
        key = ("spinners", phase, tuple(setting))
        if key not in self._cache:
            self._cache[key] = self._run("spinners", phase, dict(setting))
        return self._cache[key]

    def single_roller(self, setting=()) -> RollerRun:
        """setting: (name, value) pairs of ``scenes.roller_cases.single_roller`` keywords replacing
        its defaults (e.g. ``FULL_ROLLER_SETTING``, with another ``omega_tau`` and ``lam`` for fig8b)."""
        key = ("single_roller", tuple(sorted(dict(setting).items())))
        if key not in self._cache:
            self._cache[key] = self._run_single_roller(dict(setting))
        return self._cache[key]

    def vortex_flow(self) -> dict:
        """The wall Stokes flow of the reduced vortex run (``flow.vortex_flow``), computed once."""
        if ("vortex_flow",) not in self._cache:
            self._cache[("vortex_flow",)] = vortex_flow(self.rollers("vortex"))
        return self._cache[("vortex_flow",)]

    def full_roller_setting(self):
        """``FULL_ROLLER_SETTING`` (a ``scenes.presets.FullRollerSetting``) with the contact friction
        set for this scale's roller resolution (``ROLLER_FRICTION``)."""
        return FULL_ROLLER_SETTING.with_wall(wall_friction=ROLLER_FRICTION[self.scale.roller_n_radius])

    def say(self, msg):
        if self.progress:
            print(f"reproduce: {msg}", file=sys.stderr, flush=True)

    def _run_single_roller(self, setting):
        """Full model: one roller on the bottom wall (the scene, step and analysis of ``validation.rollers``)."""
        kw = {"n_radius": self.scale.roller_n_radius, **setting}
        a = {k: p.default for k, p in inspect.signature(roller_cases.single_roller).parameters.items()}
        a.update(kw)
        scene = roller_cases.single_roller(**kw)
        drv = roller_cases.drive_parameters(density_ratio=a["density_ratio"], lam=a["lam"], omega_tau=a["omega_tau"],
                                            b0=a["b0"], nu=a["nu"])
        dt, _ = VR.roller_dt(scene, drv)
        period = 1.0 / drv["freq"]
        n_steps = int(math.ceil(self.scale.roller_periods * period / dt))
        label = f"full-model roller, w tau = {a['omega_tau']:g}, Lambda = {a['lam']:g}"
        self.say(f"{label}: {int(scene.static.n)} particles, {n_steps} steps")
        t0 = time.perf_counter()
        with progress_named(label if self.progress else None):
            cs, (t, R_all, om, _) = VR.run_roller(scene, n_steps, dt, index=None)
        wall = time.perf_counter() - t0
        self.say(f"{label}: done in {wall:.0f} s")
        om = om[:, 0]
        R = VR.unwrap_track(R_all[:, 0], scene.static.box)  # a fast roller crosses the periodic cell
        R0 = np.asarray(scene.state.colloids.R[0], np.float64)
        z_wall = float(scene.ext.wall.z)
        res = VR.analyse_roller(t, R, om, R0, period=period, radius=1.0, z_wall=z_wall, s_rest=float(R0[2]) - z_wall,
                                heading_deg=a["heading"], skip_periods=self.scale.roller_skip_periods)
        if R_all.shape[1] > 1:
            res["pair_closest_approach_over_a_per_period"] = VR.pair_closest_approach(
                t, R_all[:, 0], R_all[:, 1], period=period, radius=1.0, box=scene.static.box)
        parts = cs.sim.particles
        fluid = np.asarray(parts.kind) == S.FLUID
        wm = a["wall"]  # the scene's scenes.wall_model.WallModel
        return RollerRun(t=t, R=R, omega=om, R0=R0, z_wall=z_wall, period=period, drive=dict(drv),
                         res=res, dt=dt, n_steps=n_steps, wall=wall, n_particles=int(scene.static.n),
                         dx=1.0 / a["n_radius"], n_radius=a["n_radius"], heading=a["heading"],
                         fluid_r=np.asarray(parts.r)[fluid], fluid_v=np.asarray(parts.v)[fluid],
                         R_end_in_box=np.asarray(cs.colloids.R[0], np.float64), wall_friction=wm.wall_friction,
                         friction_load_max=wm.friction_load_max, pressure_closure=bool(wm.pressure_closure),
                         conserve_volume=bool(wm.conserve_volume), background_pressure=float(wm.background_pressure),
                         pair=bool(a["pair"]), box=(a["box_x"], a["box_y"] * (2 if a["pair"] else 1), a["box_z"]))

    def _roller_model(self, f, h0):
        """(state0, params, static) of a roller phase from the --params sweep config."""
        sc = self.scale
        phases = list(self.roller_phases.values())
        cfg = dataclasses.replace(self.roller_params, n=sc.rollers_n, seed=self.seed, n_periods=sc.rollers_periods,
                                  steps_per_period=sc.steps_per_period, f=tuple(p[0] for p in phases),
                                  H0=tuple(p[1] for p in phases))
        s0, p, st = sweep.build_model(cfg)
        p = p._replace(f=_as_dtype_of(p.f, f), b0=_as_dtype_of(p.b0, units.oe_to_tesla(h0)))
        return s0, p, dataclasses.replace(st, record_every=sc.steps_per_period)

    def _run(self, kind, phase, setting=None):
        sc = self.scale
        table = self.roller_phases if kind == "rollers" else SPINNER_PHASES
        f, h0 = table[phase]
        if kind == "rollers" and self.roller_params is not None:
            build = lambda ff, hh: self._roller_model(ff, hh)
        elif kind == "rollers":
            build = lambda ff, hh: reduced.rollers_scene(sc.rollers_n, f=ff, h0_oe=hh, n_periods=sc.rollers_periods,
                                                          steps_per_period=sc.steps_per_period, seed=self.seed)
        else:
            every = sc.spinner_steps_per_period // sc.spinner_frames_per_period
            scene_kw = dict(setting or {})
            drag = scene_kw.pop("alpha_r_factor", 1.0)

            def build(ff, hh):
                s0, p, st = reduced.spinners_scene(sc.spinners_n, f=ff, h0_oe=hh, n_periods=sc.spinners_periods,
                                                   steps_per_period=sc.spinner_steps_per_period, record_every=every,
                                                   seed=self.seed, **scene_kw)
                return s0, p._replace(alpha_r=p.alpha_r * drag), st
        s0, p, st = build(f, h0)
        # one n_sub for every phase of this kind (one compilation; resolves the fastest one)
        st = reduced.resolve_n_sub(p, st, [(ff, units.oe_to_tesla(hh)) for ff, hh in table.values()])
        label = f"reduced {kind} '{phase}' ({f:g} Hz, {h0:g} Oe)"
        self.say(f"{label}: {st.n} colloids, {st.n_steps // st.steps_per_period} periods in one compiled scan ...")
        t0 = time.perf_counter()
        _, traj = reduced.simulate_jit(s0, p, st)
        traj = jax.tree_util.tree_map(np.asarray, traj)
        wall = time.perf_counter() - t0
        self.say(f"{label}: done in {wall:.0f} s (compilation included)")
        fpp = st.steps_per_period // st.every
        periods, unstable_at = st.n_steps // st.steps_per_period, None
        finite = np.all(np.isfinite(traj.r), axis=(1, 2)) & np.all(np.isfinite(traj.omega.reshape(traj.t.size, -1)), axis=1)
        if not finite.all():
            # keep the whole periods before the first non-finite frame and say so in the report
            unstable_at = int(np.argmax(~finite)) // fpp
            if unstable_at < 2:
                raise UnstableRunError(f"{kind} {phase} ({f:g} Hz, {h0:g} Oe): the reduced run produced NaN/Inf "
                                       f"in period {unstable_at}", step=unstable_at * st.steps_per_period)
            traj = jax.tree_util.tree_map(lambda x: x[: unstable_at * fpp], traj)
            periods = unstable_at
        params_note = ""
        if kind == "spinners" and setting:
            start = ("along +x (as after a DC pre-alignment / the field switched on)"
                     if setting.get("initial_moments") == "aligned" else "at random angles")
            params_note = (f"stated setting, not Table I: moment {units.Am2_to_emu(float(p.moment)):.2g} emu, alpha_r "
                           f"x {setting.get('alpha_r_factor', 1.0):g} of the bulk 8 pi mu a^3, moments started {start} "
                           f"(reduced.spinners_scene)")
        if kind == "rollers" and self.roller_params is not None:
            c = self.roller_params
            params_note = (f"[params] of {self.params_source}: inertia x {c.inertia_factor:g}, alpha_r x "
                           f"{c.alpha_r_factor:g}, kappa {float(p.kappa):.3g} N/m, alpha_s "
                           f"{float(p.alpha_s):g}, noise {c.noise:g} rad^2/s"
                           f"{' (heading: about the wall normal only)' if c.noise_mode == 'heading' else ''}"
                           f"{f', heading alignment {c.align:g} / self-alignment {c.selfalign:g}' if c.align or c.selfalign else ''}"
                           " (effective values, not Table II)")
        return ReducedRun(kind=kind, phase=phase, f=f, h0=h0, traj=traj, radius=float(p.radius), n=st.n, params_note=params_note,
                          alpha_s=float(p.alpha_s) if kind == "rollers" else None,
                          n_sub=st.n_sub, steps_per_period=st.steps_per_period, wall=wall,
                          frames_per_period=fpp, periods=periods, unstable_at=unstable_at, seed=self.seed,
                          periods_asked=st.n_steps // st.steps_per_period)


def _as_dtype_of(ref, value):
    """``value`` as a jax array of ``ref``'s dtype."""
    return jnp.asarray(value, ref.dtype)


def describe(run) -> str:
    """One report note on a reduced run: the case, its sizes, wall time, setting and stability."""
    text = (f"{run.kind}, {run.phase} case: f = {run.f:g} Hz, H0 = {run.h0:g} Oe, N = {run.n}, "
            f"{run.periods} periods ({run.periods / run.f:.2f} s), {run.steps_per_period} steps/period "
            f"x {run.n_sub} rotational sub-steps, seed {run.seed}; wall {run.wall:.1f} s (incl. compilation)")
    if run.params_note:
        text += "; " + run.params_note
    if run.unstable_at is not None:
        text += (f". **UNSTABLE**: NaN/Inf in period {run.unstable_at} of {run.periods_asked} (particles "
                 f"overlapping in the reduced model's contact step); only the periods before it are analysed")
    return text



def describe_roller(run) -> str:
    """One report note on a full-model lone-roller run: resolution, drive, setting, cell and steps."""
    d = run.drive
    return (f"full model, single roller: nondimensional (a = rho0 = nu = 1), {run.n_radius} SPH spacings per "
            f"radius, {run.n_particles} particles, drive Lambda = m B0/(I w^2) = {d['lam']:g}, w tau = "
            f"{d['omega_tau']:g} (f = {d['freq']:.3f}, chosen so that a lone roller rolls; the paper's 60 um "
            f"roller in water at 40 Hz has Lambda = 136, w tau = 0.54), "
            + (f"contact friction zeta = {run.wall_friction:g} (a stated setting"
               + (f", load factor at most {run.friction_load_max:g}" if run.friction_load_max else "")
               + "), " if run.wall_friction else
               "no contact friction, ")
            + ("pressure closure on (rigid docstring), " if run.pressure_closure else "")
            + ("fluid volume held (conserve_volume), " if run.conserve_volume else "")
            + (f"background pressure {run.background_pressure:g} rho0 c0^2, " if run.background_pressure else "")
            + ("a pair turned 180 deg about z (no belt flow in the periodic cell), " if run.pair else "one roller per periodic cell, ")
            + f"heading {run.heading:g} deg, "
            + "cell {:g} x {:g} x {:g} a (lid {:g} a above the wall), ".format(*run.box, run.box[2])
            + f"{run.n_steps} steps of dt = {run.dt:.3g} ({run.t[-1] / run.period:.1f} periods); "
            f"wall {run.wall:.1f} s")

