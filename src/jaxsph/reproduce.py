"""``jaxsph reproduce FIGURE``: run a figure's case of the paper and report ours beside theirs.

    jaxsph reproduce fig7 [--scale small|paper] [--out DIR]
    jaxsph reproduce rollers            # a group: fig4 ... fig11 (spinners: fig2 fig3)
    jaxsph reproduce all

Writes ``DIR/report.md`` (one section per figure: what was run, a table with the paper's
value, ours, the model that produced ours and whether the stated criterion is met, and
PNG plots next to it), ``DIR/results.json`` (the same numbers) and the PNGs. Default DIR:
``reproduce_out/<FIGURE>``.

Which figure is what (Wang et al., Phys. Rev. Fluids 4, 013701, 2019) and which model runs it:

======  =========================================================  ==========================
figure  content                                                    model here
======  =========================================================  ==========================
fig2    2D spinners (50 Hz, 25 Oe) and wires (150 Hz, 25 Oe)       reduced (no fluid)
fig3    spinner imbalance I(t) and its histogram (50 Hz, 25 Oe)    reduced
fig4    single 3D roller: trajectory and flow around it            full (nondimensional drive)
fig5    flocking rollers coloured by direction (35 Hz, 50 Oe)      reduced
fig6    vortex fluid-velocity field (40 Hz, 50 Oe)                 reduced + wall Stokes flow
fig7    C(r) and phi_R(t) for gas / flocking / vortex              reduced
fig8    (a) vortex V(r) profile; (b) slipping factor               (a) reduced; (b) full
fig9    (a) colloid lift against time; (b, c) 3D vortex flow       (a) full; (b, c) as fig6
fig10   vortex-eye track and its spectrum (peak 0.22 Hz)           reduced
fig11   stroboscopic cos(theta) for gas / flocking / vortex        reduced
======  =========================================================  ==========================

The reduced (drag-equivalent) model is :mod:`jaxsph.reduced` with Table I/II particles in
water (bulk Stokes drags, alpha_s = 0.3 as an *input*); with these values it is known not
to show the gas -> flock -> vortex order (reduced.py 'Known limits'), and the report says
so where the numbers disagree: no result is tuned to match. The reduced model has no fluid: fig6, fig8a's
fluid profile and fig9b/c draw the fluid field its vortex's rollers would drive as point forces and
torques above the no-slip wall (:mod:`jaxsph.colloids.wall_flow`, a Stokes far-field picture, ``MODEL_WALL_FLOW``),
not the full model's field. Phase settings: flocking
35 Hz / 50 Oe and vortex 40 Hz / 50 Oe are the paper's; the paper gives no setting for the
gas (only that it turns into flocking as f increases), we use 20 Hz / 50 Oe
(``ROLLER_PHASES``). fig2 runs both its phases at one stated setting outside Table I
(``FIG2_SPINNER_SETTING``: 0.4e-6 emu, half the bulk rotational drag, moments started along +x;
``reduced.spinners_scene``), chosen by a scan so that the reduced model shows both phases (a
calibration, not a prediction); fig3 keeps Table I. The full model (fig4, fig8b, fig9a) is the lone roller of
``scenes.roller_cases.single_roller`` run with ``validation_rollers``' step and analysis: a
nondimensional drive (Lambda = m B0/(I w^2) = 2) chosen so that a lone roller
rolls, not the paper's 60 um sphere at 40 Hz (Lambda = 136, w tau = 0.54, where the moment
only rocks), at the stated ``FULL_ROLLER_SETTING``: a contact friction with the substrate
(``contact`` docstring, 3.) whose zeta sets the slip and whose load factor is capped at the rest
load, the pressure closure of ``rigid`` (the pressure's share over the gap, where no SPH fluid fits,
is not read as a push into the wall), the fluid's volume held fixed (``fluid.conserve_volume``) with a
stated background pressure of 0.65 % rho0 c0^2 in place of the drifting mean pressure, a pair turned 180 deg about z (no belt flow in the periodic cell) rolling along x (lanes
5 a apart), the lid 5 a above the wall, and w tau = 4; fig8b repeats it at w tau = 3, 4, 6, 9
(``FIG8_DRIVES``: Lambda = 4 at w tau = 3, where 2 loses the field) for the slip against frequency and also reports the smooth sphere (the scene default, w tau = 3). A figure that needs what
does not exist yet (listed in ``UNAVAILABLE``; none at present) exits with status 2 and a
one-line "not available yet: needs ..." message; within a group it is listed in the report
as not available.

``--roller-resolution N`` (2, 3 or 4) runs the full-model roller at N SPH spacings per radius
instead of the scale's, with the contact friction fitted at that resolution (``ROLLER_FRICTION``:
0.94 at 3, 1.24 at 4).

``--params SWEEP.toml`` replaces the reduced rollers' Table II values by the [params] of a
``jaxsph sweep`` config (effective inertia and drag factors, the wall-rotlet coupling
``hydro``, the heading alignment, kappa, ...); the report names them. If the config has a
``[phases]`` table, the roller phases run at its (f, H0) instead of ``ROLLER_PHASES``:
``--params calibrate/sweep_rollers_heading.toml`` (gas 30 Hz, flock 40 Hz, vortex 60 Hz, all
50 Oe) is the stated setting at which the reduced rollers show the three phases (measured with
220 rollers, seed 0: mean |phi_R| 0.065 / 0.140 / 0.951 over 800 periods, 0.064 / 0.114 / 0.949
over 2000 (session 24; 0.060 / 0.116 / 0.949 in session 21 with the same code: the runs are chaotic); the gas was at 10 Hz until fig11 showed that its rollers all flip in step with the
field, where the paper's gas is uncorrelated: at 30 Hz none is phase-locked, at 10 Hz every
one; |phi_R| was 0.077 there).

Scales (``SCALES``): ``small`` (48 rollers over 800 periods, 48 spinners over 100 periods at 320
steps per period,
~1-2 min on 2 cores for the reduced figures; the full-model roller at 2 spacings per radius
over 3 periods, ~1-3 min a run, five runs for fig8) and ``paper`` (220 rollers over 2000 periods, 540 spinners over
2000 periods, the paper's counts; the full-model roller at 3 spacings per radius over 10
periods, the first 5 left out of its means as the spin-up; many hours on 2 cores: the reduced pair sums are O(N^2) per rotational sub-step). Each roller phase
is simulated once per invocation and shared by the figures that use it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time

import numpy as np

from jaxsph.errors import ConfigError, UnstableRunError

# paper settings (f [Hz], H0 [Oe]); see the module docstring for the gas setting
ROLLER_PHASES = {"gas": (20.0, 50.0), "flock": (35.0, 50.0), "vortex": (40.0, 50.0)}
SPINNER_PHASES = {"spinners": (50.0, 25.0), "wires": (150.0, 25.0)}
# fig2's particles (both phases): the setting of reduced.spinners_scene's docstring where the
# reduced model shows spinners at 50 Hz and wires at 150 Hz; not Table I (its moment is 5x below
# Table I's low end). fig3 keeps the Table I defaults.
FIG2_SPINNER_SETTING = (("moment_emu", 0.4e-6), ("alpha_r_factor", 0.5), ("initial_moments", "aligned"))
# the full-model lone roller of fig4, fig8b and fig9a: a stated contact friction with the substrate
# (contact docstring, 3.), whose zeta sets the slip (a calibration, not a prediction: a smooth sphere
# gives 0.05-0.09), run as a pair turned 180 deg about z so that the periodic cell has no belt flow,
# with the lid 5 a above the wall (at 3 a the lid's share of a downward SPH force sank the roller and
# raised the slip with frequency: validation_rollers docstring), at w tau = 4 (the friction's extra
# rotational drag makes the default w tau = 3 lose the field at Lambda = 2: 0.75 turns per period).
# fig8b repeats it at each (w tau, Lambda) of FIG8_DRIVES for alpha_s against frequency over a 3x
# span, as the paper's 20-60 Hz: Lambda = 2 except at w tau = 3, where Lambda = 4 keeps the field
# (Lambda w tau = 12, as at w tau = 6; Lambda = 3 instead of 2 at w tau = 4 moved the slip by -4 %).
# The friction's load factor is capped at 1 (contact docstring, 3.: friction_load_max): the model's
# SPH pushes the fast roller down (1.4 W at w tau = 6 and 3.5 W at 9 in period 10, growing), and a
# friction that follows that load raised the settled slip to 0.45 / 0.60 at w tau = 6 / 9; capped, the
# 10-period slips are 0.29-0.30 / 0.27-0.28 (benchmarks/results_roller_slip_resolution_cpu.json).
# heading 0: the pair's lanes are 5 a apart (at the scene default 30 deg its periodic lanes pass 1.33 a
# apart and the rollers meet from the third period on).
# pressure_closure (rigid docstring, "Pressure closure"; session 21): that downward push was an SPH
# artefact, the pressure's share over the gap where no fluid particle fits, grown with the fluid's
# mean pressure (which drifts up over the run); with the closure the roller's buoyancy no longer
# depends on the depth and the fast roller lifts (1.11-1.14 a at w tau = 9) instead of sinking, as
# in the paper. The cap is kept (it binds only below the rest height); zeta was not refitted.
# conserve_volume and background_pressure (session 23; fluid.conserve_volume, validation_rollers
# docstring): that mean-pressure drift was the continuity equation's volume error (25 -> 34 over 10
# periods at w tau = 4, 85 -> 189 at 9), and it acted on the fluid's particle arrangement as a
# background pressure. The volume is now held fixed and the background pressure is stated instead:
# 0.0065 rho0 c0^2 (0.65 %, inside the 0.4-0.8 % the drift went through). Periods 6-9 of 10 at 3 dx:
# 0.307 / 0.299 / 0.280 / 0.214 over FIG8_DRIVES (with the drift: 0.289 / 0.297 / 0.290 / 0.220);
# at w tau = 9 still rising after 10 periods, 0.289 over periods 11-14 (settled, +0.2 %). With the
# volume held and no background pressure the roller lifts to 1.25 a at w tau = 9 and loses its grip
# (0.113). zeta was not refitted.
# zeta = 0.94 was fixed before any lone-roller run with friction, for a target slip of 0.275: it
# solves (f_tr + zeta) / (f_tt + zeta) = 0.275 with the SPH model's own resistances, f_tt = 3.47
# (from wall_rolling at zeta = 0.70: U / (Omega a) = 0.212, with f_tr / f_tt = 0.0534) and f_tr =
# 0.078 f_tt (the smooth lone roller's slip); the exact-resistance guess
# (contact.friction_for_slip) would be 0.70.
FULL_ROLLER_SETTING = (("wall_friction", 0.94), ("friction_load_max", 1.0), ("pair", True), ("box_z", 5.0),
                       ("heading", 0.0), ("omega_tau", 4.0), ("lam", 2.0), ("pressure_closure", True),
                       ("conserve_volume", True), ("background_pressure", 0.0065))
FIG8_DRIVES = ((3.0, 4.0), (4.0, 2.0), (6.0, 2.0), (9.0, 2.0))  # (w tau, Lambda)
# zeta of the contact friction at each resolution of the full-model roller (SPH spacings per radius,
# ``--roller-resolution``), each fixed for a slip of 0.275 at that resolution with the lid at 5 a:
# 0.94 at 3 dx (above; capped, heading 0, periods 6-9 of 10: 0.309 / 0.304 / 0.293 / 0.274 over
# FIG8_DRIVES), 1.24 at 4 dx (session 17, uncapped, heading 30, 5-period means: interpolated linearly
# between the w tau = 6 runs 0.220 at 0.94 and 0.309 at 1.43; 0.220 / 0.281 / 0.288 / 0.275 over
# FIG8_DRIVES, benchmarks/results_roller_slip_resolution_cpu.json; not rerun with the cap). 2 dx (the
# small scale's smoke run) keeps the 3 dx value: it was not refitted.
ROLLER_FRICTION = {2: 0.94, 3: 0.94, 4: 1.24}
MODEL_REDUCED = "reduced (drag-equivalent, jaxsph.reduced)"


@dataclasses.dataclass(frozen=True)
class Scale:
    rollers_n: int
    rollers_periods: int
    spinners_n: int
    spinners_periods: int
    steps_per_period: int = 40  # rollers
    spinner_frames_per_period: int = 8  # frames per period (period means of the spin)
    spinner_steps_per_period: int = 320  # spinners: resolves their (underdamped) contacts, see reduced.spinners_scene
    roller_n_radius: int = 2  # full-model single roller: SPH spacings per colloid radius
    roller_periods: float = 3.0  # field periods of the full-model single roller
    roller_skip_periods: int = 1  # ... of which the first ones are the spin-up, left out of the means


SCALES = {
    "small": Scale(rollers_n=48, rollers_periods=800, spinners_n=48, spinners_periods=100),
    "paper": Scale(rollers_n=220, rollers_periods=2000, spinners_n=540, spinners_periods=2000,
                   roller_n_radius=3, roller_periods=10.0, roller_skip_periods=5),
}

# figures that need what is not built yet: what is missing
# (none since session 24: fig6 and fig9b/c draw the reduced vortex's wall Stokes flow, MODEL_WALL_FLOW; the
# full-model 220-colloid vortex is still not run, and the reports say so)
UNAVAILABLE = {}
AVAILABLE = ("fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10", "fig11")
MODEL_FULL = "full SPH model (scenes.roller_cases.single_roller, nondimensional drive)"
GROUPS = {
    "spinners": ("fig2", "fig3"),
    "rollers": ("fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10", "fig11"),
    "all": ("fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10", "fig11"),
}
FIGURES = tuple(sorted(set(AVAILABLE) | set(UNAVAILABLE), key=lambda s: int(s[3:])))


@dataclasses.dataclass
class Row:
    """One line of a figure's table: quantity, paper's value, ours, model, criterion verdict."""

    quantity: str
    paper: str
    ours: str
    model: str
    verdict: str = ""


@dataclasses.dataclass
class FigureResult:
    name: str
    title: str
    rows: list
    images: list
    notes: list = dataclasses.field(default_factory=list)
    numbers: dict = dataclasses.field(default_factory=dict)


def resolve(figure: str) -> tuple:
    """Figure or group name, or a comma-separated list of them ("fig7,fig10,fig11") -> tuple of
    figure names in the order given, each once (ConfigError if one is unknown)."""
    out = []
    for part in figure.split(","):
        name = part.strip().lower()
        if name in GROUPS:
            out.extend(GROUPS[name])
        elif name in FIGURES:
            out.append(name)
        else:
            raise ConfigError(f"figure: {part.strip()!r} unknown; allowed: {', '.join(FIGURES)}, a group "
                              f"({', '.join(GROUPS)}) or a comma-separated list of them")
    return tuple(dict.fromkeys(out))


# ============================================================================ runs
class Runs:
    """Reduced-model runs shared by the figures of one invocation (numpy trajectories)."""

    def __init__(self, scale: Scale, seed: int = 0, roller_params=None, params_source="", progress=False):
        """roller_params: an optional ``sweep.SweepConfig`` whose [params] (effective inertia,
        drag factors, hydro, kappa, ...) replace the Table II defaults of the roller runs.
        progress: say on stderr when each run starts and ends (a reduced run is one compiled scan)
        and show a step bar for the full-model roller."""
        self.scale, self.seed, self._cache, self.progress = scale, seed, {}, progress
        self.roller_params, self.params_source = roller_params, params_source
        # (f, H0) of each roller phase: ROLLER_PHASES, or the [phases] of the --params config
        phases = getattr(roller_params, "phases", None)
        self.roller_phases = ({n: (f, h) for n, f, h in phases} if phases else dict(ROLLER_PHASES))

    def rollers(self, phase: str) -> dict:
        if ("rollers", phase) not in self._cache:
            self._cache[("rollers", phase)] = self._run("rollers", phase)
        return self._cache[("rollers", phase)]

    def spinners(self, phase: str, setting=()) -> dict:
        """setting: (name, value) pairs replacing the defaults (e.g. ``FIG2_SPINNER_SETTING``):
        ``moment_emu``, ``initial_moments`` (spinners_scene keywords) and ``alpha_r_factor``
        (multiplies the bulk rotational drag)."""
        key = ("spinners", phase, tuple(setting))
        if key not in self._cache:
            self._cache[key] = self._run("spinners", phase, dict(setting))
        return self._cache[key]

    def single_roller(self, setting=()) -> dict:
        """setting: (name, value) pairs of ``scenes.roller_cases.single_roller`` keywords replacing
        its defaults (e.g. ``FULL_ROLLER_SETTING``, with another ``omega_tau`` and ``lam`` for fig8b)."""
        key = ("single_roller", tuple(sorted(dict(setting).items())))
        if key not in self._cache:
            self._cache[key] = self._run_single_roller(dict(setting))
        return self._cache[key]

    def vortex_flow(self) -> dict:
        """The wall Stokes flow of the reduced vortex run (``_vortex_flow``), computed once."""
        if ("vortex_flow",) not in self._cache:
            self._cache[("vortex_flow",)] = _vortex_flow(self.rollers("vortex"))
        return self._cache[("vortex_flow",)]

    def full_roller_setting(self) -> tuple:
        """``FULL_ROLLER_SETTING`` with the contact friction refitted for this scale's roller
        resolution (``ROLLER_FRICTION``)."""
        zeta = ROLLER_FRICTION[self.scale.roller_n_radius]
        return tuple((k, zeta if k == "wall_friction" else v) for k, v in FULL_ROLLER_SETTING)

    def say(self, msg):
        if self.progress:
            print(f"reproduce: {msg}", file=sys.stderr, flush=True)

    def _run_single_roller(self, setting):
        """Full model: one roller on the bottom wall (validation_rollers' scene, step and analysis)."""
        import inspect

        from jaxsph.sph import state as S
        from jaxsph.validation import rollers as VR
        from jaxsph.scenes import roller_cases
        from jaxsph.validation import progress_named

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
        return dict(kind="single_roller", t=t, R=R, omega=om, R0=R0, z_wall=z_wall, period=period, drive=dict(drv),
                    res=res, dt=dt, n_steps=n_steps, wall=wall, n_particles=int(scene.static.n),
                    dx=1.0 / a["n_radius"], n_radius=a["n_radius"], heading=a["heading"],
                    fluid_r=np.asarray(parts.r)[fluid], fluid_v=np.asarray(parts.v)[fluid],
                    R_end_in_box=np.asarray(cs.colloids.R[0], np.float64), wall_friction=a["wall_friction"],
                    friction_load_max=a["friction_load_max"], pressure_closure=bool(a["pressure_closure"]),
                    conserve_volume=bool(a["conserve_volume"]), background_pressure=float(a["background_pressure"]),
                    pair=bool(a["pair"]), box=(a["box_x"], a["box_y"] * (2 if a["pair"] else 1), a["box_z"]), unstable_at=None)

    def _roller_model(self, f, h0):
        """(state0, params, static) of a roller phase from the --params sweep config."""
        from jaxsph import sweep, units

        sc = self.scale
        phases = list(self.roller_phases.values())
        cfg = dataclasses.replace(self.roller_params, n=sc.rollers_n, seed=self.seed, n_periods=sc.rollers_periods,
                                  steps_per_period=sc.steps_per_period, f=tuple(p[0] for p in phases),
                                  H0=tuple(p[1] for p in phases))
        s0, p, st = sweep.build_model(cfg)
        p = p._replace(f=_as_dtype_of(p.f, f), b0=_as_dtype_of(p.b0, units.oe_to_tesla(h0)))
        return s0, p, dataclasses.replace(st, record_every=sc.steps_per_period)

    def _run(self, kind, phase, setting=None):
        import jax

        from jaxsph import reduced as R
        from jaxsph import units

        sc = self.scale
        table = self.roller_phases if kind == "rollers" else SPINNER_PHASES
        f, h0 = table[phase]
        if kind == "rollers" and self.roller_params is not None:
            build = lambda ff, hh: self._roller_model(ff, hh)
        elif kind == "rollers":
            build = lambda ff, hh: R.rollers_scene(sc.rollers_n, f=ff, h0_oe=hh, n_periods=sc.rollers_periods,
                                                    steps_per_period=sc.steps_per_period, seed=self.seed)
        else:
            every = sc.spinner_steps_per_period // sc.spinner_frames_per_period
            scene_kw = dict(setting or {})
            drag = scene_kw.pop("alpha_r_factor", 1.0)

            def build(ff, hh):
                s0, p, st = R.spinners_scene(sc.spinners_n, f=ff, h0_oe=hh, n_periods=sc.spinners_periods,
                                             steps_per_period=sc.spinner_steps_per_period, record_every=every,
                                             seed=self.seed, **scene_kw)
                return s0, p._replace(alpha_r=p.alpha_r * drag), st
        s0, p, st = build(f, h0)
        # one n_sub for every phase of this kind (one compilation; resolves the fastest one)
        n_sub = max(R.required_n_sub(p, st, ff, units.oe_to_tesla(hh)) for ff, hh in table.values())
        st = dataclasses.replace(st, n_sub=max(st.n_sub, n_sub))
        label = f"reduced {kind} '{phase}' ({f:g} Hz, {h0:g} Oe)"
        self.say(f"{label}: {st.n} colloids, {st.n_steps // st.steps_per_period} periods in one compiled scan ...")
        t0 = time.perf_counter()
        _, traj = R.simulate_jit(s0, p, st)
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
                           f"{c.alpha_r_factor:g}, hydro {c.hydro:g}, kappa {float(p.kappa):.3g} N/m, alpha_s "
                           f"{float(p.alpha_s):g}, noise {float(p.noise):g} rad^2/s"
                           f"{' (heading: about the wall normal only)' if c.noise_mode == 'heading' else ''}"
                           f"{f', heading alignment {c.align:g} / self-alignment {c.selfalign:g}' if c.align or c.selfalign else ''}"
                           f"{f', contact friction {c.friction:g} ({c.friction_mode})' if c.friction > 0 else ''}"
                           " (effective values, not Table II)")
        return dict(kind=kind, phase=phase, f=f, h0=h0, traj=traj, radius=float(p.radius), n=st.n, params_note=params_note,
                    alpha_s=float(p.alpha_s) if kind == "rollers" else None,
                    n_sub=st.n_sub, steps_per_period=st.steps_per_period, wall=wall,
                    frames_per_period=fpp, periods=periods, unstable_at=unstable_at, seed=self.seed,
                    periods_asked=st.n_steps // st.steps_per_period)


def _as_dtype_of(ref, value):
    import jax.numpy as jnp

    return jnp.asarray(value, ref.dtype)


def _describe(run) -> str:
    text = (f"{run['kind']}, {run['phase']} case: f = {run['f']:g} Hz, H0 = {run['h0']:g} Oe, N = {run['n']}, "
            f"{run['periods']} periods ({run['periods'] / run['f']:.2f} s), {run['steps_per_period']} steps/period "
            f"x {run['n_sub']} rotational sub-steps, seed {run['seed']}; wall {run['wall']:.1f} s (incl. compilation)")
    if run.get("params_note"):
        text += "; " + run["params_note"]
    if run["unstable_at"] is not None:
        text += (f". **UNSTABLE**: NaN/Inf in period {run['unstable_at']} of {run['periods_asked']} (particles "
                 f"overlapping in the reduced model's contact step); only the periods before it are analysed")
    return text


def _second_half(k):
    return slice(k // 2, None)


# ============================================================================ spinner figures
def _spinner_period_means(run):
    """Per-period mean spin omega_bar (P, N) [rad/s] (net rotation over the period / its
    duration, from the interval means ``traj.spin``) and period-end positions (P, N, 2)."""
    tr = run["traj"]
    m = run["frames_per_period"]
    p = tr.spin.shape[0] // m
    om = tr.spin[: p * m].reshape(p, m, -1).mean(axis=1)
    return om, tr.r[m - 1: p * m: m]


def _spin_threshold(f):
    return 0.01 * 2 * math.pi * f  # 1 % of the field's angular frequency [rad/s]


def _bond_order(r, radius, cutoff=2.5):
    """<cos 2 theta_b> over pairs closer than cutoff*a (theta_b the bond angle from the field
    axis x): 1 for chains along the field, ~0 isotropic; and bonds per particle."""
    d = r[None, :, :] - r[:, None, :]
    dist = np.linalg.norm(d, axis=-1)
    iu = np.triu_indices(r.shape[0], 1)
    near = dist[iu] < cutoff * radius
    if not near.any():
        return 0.0, 0.0
    th = np.arctan2(d[..., 1][iu][near], d[..., 0][iu][near])
    return float(np.mean(np.cos(2 * th))), float(2 * near.sum() / r.shape[0])


def fig2(runs: Runs, out_dir) -> FigureResult:
    rows, numbers, plots = [], {}, []
    for phase in SPINNER_PHASES:
        run = runs.spinners(phase, FIG2_SPINNER_SETTING)
        om, rp = _spinner_period_means(run)
        h = _second_half(om.shape[0])
        spinning = np.abs(om[h]) > _spin_threshold(run["f"])
        frac = float(spinning.mean())
        rate = float(np.mean(np.abs(om[h])) / (2 * math.pi * run["f"]))
        s_bond, bonds = _bond_order(rp[-1], run["radius"])
        numbers[phase] = dict(spinning_fraction=frac, spin_rate_over_field=rate, bond_order_x=s_bond,
                              bonds_per_particle=bonds)
        if phase == "spinners":
            rows.append(Row(f"{run['f']:g} Hz, {run['h0']:g} Oe: fraction of particles spinning "
                            f"(|period-mean spin| > 1 % of 2 pi f)", "spinners (rotating clusters) appear",
                            f"{frac:.2f} (mean |spin| = {rate:.3f} x 2 pi f)", MODEL_REDUCED,
                            _verdict(run, frac > 0.5, "criterion: > 0.5")))
        else:
            rows.append(Row(f"{run['f']:g} Hz, {run['h0']:g} Oe: bond order <cos 2 theta> along the field "
                            f"(pairs < 2.5 a), spinning fraction", "wires (chains along the field) appear",
                            f"{s_bond:.2f} ({bonds:.2f} bonds/particle), spinning {frac:.2f}", MODEL_REDUCED,
                            _verdict(run, s_bond > 0.5 and bonds > 1.0 and frac < 0.1,
                                     "criterion: order > 0.5, > 1 bond/particle, spinning < 0.1")))
        plots.append((phase, run, om, rp))
    numbers["setting"] = dict(FIG2_SPINNER_SETTING)
    img = _plot_fig2(plots, out_dir)
    return FigureResult("fig2", "2D spinners and wires", rows, [img], numbers=numbers, notes=[
        "The paper's Fig. 2 shows the fluid flow (PIV and SPH); the reduced model has no fluid, so only "
        "the particle structures and spins are compared.",
        "Both phases run at one stated setting (FIG2_SPINNER_SETTING): 0.4e-6 emu (Table I: 2e-6 at its low end), "
        "the rotational drag of a sphere half immersed in a flat clean interface (half the bulk value; translational "
        "drag and squeeze film bulk) and all moments started along +x; at the Table I defaults (fig3's run) the "
        "150 Hz particles spin and form no wires. The setting was chosen by a scan so that both phases appear "
        "(measured at 48 spinners, 100 periods, seeds 0-3, reduced.spinners_scene); the paper scale is not "
        "measured at this setting.",
        *(_describe(runs.spinners(p, FIG2_SPINNER_SETTING)) for p in SPINNER_PHASES)])


def fig3(runs: Runs, out_dir) -> FigureResult:
    from jaxsph.analysis import observables as obs

    run = runs.spinners("spinners")
    om, _ = _spinner_period_means(run)
    imb = np.asarray(obs.spinner_imbalance(om, threshold=_spin_threshold(run["f"])))
    h = _second_half(imb.size)
    any_spin = float(np.mean(np.any(np.abs(om[h]) > _spin_threshold(run["f"]), axis=1)))
    mean_i, std_i = float(np.mean(imb[h])), float(np.std(imb[h]))
    centres, dens = (np.asarray(x) for x in obs.imbalance_histogram(imb[h], n_bins=20))
    meaningful = any_spin > 0.5
    rows = [Row("mean spinner imbalance <I> over the second half", "fluctuates around 0 (2000 periods)",
                f"{mean_i:+.3f} (std {std_i:.3f}, {imb[h].size} periods)", MODEL_REDUCED,
                _verdict(run, abs(mean_i) < 0.2 and meaningful,
                         "criterion: |<I>| < 0.2 with spinners present in > 50 % of the periods"
                         + ("" if meaningful else f"; spinners present in only {100 * any_spin:.0f} %"))),
            Row("std of I", "large fluctuations (histogram spread over [-1, 1])", f"{std_i:.3f}", MODEL_REDUCED)]
    img = _plot_fig3(run, imb, centres, dens, out_dir)
    return FigureResult("fig3", "Spinner imbalance", rows, [img], notes=[_describe(run)],
                        numbers=dict(mean_I=mean_i, std_I=std_i, periods_with_spinners=any_spin,
                                     I=imb.tolist()))


# ============================================================================ roller figures
def _roller_stats(run):
    from jaxsph.analysis import observables as obs

    tr = run["traj"]
    phi = np.asarray(obs.rotational_order(tr.r, tr.v))
    h = _second_half(phi.size)
    return phi, float(np.mean(phi[h])), float(np.mean(np.abs(phi[h])))


def fig5(runs: Runs, out_dir) -> FigureResult:
    from jaxsph.analysis import observables as obs

    run = runs.rollers("flock")
    tr = run["traj"]
    phi, mean_phi, mean_abs = _roller_stats(run)
    h = _second_half(phi.size)
    polar = float(np.mean(np.asarray(obs.polar_order(tr.v[h]))))
    speed = float(np.mean(np.asarray(obs.mean_speed(tr.v[h]))))
    rows = [Row("phi_R (flocking, mean over second half)", "~0.24 (Fig. 7b)", f"{mean_phi:+.3f}", MODEL_REDUCED,
                _verdict(run, 0.1 <= abs(mean_phi) <= 0.4, "criterion: 0.1 <= |phi_R| <= 0.4")),
            Row("global polar order |<v/|v|>|", "intermittent flocks (colour patches)", f"{polar:.3f}",
                MODEL_REDUCED),
            Row("mean roller speed", "not stated", f"{1e3 * speed:.3f} mm/s", MODEL_REDUCED)]
    img = _plot_fig5(run, out_dir)
    return FigureResult("fig5", "Flocking rollers coloured by direction of motion", rows, [img],
                        notes=[_describe(run), "Colour rule (paper Fig. 5): [R, G, B] = [(1 + sin phi)/2, "
                               "(1 + cos phi)/2, 0], phi the angle of the in-plane velocity from x."],
                        numbers=dict(phi_R=mean_phi, polar=polar, speed=speed))


def fig7(runs: Runs, out_dir) -> FigureResult:
    from jaxsph.analysis import observables as obs

    # criteria on the time mean of |phi_R| (the sweep's phi_R): a flock's phi_R changes sign as
    # flocks form and break, so its signed mean tends to 0 over a long run
    paper = {"gas": ("~0", lambda x: x < 0.1, "mean |phi_R| < 0.1"),
             "flock": ("~0.24", lambda x: 0.1 <= x <= 0.4, "0.1 <= mean |phi_R| <= 0.4"),
             "vortex": ("~1", lambda x: x > 0.8, "mean |phi_R| > 0.8")}
    rows, numbers, series, corr = [], {}, {}, {}
    for phase in runs.roller_phases:
        run = runs.rollers(phase)
        tr = run["traj"]
        phi, mean_phi, mean_abs = _roller_stats(run)
        h = _second_half(phi.size)
        a = run["radius"]
        rm, c, n = (np.asarray(x) for x in obs.mean_velocity_correlation(tr.r[h][::10], tr.v[h][::10], 40 * a, 40))
        series[phase], corr[phase] = (tr.t, phi), (rm / a, np.where(n > 0, c, np.nan))
        numbers[phase] = dict(phi_R=mean_phi, abs_phi_R=mean_abs, f=run["f"], H0=run["h0"])
        p, ok, crit = paper[phase]
        rows.append(Row(f"phi_R, {phase} ({run['f']:g} Hz, {run['h0']:g} Oe), mean over second half", p,
                        f"{mean_phi:+.3f} (mean |phi_R| {mean_abs:.3f})", MODEL_REDUCED,
                        _verdict(run, ok(mean_abs), f"criterion: {crit}")))
    img = _plot_fig7(series, corr, out_dir)
    return FigureResult("fig7", "Velocity correlation C(r) and rotational order phi_R(t)", rows, [img],
                        notes=["C(r) here is of the colloid velocities (one-period displacements), not of the "
                               "fluid velocity as in the paper (the reduced model has no fluid).",
                               "Gas setting {:g} Hz / {:g} Oe is ours (the paper gives none).".format(*runs.roller_phases["gas"]),
                               *(_describe(runs.rollers(p)) for p in runs.roller_phases)], numbers=numbers)


PAIR_APPROACH_WARN = 3.0  # radii: closer than this in the window, the pair cell's rollers interact


def _slip_caveats(res) -> str:
    """What makes a lone-roller slip doubtful, for its report row: the slip still drifting by more than
    5 % from the second-last to the last whole period, or the pair cell's two rollers coming within
    PAIR_APPROACH_WARN radii of each other in the analysis window (periods after the first)."""
    out = ""
    chg = res.get("speed_change_last_period")
    if chg is not None and abs(chg) > 0.05:
        out += f"; last period {res['speed_over_w_a_per_period'][-1]:.3f}, {100 * chg:+.0f} % on the one before: not settled"
    approach = res.get("pair_closest_approach_over_a_per_period") or []
    skip = (res.get("window_periods") or [1])[0]
    if approach[skip:] and min(approach[skip:]) < PAIR_APPROACH_WARN:
        out += f"; the pair's rollers came within {min(approach[skip:]):.2f} a of each other: not a lone roller"
    return out


def fig8(runs: Runs, out_dir) -> FigureResult:
    from jaxsph.analysis import observables as obs

    run = runs.rollers("vortex")
    tr = run["traj"]
    h = _second_half(tr.t.size)
    phi, mean_phi, _ = _roller_stats(run)
    sign = 1.0 if mean_phi >= 0 else -1.0  # orient the profile so the vortex turns positively
    d = tr.r[h] - tr.r[h].mean(axis=1, keepdims=True)  # about each frame's centre of mass
    R, V, cnt = (np.asarray(x) for x in obs.azimuthal_profile(d, sign * tr.v[h], np.zeros(2), 2.5e-3, 25))
    V = np.where(cnt > 0, V, np.nan)
    i = int(np.nanargmax(V)) if np.any(np.isfinite(V)) else 0
    rp, vp = float(R[i]), float(V[i])
    ok_peak = 5e-3 / 1.5 <= vp <= 5e-3 * 1.5 and 0.7e-3 / 1.5 <= rp <= 0.7e-3 * 1.5
    rows = [Row("vortex profile: peak azimuthal speed V_p", "~5 mm/s", f"{1e3 * vp:.3f} mm/s", MODEL_REDUCED,
                _verdict(run, ok_peak, "criterion: V_p and its radius within a factor 1.5 of the paper")),
            Row("radius of the peak", "~0.7 mm", f"{1e3 * rp:.3f} mm", MODEL_REDUCED),
            Row("phi_R of this run (is it a vortex?)", "~1", f"{mean_phi:+.3f}", MODEL_REDUCED),
            ]
    fl = runs.vortex_flow()
    ok_fluid = 5e-3 / 1.5 <= fl["v_peak"] <= 5e-3 * 1.5 and 0.7e-3 / 1.5 <= fl["r_peak"] <= 0.7e-3 * 1.5
    rows.append(Row(f"fluid profile {FLOW_HEIGHT:g} a above the wall: peak azimuthal speed, at radius (the paper's "
                    "profile is of the fluid)", "~5 mm/s at ~0.7 mm", f"{1e3 * fl['v_peak']:.3f} mm/s at "
                    f"{1e3 * fl['r_peak']:.3f} mm ({fl['frames']} frames)", MODEL_WALL_FLOW,
                    _verdict(run, ok_fluid, "criterion: both within a factor 1.5 of the paper")))
    base = dict(runs.full_roller_setting())
    curve = []
    for wt, lam in FIG8_DRIVES:
        sr = runs.single_roller(tuple({**base, "omega_tau": wt, "lam": lam}.items()))
        res = sr["res"]
        rolls = (0.9 <= res["turns_per_period"] <= 1.1 and res["distance"] >= 1.0
                 and res["direction_cos_vs_no_slip_rolling"] >= 0.9)
        curve.append(dict(omega_tau=wt, lam=lam, speed_over_w_a=res["speed_over_w_a"], slip_factor=res["slip_factor"],
                          turns_per_period=res["turns_per_period"], rolls=rolls, run=sr))
        rows.append(Row(f"slipping factor V/(omega a), lone roller, w tau = {wt:g}, Lambda = {lam:g} (Fig. 8b)", "0.25-0.3 (20-60 Hz)",
                        f"{res['speed_over_w_a']:.3f} (V/(|Omega| a) = {res['slip_factor']:.3f}, "
                        f"{res['turns_per_period']:.2f} turns/period{_slip_caveats(res)})", MODEL_FULL + ", contact friction",
                        _verdict(sr, rolls and 0.2 <= res["speed_over_w_a"] <= 0.35,
                                 "criterion: 0.2-0.35, rolling (0.9-1.1 turns per period, >= 1 radius along "
                                 "a Omega x z); zeta was set for 0.275 beforehand (ROLLER_FRICTION)")))
    smooth = runs.single_roller()
    rows.append(Row("same, smooth sphere (no contact friction, one roller, the scene default)", "0.25-0.3",
                    f"{smooth['res']['speed_over_w_a']:.3f} at w tau = {smooth['drive']['omega_tau']:g}",
                    MODEL_FULL, "reported"))
    img = _plot_fig8(R, V, out_dir, curve, fl)
    return FigureResult("fig8", "Vortex azimuthal velocity profile; slipping factor", rows, [img], notes=[
        _describe(run), _flow_note(fl), "Profile: colloid azimuthal velocities about each frame's centre of mass, pooled over "
        "the second half, 0.1 mm bins; the paper's profile is of the fluid (PIV / SPH).",
        _describe_roller(curve[0]["run"]) + " (slipping factor, FULL_ROLLER_SETTING, zeta from ROLLER_FRICTION, with the first of "
        "FIG8_DRIVES; the other drives the same but for w tau and Lambda)",
        "Fig. 8b's frequencies: the full model's drive is nondimensional; w tau = 3-9 (a 3x span, as 20-60 Hz) "
        "are 220-670 Hz for the paper's 60 um spheres, where its 20-60 Hz (w tau = 0.27-0.81) do not turn this "
        "lone roller over. "
        "The slip is set by the stated contact friction zeta (a calibration); what the model adds is its dependence "
        "on the drive. With the pressure closure the SPH lifts the roller a little, as in the paper. With the fluid "
        "volume held and the stated background pressure (FULL_ROLLER_SETTING since session 23), 10-period runs at "
        "a = 3 dx give 0.307 / 0.299 / 0.280 / 0.214 at w tau = 3 / 4 / 6 / 9 (periods 6-9; at w tau = 9 the lifted "
        "roller settles back slowly, 0.289 over periods 11-14; "
        "benchmarks/results_roller_conserve_volume_cpu.json); with the closure alone, where the mean pressure drifted "
        "up over the run, 0.289 / 0.297 / 0.290 / 0.220. Without the closure the pressure's share over the "
        "gap pushed the roller down and a friction that followed that load gave 0.43 at w tau = 6 and 0.60 at 9; "
        "the cap on the load factor (kept) was the earlier remedy. The roller's periodic lane carries fluid with "
        "it: in a cell twice as long the w tau = 9 slip was 9 % lower. The 4 dx zeta (1.24) was fitted without "
        "the cap or the closure on 5-period means and has not been rerun. "
        + _describe_roller(smooth) + " (smooth sphere)"],
        numbers=dict(V_peak=vp, R_peak=rp, phi_R=mean_phi, R=R.tolist(), V=np.nan_to_num(V).tolist(),
                     fluid_V_peak=fl["v_peak"], fluid_R_peak=fl["r_peak"], fluid_V=fl["vt_profile"].tolist(),
                     slip_curve=[{k: v for k, v in c.items() if k != "run"} for c in curve],
                     setting=dict(runs.full_roller_setting()), smooth_speed_over_w_a=smooth["res"]["speed_over_w_a"],
                     smooth_slip_factor=smooth["res"]["slip_factor"]))


def eye_spectrum(run: dict) -> dict:
    """fig10's analysis of a reduced vortex run (``Runs.rollers("vortex")``): the spectrum of the
    eye (the colloids' centre of mass, one sample per field period) over the second half, with
    ``freqs`` [Hz], ``power``, the highest peak ``f_peak`` [Hz], the ``resolution`` 1/T [Hz], its
    ``prominence`` (power over the median power), ``is_peak`` (an oscillation, not a drift: a
    maximum above the lowest bins, > 3x the median, no higher neighbour), the eye's ``rms``
    excursion [m] and the cloud's ``rotation_frequency`` |Omega| / 2 pi [Hz]."""
    from jaxsph.analysis import observables as obs

    tr = run["traj"]
    eye = np.asarray(obs.vortex_eye(tr.r))
    h = _second_half(tr.t.size)
    dt = float(tr.t[1] - tr.t[0])
    freqs, power, fp = (np.asarray(x) for x in obs.spectrum_peak(eye[h], dt))
    fp = float(fp)
    res = 1.0 / (eye[h].shape[0] * dt)
    amp = float(np.sqrt(np.mean(np.sum((eye[h] - eye[h].mean(0)) ** 2, axis=1))))
    # a peak must stand out (power > 3x the median) and be an oscillation, not a drift: the
    # lowest resolved bin (f = 1/T) holds any slow relaxation, so a maximum there is no peak
    k = int(np.argmin(np.abs(freqs - fp)))
    prominent = float(power[k] / max(np.median(power[1:]), 1e-300))
    is_peak = k >= 2 and prominent > 3 and power[k] >= power[k - 1] and (k + 1 >= power.size or power[k] >= power[k + 1])
    # the cloud's rotation rate about its centre of mass, beside the eye's peak
    spin = float(np.abs(np.mean(np.asarray(obs.rotation_frequency(tr.r[h], tr.v[h])))))
    return dict(t=tr.t, eye=eye, freqs=freqs, power=power, f_peak=fp, resolution=res, prominence=prominent,
                is_peak=bool(is_peak), lowest_bin=k < 2, rms=amp, rotation_frequency=spin)


def fig10(runs: Runs, out_dir) -> FigureResult:
    run = runs.rollers("vortex")
    e = eye_spectrum(run)
    fp, res, prominent, amp, spin = e["f_peak"], e["resolution"], e["prominence"], e["rms"], e["rotation_frequency"]
    ours = f"{fp:.3f} Hz (resolution {res:.3f} Hz)"
    if e["lowest_bin"]:
        ours += "; maximum at the lowest frequency: a drift, no oscillation peak"
    rows = [Row("vortex-eye spectrum peak frequency", "~0.22 Hz", ours,
                MODEL_REDUCED, _verdict(run, e["is_peak"] and abs(fp - 0.22) <= max(0.5 * 0.22, res),
                                        "criterion: a peak above the lowest bin, > 3x median power, "
                                        "within 50 % of 0.22 Hz")),
            Row("peak power / median power", "pronounced peak", f"{prominent:.1f}", MODEL_REDUCED),
            Row("rms excursion of the eye", "oscillates about the trap centre", f"{1e3 * amp:.3f} mm", MODEL_REDUCED)]
    rows.append(Row("rotation rate of the cloud about its centre of mass, |Omega| / 2 pi (second half)",
                    "~1.1 Hz at the profile's peak (derived: 5 mm/s / (2 pi 0.7 mm))", f"{spin:.3f} Hz", MODEL_REDUCED))
    img = _plot_fig10(e["t"], e["eye"], e["freqs"], e["power"], fp, out_dir)
    return FigureResult("fig10", "Vortex-eye oscillation", rows, [img],
                        notes=[_describe(run), "Eye = centre of mass of the colloids, one sample per field period; "
                               "spectrum of the second half (Hann window, x and y powers summed).",
                               "One periodogram's peak moves with the seed: at the heading setting's paper scale "
                               "seeds 0-9 peak at 0.18-0.66 Hz (mean 0.36 Hz), and their mean spectrum is flat "
                               "within 2.1x over 0.12-0.72 Hz (benchmarks/eye_spectrum_seeds.py)."],
                        numbers=dict(f_peak=fp, resolution=res, prominence=prominent, rms=amp, rotation_frequency=spin))


# fig11's synchronisation rows: (paper, test of the locked fraction, criterion text) per phase
SYNC_CRITERIA = {"gas": ("uncorrelated: not synchronised", lambda x: x < 0.1, "criterion: < 10 % locked"),
                 "vortex": ("one band: synchronised", lambda x: x > 0.5, "criterion: > 50 % locked")}


def fig11(runs: Runs, out_dir) -> FigureResult:
    from jaxsph.analysis import observables as obs

    expected = {"gas": (0, "uniform"), "flock": (2, "two bands"), "vortex": (1, "one band")}
    rows, numbers, data = [], {}, {}
    for phase in runs.roller_phases:
        run = runs.rollers(phase)
        tr = run["traj"]
        idx = obs.stroboscopic_frames(tr.t, run["f"])
        h = idx[idx >= tr.t.size // 2]
        want, word = expected[phase]
        label = f"stroboscopic cos(theta), {phase} ({run['f']:g} Hz, {run['h0']:g} Oe): bands"
        if h.size < 10:
            # too few frames at the field's zero crossing (a short run, or frames recorded off the
            # period): an empty sample is no uniform distribution
            data[phase] = (tr.t[:0], np.zeros((0, 0)))
            numbers[phase] = dict(bands=None, f=run["f"], frames=int(h.size))
            rows.append(Row(label, word, f"not measurable: {h.size} frames of the second half at the field's zero "
                            "crossing (|t f - k| < 0.02)", MODEL_REDUCED,
                            "NOT met (not measurable)"))
            continue
        c = np.asarray(obs.stroboscopic_cos_theta(tr.u[h]))
        nb, centres, dens = obs.count_bands(c)
        data[phase] = (tr.t[h], c)
        high = centres[dens > 2.0 / 2.0]  # bins above 2x the uniform density on [-1, 1]
        where = ", ".join(f"{x:+.2f}" for x in high[:6]) + (" ..." if high.size > 6 else "")
        numbers[phase] = dict(bands=nb, f=run["f"], band_bins=high.tolist(), mean_cos=float(np.mean(c)),
                              frames=int(h.size))
        ours = (f"{nb} band(s), dense bins at cos(theta) = {where}" if nb else "uniform (0 bands)")
        rows.append(Row(label, word, ours + f" ({h.size} frames)", MODEL_REDUCED,
                        _verdict(run, nb == want, f"criterion: {want} band(s); band = bins of > 2x uniform density")))
        locked = float(np.mean(obs.phase_locked(c)))
        numbers[phase]["locked_fraction"] = locked
        # the paper's gas is "uncorrelated" (Ref. [13]: collective order sets in with the rollers'
        # synchronisation with the field) and its vortex one band: judged on the lock fraction
        sync_paper, sync_ok, sync_rule = SYNC_CRITERIA.get(phase, ("flocks: two groups", None, None))
        rows.append(Row(f"rollers phase-locked to the field, {phase} (std over periods of the stroboscopic "
                        f"cos(theta) < {obs.LOCK_STD})", sync_paper, f"{100 * locked:.0f} %", MODEL_REDUCED,
                        _verdict(run, sync_ok(locked), sync_rule) if sync_ok else ""))
    img = _plot_fig11(data, out_dir)
    return FigureResult("fig11", "Stroboscopic cos(theta) of the moments", rows, [img], numbers=numbers,
                        notes=["Sampled once per period at the field's zero crossing (t = k/f).",
                               "A roller that follows the vertical field one turn per period meets its zero crossing "
                               "with a lag fixed by the balance of magnetic and drag torque, whatever its heading or "
                               "rolling sense (mirror symmetry), so phase-locked rollers make one band per locked "
                               "state; two bands need two coexisting states, not two senses. The lone roller's map "
                               "(benchmarks/roller_strobe_map.py) has them: at the heading setting, 50 Oe, it is "
                               "chaotic at 20 and 30-35 Hz (no band), bistable at 40 Hz (swings, -1.00 / -0.35) and "
                               "50 Hz (rolls, -0.70 / -0.50), and one rolling band at 60 Hz (-0.50).",
                               "In the ensemble the rollers' dipole coupling smears the flock's two states into one "
                               "band with a tail. Without it (benchmarks/roller_flock_bands.py: 220 rollers, 400 "
                               "periods at the heading setting's 40 Hz / 50 Oe) they lock 100 % into the two states, "
                               "two sharp bands, but these are swings forth and back that carry a roller nowhere, "
                               "and there is no flock (|phi_R| 0.06 against 0.11 with it).",
                               "At a fixed field phase the field holds every moment near its last direction, so even "
                               "unsynchronised rollers crowd cos(theta) = -1 at the zero crossing: the band count of "
                               "the pooled values cannot read 'uniform'; the lock fraction tells an uncorrelated gas "
                               "from a synchronised one.",
                               *(_describe(runs.rollers(p)) for p in runs.roller_phases)])


def _describe_roller(run) -> str:
    d = run["drive"]
    return (f"full model, single roller: nondimensional (a = rho0 = nu = 1), {run['n_radius']} SPH spacings per "
            f"radius, {run['n_particles']} particles, drive Lambda = m B0/(I w^2) = {d['lam']:g}, w tau = "
            f"{d['omega_tau']:g} (f = {d['freq']:.3f}, chosen so that a lone roller rolls; the paper's 60 um "
            f"roller in water at 40 Hz has Lambda = 136, w tau = 0.54), "
            + (f"contact friction zeta = {run['wall_friction']:g} (a stated setting"
               + (f", load factor at most {run['friction_load_max']:g}" if run.get("friction_load_max") else "")
               + "), " if run["wall_friction"] else
               "no contact friction, ")
            + ("pressure closure on (rigid docstring), " if run.get("pressure_closure") else "")
            + ("fluid volume held (conserve_volume), " if run.get("conserve_volume") else "")
            + (f"background pressure {run['background_pressure']:g} rho0 c0^2, " if run.get("background_pressure") else "")
            + ("a pair turned 180 deg about z (no belt flow in the periodic cell), " if run["pair"] else "one roller per periodic cell, ")
            + f"heading {run['heading']:g} deg, "
            + "cell {:g} x {:g} x {:g} a (lid {:g} a above the wall), ".format(*run["box"], run["box"][2])
            + f"{run['n_steps']} steps of dt = {run['dt']:.3g} ({run['t'][-1] / run['period']:.1f} periods); "
            f"wall {run['wall']:.1f} s")


def fig4(runs: Runs, out_dir) -> FigureResult:
    run = runs.single_roller(runs.full_roller_setting())
    res = run["res"]
    rolls = 0.9 <= res["turns_per_period"] <= 1.1 and res["distance"] >= 1.0
    rows = [Row("path: max lateral deviation from the start-end chord / chord", "close to a straight line",
                f"{100 * res['lateral_deviation']:.2f} % over {res['distance']:.2f} radii", MODEL_FULL,
                _verdict(run, res["lateral_deviation"] < 0.05 and res["distance"] >= 1.0,
                         "criterion: < 5 % over at least one radius")),
            Row("moment turns per field period (does it roll?)", "rolls", f"{res['turns_per_period']:.3f}", MODEL_FULL,
                _verdict(run, rolls, "criterion: 0.9-1.1 turns per period and >= 1 radius travelled")),
            Row("heading error against the plane of the initial moment", "straight path", f"{res['heading_error_deg']:.1f} deg",
                MODEL_FULL)]
    img = _plot_fig4(run, out_dir)
    return FigureResult("fig4", "Single roller: trajectory and flow", rows, [img], notes=[
        _describe_roller(run), "Flow panel: fluid particles within one spacing of the roller's centre height, "
        "in-plane velocities, at the end of the run."],
        numbers={k: v for k, v in res.items() if not isinstance(v, list)})


# ============================================================================ vortex fluid field (fig6, fig8a, fig9b/c)
MODEL_WALL_FLOW = ("reduced + wall Stokes flow (jaxsph.colloids.wall_flow: each roller a point force 6 pi mu a v and torque "
                   "8 pi mu a^3 Omega with Blake's wall images; not the SPH field)")
FLOW_HEIGHT = 3.0  # maps and the fluid profile at this height above the wall, in radii (the rollers' tops are at 2)
FLOW_PROFILE_FRAMES = 20  # frames of the second half the fluid profile is averaged over


def _vortex_flow(run, n_grid=41, n_z=24, z_top=12.0, n_angles=16):
    """Fluid velocity of the reduced vortex run by ``wall_flow.roller_flow`` (SI units), oriented so the
    vortex turns anticlockwise (positive azimuthal speed):

    * ``plane``: the last frame, a n_grid x n_grid map at FLOW_HEIGHT a over the cloud (centred on its
      centre of mass, half-width 1.25 x the farthest roller);
    * ``section``: the last frame, the vertical plane through the centre of mass along x, z from a / 4
      to z_top a (NaN inside the rollers it cuts);
    * ``profile``: the fluid's azimuthal speed at FLOW_HEIGHT a on rings about each frame's centre of
      mass (fig8a's 0.1 mm bins to 2.5 mm), averaged over FLOW_PROFILE_FRAMES frames of the second
      half, with the ring mean of the vertical speed.
    """
    import jax
    import jax.numpy as jnp

    from jaxsph.colloids import wall_flow as WF

    tr = run["traj"]
    a, alpha_s = run["radius"], run["alpha_s"]
    _, mean_phi, _ = _roller_stats(run)
    sign = 1.0 if mean_phi >= 0 else -1.0
    flip = np.array([1.0, sign])  # mirror y for a clockwise vortex: it then turns anticlockwise

    flow = jax.jit(WF.roller_flow)  # compiles once per point-set shape (map, section, rings)

    def field(points, r, v):
        return np.asarray(flow(jnp.asarray(points), jnp.asarray(r), jnp.asarray(v), a, alpha_s))

    r, v = tr.r[-1] * flip, tr.v[-1] * flip  # v: mean over the last period
    com = r.mean(axis=0)
    half = 1.25 * max(float(np.max(np.linalg.norm(r - com, axis=1))), 5 * a)
    xs = np.linspace(-half, half, n_grid)
    gx, gy = np.meshgrid(xs, xs)
    plane = np.stack([gx.ravel() + com[0], gy.ravel() + com[1], np.full(gx.size, FLOW_HEIGHT * a)], axis=1)
    u_plane = field(plane, r, v).reshape(n_grid, n_grid, 3)
    zs = np.linspace(0.25 * a, z_top * a, n_z)
    sx, sz = np.meshgrid(xs, zs)
    sec = np.stack([sx.ravel() + com[0], np.full(sx.size, com[1]), sz.ravel()], axis=1)
    u_sec = field(sec, r, v).reshape(n_z, n_grid, 3)
    # fluid rotational order over the cloud: mean of v_theta / |u_h| on the map inside the radius
    # that holds 90 % of the rollers
    vt, rho = (np.asarray(x) for x in WF.azimuthal_component(jnp.asarray(plane), jnp.asarray(u_plane.reshape(-1, 3)),
                                                              jnp.asarray(com)))
    r90 = float(np.quantile(np.linalg.norm(r - com, axis=1), 0.9))
    uh = np.linalg.norm(u_plane.reshape(-1, 3)[:, :2], axis=1)
    inside = (rho <= r90) & (uh > 0)
    order = float(np.mean(vt[inside] / uh[inside])) if inside.any() else float("nan")  # nan: no map point there
    # profile over frames of the second half
    edges = np.linspace(0.0, 2.5e-3, 26)
    radii = 0.5 * (edges[1:] + edges[:-1])
    ang = 2 * np.pi * (np.arange(n_angles) + 0.5) / n_angles
    ring = np.stack([np.outer(radii, np.cos(ang)).ravel(), np.outer(radii, np.sin(ang)).ravel()], axis=1)
    k = tr.t.size
    frames = np.unique(np.linspace(k // 2, k - 1, FLOW_PROFILE_FRAMES).astype(int))
    vt_sum, w_sum = np.zeros(radii.size), np.zeros(radii.size)
    for i in frames:
        ri, vi = tr.r[i] * flip, tr.v[i] * flip
        ci = ri.mean(axis=0)
        pts = np.concatenate([ring + ci, np.full((ring.shape[0], 1), FLOW_HEIGHT * a)], axis=1)
        ui = field(pts, ri, vi)
        vti, _ = WF.azimuthal_component(jnp.asarray(pts), jnp.asarray(ui), jnp.asarray(ci))
        vt_sum += np.asarray(vti).reshape(radii.size, n_angles).mean(axis=1)
        w_sum += ui[:, 2].reshape(radii.size, n_angles).mean(axis=1)
    vt_prof, w_prof = vt_sum / frames.size, w_sum / frames.size
    peak = int(np.argmax(vt_prof))
    return dict(xs=xs, zs=zs, com=com, plane=u_plane, section=u_sec, radius=a, alpha_s=alpha_s, mean_phi=mean_phi,
                order=order, r90=r90, radii=radii, vt_profile=vt_prof, w_ring_profile=w_prof, frames=int(frames.size),
                v_peak=float(vt_prof[peak]), r_peak=float(radii[peak]),
                plane_speed_max=float(np.nanmax(np.linalg.norm(u_plane[..., :2], axis=-1))),
                w_up=float(np.nanmax(u_sec[..., 2])), w_down=float(np.nanmin(u_sec[..., 2])))


def _flow_note(fl) -> str:
    return (f"Fluid field: the reduced vortex's rollers (second half; maps: the last frame) as point forces and torques "
            f"above the no-slip wall (jaxsph.colloids.wall_flow; the rolling rate from v = alpha_s a Omega x z with alpha_s = "
            f"{fl['alpha_s']:g}), evaluated {FLOW_HEIGHT:g} a above the wall, above the rollers' tops. A Stokes "
            "(inertia-free) far-field picture: near a roller (a few radii) it is not the flow around a sphere, and an "
            "azimuthal forcing drives no axisymmetric overturning without inertia, so its vertical flow is the rollers' "
            "own local up- and down-flows. The full SPH model's 220-roller vortex (scenes.roller_cases.roller_ensemble) "
            "would give the real field; on a 2-core CPU it runs ~7 min per field period (40,768 particles) and was not run.")


def fig6(runs: Runs, out_dir) -> FigureResult:
    run = runs.rollers("vortex")
    fl = runs.vortex_flow()
    rows = [Row(f"fluid azimuthal speed {FLOW_HEIGHT:g} a above the wall, ring mean about the centre of mass: peak, "
                "at radius", "a vortex of the fluid (Fig. 6b; Fig. 8a: ~5 mm/s at ~0.7 mm)",
                f"{1e3 * fl['v_peak']:.3f} mm/s at {1e3 * fl['r_peak']:.3f} mm ({fl['frames']} frames)", MODEL_WALL_FLOW,
                "reported (judged in fig8)"),
            Row("largest in-plane fluid speed on the map (last frame)", "-",
                f"{1e3 * fl['plane_speed_max']:.3f} mm/s, beside a roller (the point force's near field)",
                MODEL_WALL_FLOW, "reported"),
            Row("fluid rotational order over the cloud: mean of v_theta / |u| inside the radius of 90 % of the rollers",
                "one vortex", f"{fl['order']:+.3f} (radius {1e3 * fl['r90']:.2f} mm)", MODEL_WALL_FLOW,
                _verdict(run, fl["order"] > 0.5, "criterion: > 0.5, the fluid turns with the rollers")),
            Row("phi_R of the colloids in this run (is it a vortex?)", "~1", f"{fl['mean_phi']:+.3f}", MODEL_REDUCED)]
    img = _plot_fig6(fl, run, out_dir)
    return FigureResult("fig6", "Vortex fluid-velocity field", rows, [img], notes=[_describe(run), _flow_note(fl)],
                        numbers=dict(plane_speed_max=fl["plane_speed_max"], order=fl["order"], r90=fl["r90"],
                                     v_peak=fl["v_peak"], r_peak=fl["r_peak"],
                                     w_ring_max_abs=float(np.max(np.abs(fl["w_ring_profile"]))),
                                     phi_R=fl["mean_phi"], height_over_a=FLOW_HEIGHT))


def fig9(runs: Runs, out_dir) -> FigureResult:
    run = runs.single_roller(runs.full_roller_setting())
    res = run["res"]
    rest = res["height_rest_over_a"]
    lift_max = res["height_max_over_a"] - rest
    rows = [Row("colloid lift: max height of the centre above its rest height, / a", "significant lifting "
                "(Fig. 9a, 200 periods; no number given)", f"{lift_max:+.4f} (rest height {rest:.3f} a, "
                f"min {res['height_min_over_a']:.3f} a)", MODEL_FULL),
            ]
    vortex = runs.rollers("vortex")
    fl = runs.vortex_flow()
    peak_h = fl["plane_speed_max"]
    rows += [Row("in-plane streamlines of the vortex (Fig. 9b): fluid rotational order over the cloud", "a large vortex",
                 f"{fl['order']:+.3f} at {FLOW_HEIGHT:g} a above the wall (colloids' phi_R {fl['mean_phi']:+.3f})",
                 MODEL_WALL_FLOW, _verdict(vortex, fl["order"] > 0.5, "criterion: > 0.5, the fluid turns with the rollers")),
             Row("vertical section through the eye (Fig. 9c): largest up / down speed", "up- and down-welling",
                 f"{1e3 * fl['w_up']:+.3f} / {1e3 * fl['w_down']:+.3f} mm/s (in-plane max {1e3 * peak_h:.3f} mm/s); "
                 f"ring mean at {FLOW_HEIGHT:g} a within {1e3 * float(np.max(np.abs(fl['w_ring_profile']))):.3f} mm/s",
                 MODEL_WALL_FLOW, _verdict(vortex, fl["w_up"] > 0.01 * peak_h and fl["w_down"] < -0.01 * peak_h,
                                           "criterion: both signs, each > 1 % of the in-plane max; local "
                                           "flows only, see the note"))]
    img = _plot_fig9(run, out_dir)
    img_flow = _plot_fig9_flow(fl, out_dir)
    return FigureResult("fig9", "Colloid height against time; the vortex's 3D flow", rows, [img, img_flow],
                        notes=[_describe_roller(run), _describe(vortex), _flow_note(fl)],
                        numbers=dict(lift_max=lift_max, rest=rest, height_per_period=res["height_mean_over_a_per_period"],
                                     flow_order=fl["order"], w_up=fl["w_up"], w_down=fl["w_down"],
                                     w_ring_max_abs=float(np.max(np.abs(fl["w_ring_profile"]))),
                                     plane_speed_max=peak_h))


RUNNERS = {"fig2": fig2, "fig3": fig3, "fig4": fig4, "fig5": fig5, "fig6": fig6, "fig7": fig7, "fig8": fig8, "fig9": fig9, "fig10": fig10, "fig11": fig11}


def _verdict(run, ok: bool, criterion: str) -> str:
    """'met' / 'NOT met' with the criterion; a run that went unstable never meets it."""
    if run.get("unstable_at") is not None:
        return f"NOT met (run unstable in period {run['unstable_at']}; {criterion})"
    return ("met" if ok else "NOT met") + f" ({criterion})"


# ============================================================================ plots
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, out_dir, name):
    path = os.path.join(out_dir, name)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    _plt().close(fig)
    return name


def _plot_fig2(plots, out_dir):
    plt = _plt()
    fig, axes = plt.subplots(1, len(plots), figsize=(4.5 * len(plots), 4.2), squeeze=False)
    for ax, (phase, run, om, rp) in zip(axes[0], plots):
        spin = om[-1]
        thr = _spin_threshold(run["f"])
        col = np.where(spin < -thr, "tab:red", np.where(spin > thr, "tab:blue", "0.6"))
        r = rp[-1] * 1e3
        ax.scatter(r[:, 0], r[:, 1], c=list(col), s=12)
        ax.set_aspect("equal")
        ax.set_title(f"{phase}: {run['f']:g} Hz, {run['h0']:g} Oe\nred: clockwise, blue: ccw, grey: not spinning",
                     fontsize=9)
        ax.set_xlabel("x [mm] (field axis)")
        ax.set_ylabel("y [mm]")
    return _save(fig, out_dir, "fig2_structures.png")


def _plot_fig3(run, imb, centres, dens, out_dir):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.plot(np.arange(imb.size), imb, lw=0.8)
    a1.axhline(0, color="k", lw=0.5)
    a1.set_xlabel("field period")
    a1.set_ylabel("I = (N+ - N-)/(N+ + N-)")
    a1.set_ylim(-1.05, 1.05)
    a2.bar(centres, dens, width=centres[1] - centres[0])
    a2.set_xlabel("I (second half)")
    a2.set_ylabel("probability density")
    fig.suptitle(f"spinner imbalance, reduced model, {run['f']:g} Hz, {run['h0']:g} Oe, N = {run['n']}")
    return _save(fig, out_dir, "fig3_imbalance.png")


def _plot_fig4(run, out_dir):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    p = run["R"][:, :2] - run["R0"][:2]
    a1.plot(p[:, 0], p[:, 1], lw=1.2)
    h = math.radians(run["heading"])
    L = max(float(np.max(np.linalg.norm(p, axis=1))), 1e-9)
    a1.plot([-L * math.cos(h), L * math.cos(h)], [-L * math.sin(h), L * math.sin(h)], "k:", lw=0.8,
            label="plane of the initial moment")
    a1.set_aspect("equal")
    a1.set_xlabel("x / a")
    a1.set_ylabel("y / a")
    a1.set_title("single roller: path of the centre", fontsize=9)
    a1.legend(fontsize=8)
    r, v = run["fluid_r"], run["fluid_v"]
    c = run["R_end_in_box"]  # the fluid positions are in the periodic box, the track is unwrapped
    zc = c[2]
    sl = np.abs(r[:, 2] - zc) < run["dx"]
    a2.quiver(r[sl, 0], r[sl, 1], v[sl, 0], v[sl, 1], np.hypot(v[sl, 0], v[sl, 1]), cmap="viridis")
    a2.add_patch(plt.Circle((c[0], c[1]), 1.0, fill=False, color="r"))
    a2.set_aspect("equal")
    a2.set_xlabel("x / a")
    a2.set_ylabel("y / a")
    a2.set_title("fluid velocity in the plane of the centre (end of run)", fontsize=9)
    return _save(fig, out_dir, "fig4_single_roller.png")


def _plot_fig9(run, out_dir):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(6, 3.6))
    s = run["R"][:, 2] - run["z_wall"]
    ax.plot(run["t"] / run["period"], s - 1.0)
    ax.axhline(run["res"]["height_rest_over_a"] - 1.0, color="k", ls=":", lw=0.8, label="contact rest height")
    ax.set_xlabel("t / field period")
    ax.set_ylabel("(D_c - a) / a")
    ax.legend(fontsize=8)
    return _save(fig, out_dir, "fig9_height.png")


def _flow_axes(fl):
    return fl["xs"] / fl["radius"], fl["zs"] / fl["radius"]


def _plot_fig6(fl, run, out_dir):
    plt = _plt()
    x, _ = _flow_axes(fl)
    u = fl["plane"]
    speed = 1e3 * np.linalg.norm(u[..., :2], axis=-1)
    fig, ax = plt.subplots(figsize=(5.4, 4.6))
    im = ax.pcolormesh(x, x, speed, shading="auto", cmap="viridis")
    fig.colorbar(im, ax=ax, label="in-plane fluid speed [mm/s]")
    step = max(1, x.size // 20)
    ax.quiver(x[::step], x[::step], u[::step, ::step, 0], u[::step, ::step, 1], color="w", width=0.003)
    r = (run["traj"].r[-1] * np.array([1.0, 1.0 if fl["mean_phi"] >= 0 else -1.0]) - fl["com"]) / fl["radius"]
    ax.scatter(r[:, 0], r[:, 1], s=4, c="r", label="rollers")
    ax.set_aspect("equal")
    ax.set_xlabel("x / a (from the centre of mass)")
    ax.set_ylabel("y / a")
    ax.set_title(f"fluid {FLOW_HEIGHT:g} a above the wall, last frame ({run['f']:g} Hz, {run['h0']:g} Oe)\n"
                 "wall Stokes flow of the reduced rollers", fontsize=9)
    ax.legend(fontsize=7, loc="upper right")
    return _save(fig, out_dir, "fig6_vortex_flow.png")


def _plot_fig9_flow(fl, out_dir):
    plt = _plt()
    x, z = _flow_axes(fl)
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2), gridspec_kw=dict(width_ratios=[1, 1.4]))
    u = fl["plane"]
    a1.streamplot(x, x, u[..., 0], u[..., 1], color=1e3 * np.linalg.norm(u[..., :2], axis=-1), density=1.2,
                  linewidth=0.7, cmap="viridis")
    a1.set_aspect("equal")
    a1.set_xlabel("x / a")
    a1.set_ylabel("y / a")
    a1.set_title(f"(b) in-plane streamlines, {FLOW_HEIGHT:g} a above the wall", fontsize=9)
    s = fl["section"]
    im = a2.pcolormesh(x, z, 1e3 * s[..., 1], shading="auto", cmap="RdBu_r")
    fig.colorbar(im, ax=a2, label="u_y through the section [mm/s]")
    a2.streamplot(x, z, np.nan_to_num(s[..., 0]), np.nan_to_num(s[..., 2]), color="k", density=1.0, linewidth=0.5)
    a2.set_xlabel("x / a (through the centre of mass)")
    a2.set_ylabel("z / a")
    a2.set_title("(c) vertical section through the eye: (u_x, u_z) streamlines", fontsize=9)
    return _save(fig, out_dir, "fig9_vortex_flow.png")


def _plot_fig5(run, out_dir):
    from jaxsph.analysis import observables as obs

    plt = _plt()
    tr = run["traj"]
    r, v = tr.r[-1] * 1e3, tr.v[-1]
    rgb = np.asarray(obs.flock_colours(v))
    fig, ax = plt.subplots(figsize=(4.8, 4.6))
    ax.scatter(r[:, 0], r[:, 1], c=rgb, s=18, edgecolors="k", linewidths=0.2)
    ax.quiver(r[:, 0], r[:, 1], v[:, 0], v[:, 1], color="0.3", width=0.003)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"rollers, {run['f']:g} Hz, {run['h0']:g} Oe, last frame\ncolour = direction of motion (Fig. 5 rule)",
                 fontsize=9)
    return _save(fig, out_dir, "fig5_flocks.png")


def _plot_fig7(series, corr, out_dir):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    for phase, (x, c) in corr.items():
        a1.plot(x, c, label=phase)
    a1.axhline(0, color="k", lw=0.5)
    a1.set_xlabel("r / a")
    a1.set_ylabel("C(r) (colloid velocities)")
    a1.legend()
    for phase, (t, phi) in series.items():
        a2.plot(t, phi, lw=0.8, label=phase)
    a2.set_xlabel("t [s]")
    a2.set_ylabel("phi_R")
    a2.set_ylim(-1.05, 1.05)
    a2.legend()
    return _save(fig, out_dir, "fig7_correlation_phiR.png")


def _plot_fig8(R, V, out_dir, curve=(), fl=None):
    plt = _plt()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 3.8))
    ax.plot(R * 1e3, V * 1e3, "o-", label="ours (reduced model, colloids)")
    if fl is not None:
        ax.plot(fl["radii"] * 1e3, fl["vt_profile"] * 1e3, "^-", label=f"ours: fluid {FLOW_HEIGHT:g} a up (wall Stokes flow)")
    ax.plot([0.7], [5.0], "s", color="k", label="paper: peak ~5 mm/s at ~0.7 mm")
    ax.set_xlabel("distance from centre [mm]")
    ax.set_ylabel("azimuthal velocity [mm/s]")
    ax.legend(fontsize=8)
    if curve:
        wt = [c["omega_tau"] for c in curve]
        bx.plot(wt, [c["speed_over_w_a"] for c in curve], "o-", label="ours: V/(w a), full model, contact friction")
        bx.plot(wt, [c["slip_factor"] for c in curve], "^:", label="ours: V/(|Omega| a)")
        for c in curve:
            bx.annotate(f"Lambda {c['lam']:g}", (c["omega_tau"], c["speed_over_w_a"]), textcoords="offset points",
                        xytext=(0, 8), ha="center", fontsize=7)
    for y in (0.2, 0.35):
        bx.axhline(y, color="0.5", ls="--", lw=0.7)
    bx.axhspan(0.25, 0.3, color="0.85", label="paper: 0.25-0.3 (20-60 Hz)")
    bx.set_xlabel("w tau (nondimensional drive frequency)")
    bx.set_ylabel("slipping factor alpha_s")
    bx.set_ylim(0.0, 0.5)
    bx.legend(fontsize=8)
    return _save(fig, out_dir, "fig8_vortex_profile.png")


