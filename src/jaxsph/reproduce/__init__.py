"""``jaxsph reproduce FIGURE``: run a figure's case of the paper and report ours beside theirs.

    jaxsph reproduce fig7 [--scale small|paper] [--out DIR] [--seed N] [--params SWEEP.toml]
    jaxsph reproduce rollers            # a group: fig4 ... fig11 (spinners: fig2 fig3)
    jaxsph reproduce all

Writes ``DIR/report.md`` (one section per figure: what was run, a table with the paper's
value, ours, the model that produced ours and whether the stated criterion is met, and the
PNG plots next to it) and ``DIR/results.json`` (the same numbers). Default DIR:
``out/<FIGURE>`` in the current folder. Paper: Wang, Canic, Kokot, Snezhko & Aranson, Phys. Rev. Fluids
4, 013701 (2019).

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

Models. The reduced (drag-equivalent) model is :mod:`jaxsph.reduced` with Table I/II particles
in water (bulk Stokes drags, alpha_s = 0.3 as an input); with these values it does not show the
gas -> flock -> vortex order, and the report says so where the numbers disagree: no result is
tuned to match. It has no fluid: fig6, fig8a's fluid profile and fig9b/c draw the wall Stokes
flow of its vortex's rollers (``flow``, ``MODEL_WALL_FLOW``). The full model (fig4, fig8b,
fig9a) is the lone roller of ``scenes.roller_cases.single_roller`` at a nondimensional drive
(Lambda = m B0/(I w^2) = 2, w tau = 4) at which a lone roller rolls, not the paper's 60 um
sphere at 40 Hz (Lambda = 136, w tau = 0.54, where the moment only rocks), with the stated
contact friction and fluid setting ``FULL_ROLLER_SETTING`` (``scenes.presets.FullRollerSetting``);
fig8b repeats it at each (w tau, Lambda) of ``FIG8_DRIVES`` and also reports the smooth sphere.

Settings (``settings``): flocking 35 Hz / 50 Oe and vortex 40 Hz / 50 Oe are the paper's, the
gas 20 Hz / 50 Oe is ours (``ROLLER_PHASES``). fig2 runs both phases at the stated spinner
setting ``FIG2_SPINNER_SETTING`` (``scenes.presets.SpinnerSetting``); fig3 keeps Table I.
``--params SWEEP.toml`` replaces the reduced rollers' Table II values by the [params] of a
``jaxsph sweep`` config and, if it has a ``[phases]`` table, their (f, H0):
``--params calibrate/sweep_rollers_heading.toml`` (gas 30, flock 40, vortex 60 Hz at 50 Oe) is
the stated setting at which the reduced rollers show the three phases. ``--roller-resolution N``
(2, 3 or 4) runs the full-model roller at N SPH spacings per radius with the contact friction
set at that resolution (``ROLLER_FRICTION``).

Scales (``SCALES``): ``small`` (48 rollers over 800 periods, 48 spinners over 100 periods; the
full-model roller at 2 spacings per radius over 3 periods; minutes on 2 cores) and ``paper``
(220 rollers over 2000 periods, 540 spinners over 2000 periods, the paper's counts; the
full-model roller at 3 spacings per radius over 10 periods, the first 5 left out of its means;
hours). Each run is made once per invocation and shared by the figures that use it (``Runs``).

Modules: ``settings`` (phases, presets, scales, names), ``runs`` (``Runs``, ``ReducedRun``, ``RollerRun``), ``flow`` (the wall
Stokes flow of the reduced vortex), ``figures`` (``fig2`` ... ``fig11``), ``plots`` (PNGs),
``report`` (report.md, results.json).
"""

from __future__ import annotations

import dataclasses
import os
import time

from jaxsph import sweep
from jaxsph.errors import ConfigError
from jaxsph.reproduce.figures import (RUNNERS, SYNC_CRITERIA, _slip_caveats, eye_spectrum, fig2, fig3, fig4, fig5,
                                      fig6, fig7, fig8, fig9, fig10, fig11)
from jaxsph.reproduce.flow import flow_note, roller_stats, vortex_flow
from jaxsph.reproduce.report import write_report
from jaxsph.reproduce.runs import ReducedRun, RollerRun, Runs, describe, describe_roller
from jaxsph.reproduce.settings import (FIG2_SPINNER_SETTING, FIG8_DRIVES, FIGURES, FLOW_HEIGHT, FLOW_PROFILE_FRAMES,
                                       FULL_ROLLER_SETTING, GROUPS, MODEL_FULL, MODEL_REDUCED, MODEL_WALL_FLOW,
                                       PAIR_APPROACH_WARN, ROLLER_FRICTION, ROLLER_PHASES, SCALES, SPINNER_PHASES,
                                       FigureResult, Row, Scale, resolve, verdict)

__all__ = ["FIG2_SPINNER_SETTING", "FIG8_DRIVES", "FIGURES", "FLOW_HEIGHT", "FLOW_PROFILE_FRAMES",
           "FULL_ROLLER_SETTING", "FigureResult", "GROUPS", "MODEL_FULL", "MODEL_REDUCED", "MODEL_WALL_FLOW",
           "PAIR_APPROACH_WARN", "ROLLER_FRICTION", "ROLLER_PHASES", "RUNNERS", "ReducedRun", "RollerRun", "Row", "Runs", "SCALES",
           "SPINNER_PHASES", "SYNC_CRITERIA", "Scale", "add_arguments", "describe", "describe_roller",
           "eye_spectrum", "fig10", "fig11", "fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9",
           "flow_note", "main", "reproduce", "resolve", "roller_stats", "verdict", "vortex_flow", "write_report"]


