"""Settings of ``jaxsph reproduce``: the phases' (f, H0), the stated model settings, scales, figure names.

Paper: Wang, Canic, Kokot, Snezhko & Aranson, Phys. Rev. Fluids 4, 013701 (2019).
"""

from __future__ import annotations

import dataclasses
import math

from jaxsph.errors import ConfigError
from jaxsph.scenes.presets import FullRollerSetting, SpinnerSetting

# (f [Hz], H0 [Oe]) of each phase: the paper's flocking and vortex settings; the paper gives no gas
# setting (only that it turns into flocking as f rises), 20 Hz / 50 Oe is ours
ROLLER_PHASES = {"gas": (20.0, 50.0), "flock": (35.0, 50.0), "vortex": (40.0, 50.0)}
SPINNER_PHASES = {"spinners": (50.0, 25.0), "wires": (150.0, 25.0)}

# fig2's reduced spinners (both phases), a stated setting outside Table I (scenes.presets.SpinnerSetting);
# fig3 keeps the Table I defaults
FIG2_SPINNER_SETTING = SpinnerSetting()
# the full-model lone roller of fig4, fig8b and fig9a (scenes.presets.FullRollerSetting)
FULL_ROLLER_SETTING = FullRollerSetting()
# fig8b's drives (w tau, Lambda): a 3x span of w tau, as the paper's 20-60 Hz; Lambda = 4 at w tau = 3,
# where Lambda = 2 loses the field (Lambda w tau = 12, as at w tau = 6)
FIG8_DRIVES = ((3.0, 4.0), (4.0, 2.0), (6.0, 2.0), (9.0, 2.0))
# contact friction zeta per resolution of the full-model roller (SPH spacings per radius,
# ``--roller-resolution``), each set for a slip of 0.275 at that resolution with the lid at 5 a; 2
# spacings (the small scale's smoke run) keeps the 3-spacing value
ROLLER_FRICTION = {2: 0.94, 3: 0.94, 4: 1.24}

MODEL_REDUCED = "reduced (drag-equivalent, jaxsph.reduced)"
MODEL_FULL = "full SPH model (scenes.roller_cases.single_roller, nondimensional drive)"
MODEL_WALL_FLOW = ("reduced + wall Stokes flow (jaxsph.colloids.wall_flow: each roller a point force 6 pi mu a v and torque "
                   "8 pi mu a^3 Omega with Blake's wall images; not the SPH field)")
FLOW_HEIGHT = 3.0  # maps and the fluid profile at this height above the wall, in radii (the rollers' tops are at 2)
FLOW_PROFILE_FRAMES = 20  # frames of the second half the fluid profile is averaged over
PAIR_APPROACH_WARN = 3.0  # radii: closer than this in the window, the pair cell's rollers interact


@dataclasses.dataclass(frozen=True)
class Scale:
    """Sizes of one ``--scale``: reduced rollers and spinners (count, field periods, steps per period,
    recorded frames) and the full-model lone roller (SPH spacings per radius, periods, spin-up)."""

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

FIGURES = ("fig2", "fig3", "fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10", "fig11")
GROUPS = {
    "spinners": ("fig2", "fig3"),
    "rollers": ("fig4", "fig5", "fig6", "fig7", "fig8", "fig9", "fig10", "fig11"),
    "all": FIGURES,
}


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
    """A figure's section of the report: table rows, PNG names (in the output folder), notes and
    the numbers written to results.json."""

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


def verdict(run, ok: bool, criterion: str) -> str:
    """'met' / 'NOT met' with the criterion; a run that went unstable never meets it."""
    if run.unstable_at is not None:
        return f"NOT met (run unstable in period {run.unstable_at}; {criterion})"
    return ("met" if ok else "NOT met") + f" ({criterion})"


def second_half(k):
    """Slice of the second half of k frames (the analysed part of a run)."""
    return slice(k // 2, None)


def spin_threshold(f):
    """A particle spins when its period-mean |spin| exceeds 1 % of 2 pi f [rad/s]."""
    return 0.01 * 2 * math.pi * f