def _plot_fig10(t, eye, freqs, power, fp, out_dir):
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
    a1.plot(t, eye[:, 0] * 1e3, label="x", color="tab:blue")
    a1.plot(t, eye[:, 1] * 1e3, label="y", color="tab:red")
    a1.set_xlabel("t [s]")
    a1.set_ylabel("eye position [mm]")
    a1.legend()
    a2.plot(freqs[1:], power[1:])
    a2.axvline(0.22, color="k", ls="--", lw=0.8, label="paper 0.22 Hz")
    a2.axvline(fp, color="tab:orange", lw=0.8, label=f"ours {fp:.3f} Hz")
    a2.set_xscale("log")
    a2.set_xlabel("frequency [Hz]")
    a2.set_ylabel("power")
    a2.legend(fontsize=8)
    return _save(fig, out_dir, "fig10_eye_spectrum.png")


def _plot_fig11(data, out_dir):
    """Top: each roller's stroboscopic cos(theta) against time (the paper's panels); bottom: the
    pooled density, which the overlapping dots of the top row hide (2x uniform dashed)."""
    plt = _plt()
    fig, axes = plt.subplots(2, len(data), figsize=(4 * len(data), 6.2), squeeze=False,
                             gridspec_kw=dict(height_ratios=[3, 2]))
    for k, (phase, (t, c)) in enumerate(data.items()):
        ax, hx = axes[0, k], axes[1, k]
        n = c.shape[1]
        cols = plt.cm.viridis(np.linspace(0, 1, n))
        for i in range(n):
            ax.plot(t, c[:, i], ".", ms=1.5, color=cols[i])
        ax.set_ylim(-1.05, 1.05)
        ax.set_title(phase)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("cos(theta)")
        if c.size:
            hx.hist(np.ravel(c), bins=20, range=(-1, 1), density=True, color="0.4")
        hx.axhline(1.0, color="r", ls="--", lw=1)
        hx.set_xlabel("cos(theta)")
        hx.set_ylabel("density")
    fig.tight_layout()
    return _save(fig, out_dir, "fig11_cos_theta.png")