def reproduce(figure: str, scale: str = "small", out_dir=None, seed: int = 0, params=None, progress=False,
              roller_resolution=None):
    """Run ``figure`` (a figure or group name) at ``scale``; returns the report path.
    progress: say on stderr what runs (``jaxsph reproduce`` sets it unless ``--quiet``).
    roller_resolution: SPH spacings per radius of the full-model lone roller (fig4, fig8b, fig9a),
    one of ``ROLLER_FRICTION``'s keys, replacing the scale's (2 small, 3 paper); the contact
    friction zeta follows it (``ROLLER_FRICTION``).

    params: optional path of a ``jaxsph sweep`` config (kind = "rollers") whose [params]
    replace the Table II defaults of the reduced roller runs (e.g. the effective values of
    ``calibrate/sweep_rollers_heading.toml``); the report states them. ConfigError for an
    unknown name or scale and for a params file that is not a rollers sweep config.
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
    out_dir = out_dir or default_output(figure)
    os.makedirs(out_dir, exist_ok=True)
    roller_params = None
    if params is not None:
        roller_params = sweep.load_config(params)
        if roller_params.kind != "rollers":
            raise ConfigError(f"--params {params}: model.kind is {roller_params.kind!r}; the override is for "
                              "the reduced rollers (kind = \"rollers\")")
    runs = Runs(sc, seed=seed, roller_params=roller_params, params_source=str(params or ""),
                progress=progress)
    t0 = time.perf_counter()
    results = []
    for name in names:
        runs.say(f"{name} ({scale} scale)")
        results.append(RUNNERS[name](runs, out_dir))
    return write_report(out_dir, figure, scale, results, time.perf_counter() - t0, scale=sc)


def default_output(figure: str) -> str:
    """``out/<FIGURE>`` in the current folder (the command reads no file to put it beside)."""
    return os.path.join("out", figure.replace(",", "_"))


def add_arguments(parser):
    """Arguments of ``jaxsph reproduce`` (``--quiet``: do not say on stderr what runs)."""
    parser.add_argument("figure", help=f"figure ({', '.join(FIGURES)}), group ({', '.join(GROUPS)}) or a "
                                       "comma-separated list (fig7,fig10,fig11)")
    parser.add_argument("--scale", default="small", help="small (default; minutes) or paper (paper's counts; hours)")
    parser.add_argument("--out", default=None, help="output directory (default: out/FIGURE in the current folder)")
    parser.add_argument("--seed", type=int, default=0, help="scene seed (initial positions and moments)")
    parser.add_argument("--params", default=None, metavar="SWEEP.toml",
                        help="take the reduced rollers' [params] from a jaxsph sweep config (e.g. "
                             "calibrate/sweep_rollers_heading.toml) instead of Table II; the report states them")
    parser.add_argument("--roller-resolution", type=int, default=None, metavar="N",
                        help="SPH spacings per radius of the full-model roller (fig4, fig8, fig9): "
                             f"{', '.join(map(str, ROLLER_FRICTION))}; default: the scale's (2 small, 3 paper); "
                             "the contact friction follows it (ROLLER_FRICTION)")
    parser.add_argument("--dry-run", action="store_true",
                        help="check the arguments and print what would run (figures, scale, sizes); run nothing")


def _checked(args):
    """The arguments checked before anything runs or is written: (figure names, Scale, params)."""
    names = resolve(args.figure)
    if args.scale not in SCALES:
        raise ConfigError(f"--scale: {args.scale!r} unknown; allowed: {', '.join(SCALES)}")
    if not (0 <= args.seed < 2**32):
        raise ConfigError(f"--seed {args.seed!r}: out of range; allowed: integers 0 ... 2^32 - 1")
    if args.roller_resolution is not None and args.roller_resolution not in ROLLER_FRICTION:
        raise ConfigError(f"--roller-resolution {args.roller_resolution!r}: allowed: "
                          f"{', '.join(map(str, ROLLER_FRICTION))}")
    params = None
    if args.params is not None:
        params = sweep.load_config(args.params)
        if params.kind != "rollers":
            raise ConfigError(f"--params {args.params}: model.kind is {params.kind!r}; the override is for the "
                              "reduced rollers (kind = \"rollers\")")
    return names, SCALES[args.scale], params


def main(args) -> int:
    """``jaxsph reproduce``: run, write the report, print its table rows."""
    names, sc, params = _checked(args)
    if args.dry_run:
        n_radius = args.roller_resolution or sc.roller_n_radius
        print(f"jaxsph reproduce {args.figure}: would run {', '.join(names)} at the {args.scale} scale, seed "
              f"{args.seed}, into {args.out or default_output(args.figure)}")
        print(f"  reduced rollers: {sc.rollers_n} over {sc.rollers_periods} periods ({sc.steps_per_period} steps "
              f"each); spinners: {sc.spinners_n} over {sc.spinners_periods} periods; full-model roller: "
              f"{n_radius} SPH spacings per radius over {sc.roller_periods:g} periods")
        if params is not None:
            print(f"  reduced rollers' parameters from {args.params}: {params}")
        return 0
    from jaxsph import resources

    resources.check_output_folder(args.out or default_output(args.figure))
    progress = not getattr(args, "quiet", False)
    path = reproduce(args.figure, args.scale, args.out, args.seed, params=args.params, progress=progress,
                     roller_resolution=args.roller_resolution)
    print(f"jaxsph reproduce {args.figure}: wrote {path}")
    with open(path, encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("| ") and "quantity" not in line:
                print("  " + line.rstrip())
    return 0