# ============================================================================ report
def _md_escape(s: str) -> str:
    return str(s).replace("|", "\\|")


def _cpu_model() -> str:
    """The CPU's model name (Linux: /proc/cpuinfo), else what ``platform`` says."""
    import platform

    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def write_report(out_dir, figure: str, scale_name: str, results: list, unavailable: dict, wall: float, scale=None):
    import jax

    from jaxsph import __version__

    # chaotic runs (the reduced rollers) differ in their digits between jax/XLA releases and between the
    # CPUs XLA compiles for: say which ran
    versions = {"jaxsph": __version__, "jax": jax.__version__, "numpy": np.__version__, "cpu": _cpu_model()}
    lines = [f"# jaxsph reproduce {figure} (scale {scale_name})", "",
             "Wang, Canic, Kokot, Snezhko & Aranson, Phys. Rev. Fluids 4, 013701 (2019), beside this "
             "simulator's numbers. 'Model' says which model produced each number of ours. Nothing here is "
             "tuned to the paper's values; a criterion marked NOT met is a real disagreement.", "",
             f"Scale: {scale_name} ({scale or SCALES[scale_name]}); total wall time {wall:.1f} s; "
             + ", ".join(f"{k} {v}" for k, v in versions.items()) + ".", ""]
    for res in results:
        lines += [f"## {res.name}: {res.title}", "", "| quantity | paper | ours | model | criterion |",
                  "|---|---|---|---|---|"]
        for row in res.rows:
            lines.append("| " + " | ".join(_md_escape(x) for x in (row.quantity, row.paper, row.ours, row.model,
                                                                     row.verdict)) + " |")
        lines.append("")
        for img in res.images:
            lines += [f"![{res.name}]({img})", ""]
        for note in res.notes:
            lines.append(f"* {note}")
        lines.append("")
    for name, needs in unavailable.items():
        lines += [f"## {name}: not available yet", "", f"Needs {needs}.", ""]
    path = os.path.join(out_dir, "report.md")
    with open(path + ".tmp", "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines))
    os.replace(path + ".tmp", path)
    js = {"figure": figure, "scale": scale_name, "wall_s": wall, "versions": versions,
          "figures": {r.name: {"rows": [dataclasses.asdict(x) for x in r.rows], "numbers": r.numbers,
                               "images": r.images} for r in results},
          "not_available": unavailable}
    with open(os.path.join(out_dir, "results.json.tmp"), "w", encoding="utf-8") as fh:
        json.dump(js, fh, indent=1, default=float)
    os.replace(os.path.join(out_dir, "results.json.tmp"), os.path.join(out_dir, "results.json"))
    return path


def reproduce(figure: str, scale: str = "small", out_dir=None, seed: int = 0, params=None, progress=False,
              roller_resolution=None):
    """Run ``figure`` (a figure or group name) at ``scale``; returns the report path.
    progress: say on stderr what runs (``jaxsph reproduce`` sets it unless ``--quiet``).
    roller_resolution: SPH spacings per radius of the full-model lone roller (fig4, fig8b, fig9a),
    one of ``ROLLER_FRICTION``'s keys, replacing the scale's (2 small, 3 paper); the contact
    friction zeta follows it (``ROLLER_FRICTION``).

    params: optional path of a ``jaxsph sweep`` config (kind = "rollers") whose [params]
    replace the Table II defaults of the reduced roller runs (e.g. the effective values of
    ``calibrate/sweep_rollers_hydro.toml``); the report states them. ConfigError for an
    unknown name or scale, a params file that is not a rollers sweep config, and for a
    single figure that is not available.
    """
    names = resolve(figure)
    if not (isinstance(seed, int) and 0 <= seed < 2**32):
        raise ConfigError(f"--seed {seed!r}: out of range; allowed: integers 0 ... 2^32 - 1")
    if scale not in SCALES:
        raise ConfigError(f"--scale: {scale!r} unknown; allowed: {', '.join(SCALES)}")
    sc = SCALES[scale]
    if roller_resolution is not None:
        if isinstance(roller_resolution, bool) or roller_resolution not in ROLLER_FRICTION:
            raise ConfigError(f"--roller-resolution {roller_resolution!r}: allowed: "
                              f"{', '.join(map(str, ROLLER_FRICTION))} SPH spacings per roller radius (the "
                              "resolutions with a fitted contact friction)")
        sc = dataclasses.replace(sc, roller_n_radius=int(roller_resolution))
    if len(names) == 1 and names[0] in UNAVAILABLE:
        raise ConfigError(f"{names[0]}: not available yet: needs {UNAVAILABLE[names[0]]}")
    out_dir = out_dir or os.path.join("reproduce_out", figure.replace(",", "_"))
    os.makedirs(out_dir, exist_ok=True)
    roller_params = None
    if params is not None:
        from jaxsph import sweep

        roller_params = sweep.load_config(params)
        if roller_params.kind != "rollers":
            raise ConfigError(f"--params {params}: model.kind is {roller_params.kind!r}; the override is for "
                              "the reduced rollers (kind = \"rollers\")")
    runs = Runs(sc, seed=seed, roller_params=roller_params, params_source=str(params or ""),
                progress=progress)
    t0 = time.perf_counter()
    results, missing = [], {}
    for name in names:
        if name in UNAVAILABLE:
            missing[name] = UNAVAILABLE[name]
            continue
        runs.say(f"{name} ({scale} scale)")
        results.append(RUNNERS[name](runs, out_dir))
    return write_report(out_dir, figure, scale, results, missing, time.perf_counter() - t0, scale=sc)


# ============================================================================ CLI
def add_arguments(parser):
    parser.add_argument("figure", help=f"figure ({', '.join(FIGURES)}), group ({', '.join(GROUPS)}) or a "
                                       "comma-separated list (fig7,fig10,fig11)")
    parser.add_argument("--scale", default="small", help="small (default; minutes) or paper (paper's counts; hours)")
    parser.add_argument("--out", default=None, help="output directory (default: reproduce_out/FIGURE)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (initial positions and moments)")
    parser.add_argument("--params", default=None, metavar="SWEEP.toml",
                        help="take the reduced rollers' [params] from a jaxsph sweep config (e.g. "
                             "calibrate/sweep_rollers_hydro.toml) instead of Table II; the report states them")
    parser.add_argument("--roller-resolution", type=int, default=None, metavar="N",
                        help="SPH spacings per radius of the full-model roller (fig4, fig8, fig9): "
                             f"{', '.join(map(str, ROLLER_FRICTION))}; default: the scale's (2 small, 3 paper); "
                             "the contact friction follows it (ROLLER_FRICTION)")
    parser.add_argument("--quiet", action="store_true", help="do not say on stderr what runs")


def main(args) -> int:
    path = reproduce(args.figure, args.scale, args.out, args.seed, params=args.params, progress=not args.quiet,
                     roller_resolution=args.roller_resolution)
    print(f"jaxsph reproduce {args.figure}: wrote {path}")
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("| ") and "quantity" not in line:
                print("  " + line.rstrip())
    return 0
