"""jaxsph reproduce: one small figure end to end, name resolution, and honest refusals."""

import dataclasses
import json
import math
import os

import jax
import numpy as np
import pytest

from jaxsph import cli
from jaxsph import reduced as R
from jaxsph import reproduce as RP
from jaxsph import sweep, units
from jaxsph.errors import ConfigError
from jaxsph.scenes import presets, roller_cases
from jaxsph.validation import rollers as VR


def test_fig3_small_end_to_end_writes_report_plots_and_numbers(tmp_path, capsys):
    out = tmp_path / "fig3"
    assert cli.main(["reproduce", "fig3", "--scale", "small", "--out", str(out)]) == 0
    report = (out / "report.md").read_text()
    assert "| quantity | paper | ours | model | criterion |" in report
    assert "fluctuates around 0" in report  # the paper's value beside ours
    assert "reduced (drag-equivalent" in report  # which model produced our number
    png = out / "fig3_imbalance.png"
    assert png.is_file() and png.read_bytes()[:4] == b"\x89PNG"
    assert "![fig3](fig3_imbalance.png)" in report
    res = json.loads((out / "results.json").read_text())
    # the versions and the CPU that ran (chaotic runs differ in their digits between jax releases and CPUs)
    assert res["versions"]["jax"] == jax.__version__ and f"jax {jax.__version__}" in report
    assert res["versions"]["cpu"] and f"cpu {res['versions']['cpu']}" in report
    num = res["figures"]["fig3"]["numbers"]
    imb = np.asarray(num["I"])
    n_periods = RP.SCALES["small"].spinners_periods
    assert imb.shape == (n_periods,)
    assert np.all(np.abs(imb) <= 1.0)
    h = imb[n_periods // 2:]
    assert math.isclose(num["mean_I"], float(h.mean()), rel_tol=1e-6, abs_tol=1e-9)
    # the spinners do spin in this case (otherwise I = 0 would be trivially "around zero")
    assert num["periods_with_spinners"] > 0.5
    cap = capsys.readouterr()
    assert "wrote" in cap.out
    # progress on stderr: the figure, then its run's start and end
    said = [ln for ln in cap.err.splitlines() if ln.startswith("reproduce: ")]
    assert said[0] == "reproduce: fig3 (small scale)" and said[1].startswith("reproduce: reduced spinners"), said
    assert "done in" in said[-1], said


@pytest.mark.parametrize("argv,word", [(["reproduce", "fig12"], "fig12"), (["reproduce", "fig3", "--scale", "huge"], "--scale"),
                                       (["reproduce", "fig7", "--seed", "-1"], "--seed"),
                                       (["reproduce", "fig8", "--roller-resolution", "5"], "--roller-resolution")])
def test_bad_names_exit_2(argv, word, capsys):
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and word in err and "allowed" in err


def test_roller_resolution_picks_the_friction_fitted_there():
    """--roller-resolution 4 runs the full-model roller at 4 spacings per radius with zeta = 1.24
    (set there); the scale's own resolution keeps 0.94; everything else is FULL_ROLLER_SETTING."""
    assert RP.FULL_ROLLER_SETTING == presets.FULL_ROLLER == presets.FullRollerSetting()
    base = RP.FULL_ROLLER_SETTING
    for n, zeta in ((3, 0.94), (4, 1.24)):
        runs = RP.Runs(dataclasses.replace(RP.SCALES["paper"], roller_n_radius=n))
        got = runs.full_roller_setting()
        assert got == base.with_wall(wall_friction=zeta)
        assert dataclasses.replace(got.wall, wall_friction=base.wall.wall_friction) == base.wall
    assert RP.Runs(RP.SCALES["small"]).full_roller_setting() == base


def test_full_roller_setting_caps_the_friction_and_rolls_the_pair_along_lanes_apart():
    """FULL_ROLLER_SETTING's scene: contact friction whose load factor is capped at 1 (the rest
    load), the pressure closure on, the fluid volume held with a background pressure of 0.65 % rho0 c0^2, the moments tilted towards +x and -x (heading 0: rolling along x), the two rollers'
    lanes box_y = 5 a apart, so straight tracks never come closer than 5 a (at the scene default
    heading 30 deg the periodic lanes pass 1.33 a apart); the paper scale leaves 5 of its 10
    periods out of the means."""
    sc = roller_cases.single_roller(n_radius=2, **RP.FULL_ROLLER_SETTING.kwargs())
    assert float(sc.ext.wall.friction_load_max) == 1.0 and sc.static.pressure_closure is True
    assert sc.static.conserve_volume is True  # the volume held, the background pressure stated instead
    np.testing.assert_allclose(float(sc.params.p_background), 0.0065 * float(sc.params.rho0 * sc.params.c0**2),
                               rtol=1e-6)
    np.testing.assert_allclose(float(sc.ext.wall.friction), 0.94, rtol=1e-6)
    m = np.asarray(sc.bodies.moment_body)
    assert abs(m[0, 1]) < 1e-6 * abs(m[0, 0]) and m[0, 0] * m[1, 0] < 0
    R0 = np.asarray(sc.state.colloids.R, np.float64)
    np.testing.assert_allclose(abs(R0[1, 1] - R0[0, 1]), 5.0, rtol=1e-6)
    t = np.linspace(0.0, 4.0, 401)
    tracks = [R0[k] + np.outer(t, [(-1) ** k * 2.0, 0.0, 0.0]) for k in range(2)]
    approach = VR.pair_closest_approach(t, *tracks, period=1.0, radius=1.0, box=sc.static.box)
    assert min(approach) > 4.99
    paper = RP.SCALES["paper"]
    assert paper.roller_periods == 10 and paper.roller_skip_periods == 5


def test_params_file_replaces_the_roller_parameters():
    """--params: the roller phases are built from the sweep config's [params] at the phase's
    (f, H0), one n_sub for all phases (one compilation), and the report line names them."""
    cfg = sweep.load_config(HEADING_TOML)
    runs = RP.Runs(RP.SCALES["small"], roller_params=cfg, params_source=HEADING_TOML)
    s0, p, st = runs._roller_model(35.0, 50.0)
    _, p_ref, _ = R.rollers_scene(48, f=35.0, h0_oe=50.0)
    assert s0.r.shape == (48, 2) and float(p.alpha_s) == pytest.approx(cfg.alpha_s)
    assert float(p.f) == 35.0 and float(p.b0) == pytest.approx(units.oe_to_tesla(50.0))
    assert float(p.inertia) == pytest.approx(cfg.inertia_factor * float(p_ref.inertia), rel=1e-6)
    assert float(p.alpha_r) == pytest.approx(cfg.alpha_r_factor * float(p_ref.alpha_r), rel=1e-6)
    assert runs._roller_model(40.0, 50.0)[2] == st  # same static for every phase


def test_params_file_must_be_a_rollers_sweep(tmp_path, capsys):
    bad = tmp_path / "spin.toml"
    bad.write_text('[model]\nkind = "spinners"\n')
    assert cli.main(["reproduce", "fig7", "--params", str(bad), "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--params" in err and "rollers" in err
    assert cli.main(["reproduce", "fig7", "--params", str(tmp_path / "none.toml"), "--out", str(tmp_path)]) == 2


def test_groups_cover_every_figure():
    assert set(RP.GROUPS["all"]) == set(RP.FIGURES) == set(RP.RUNNERS)
    assert "reduced + wall Stokes flow" in RP.MODEL_WALL_FLOW  # not the full model's field
    assert RP.resolve("Fig7") == ("fig7",)
    assert set(RP.resolve("spinners")) <= set(RP.FIGURES)
    # a comma-separated list keeps its order and names each figure once
    assert RP.resolve("fig11, Fig7,fig11") == ("fig11", "fig7")
    assert RP.resolve("fig2,spinners") == ("fig2", "fig3")
    with pytest.raises(ConfigError, match="fig99"):
        RP.resolve("fig7,fig99")


def _verdicts(out_dir, fig):
    res = json.loads((out_dir / "results.json").read_text())
    return [r["verdict"] for r in res["figures"][fig]["rows"] if r["verdict"] and r["verdict"] != "not run"]


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="with Table II values the reduced rollers show no gas -> flock -> "
                   "vortex order (docs/notes/2026-12-24-reduced-roller-measurements.md)")
def test_fig7_rollers_show_gas_flock_vortex_small(tmp_path):
    RP.reproduce("fig7", "small", str(tmp_path))
    v = _verdicts(tmp_path, "fig7")
    assert len(v) == 3 and all(x.startswith("met") for x in v), v


HEADING_TOML = os.path.join(os.path.dirname(__file__), "..", "..", "calibrate", "sweep_rollers_heading.toml")


@pytest.fixture(scope="module")
def heading_220(tmp_path_factory):
    """fig7, fig10, fig11 of the heading setting (calibrate/sweep_rollers_heading.toml: its [phases]
    30, 40, 60 Hz at 50 Oe) with the paper's 220 rollers for 800 periods, seed 0 (~4 min on 2 cores)."""
    out = tmp_path_factory.mktemp("heading_220")
    sc = RP.Scale(rollers_n=220, rollers_periods=800, spinners_n=48, spinners_periods=100)
    runs = RP.Runs(sc, seed=0, roller_params=sweep.load_config(HEADING_TOML), params_source=HEADING_TOML)
    return {f.name: f for f in (RP.fig7(runs, str(out)), RP.fig10(runs, str(out)), RP.fig11(runs, str(out)))}


@pytest.mark.slow
def test_fig7_gas_flock_vortex_with_heading_alignment_220(heading_220):
    """All three phi_R criteria met with 220 rollers. Measured (seed 0, 800 periods): mean |phi_R| =
    0.065 / 0.140 / 0.951 (gas at 30 Hz). With 48 rollers (`reproduce fig7 --params`, small scale) the gas reads
    0.108-0.119 for seeds 0-3 (criterion < 0.1): independent random headings alone give
    E|phi_R| = 1/sqrt(pi N) = 0.081 at N = 48 (0.038 at 220), so the small scale is too close to
    its noise floor for the gas criterion; its flock (0.13-0.21) and vortex (0.81-0.91) are met."""
    res = heading_220["fig7"]
    assert all(r.verdict.startswith("met") for r in res.rows if r.verdict), [r.verdict for r in res.rows]
    assert res.numbers["gas"]["abs_phi_R"] < 0.1 and res.numbers["vortex"]["abs_phi_R"] > 0.8


@pytest.mark.slow
def test_fig11_vortex_one_locked_band_220(heading_220):
    """The vortex's stroboscopic cos(theta) is one band (measured: dense bins -0.85 ... -0.65, 400
    frames, 81 % of the rollers phase-locked)."""
    num = heading_220["fig11"].numbers["vortex"]
    assert num["frames"] == 400 and num["bands"] == 1 and num["locked_fraction"] > 0.7, num


@pytest.mark.slow
def test_fig11_gas_uncorrelated_vortex_synchronised_220(heading_220):
    """The paper's gas is uncorrelated with the field and its vortex one synchronised band: at 30 Hz
    no gas roller is phase-locked (measured 0 %; a lone roller there is chaotic), at 60 Hz most
    vortex rollers are (81 %). At 10 Hz every roller is locked."""
    num, rows = heading_220["fig11"].numbers, heading_220["fig11"].rows
    assert num["gas"]["locked_fraction"] < 0.1 and num["vortex"]["locked_fraction"] > 0.5, num
    sync = [r.verdict for r in rows if r.quantity.startswith("rollers phase-locked") and r.verdict]
    assert len(sync) == 2 and all(v.startswith("met") for v in sync), sync


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the gas and the flock of the heading setting show one stroboscopic band "
                   "like the vortex, not uniform / two bands (experiments/rollers/roller_flock_bands.py)")
def test_fig11_gas_uniform_and_flock_two_bands_220(heading_220):
    num = heading_220["fig11"].numbers
    assert num["gas"]["bands"] == 0 and num["flock"]["bands"] == 2, num


@pytest.mark.slow
def test_fig2_spinners_and_wires_small(tmp_path):
    # fig2 runs both phases at its stated setting (reproduce.FIG2_SPINNER_SETTING: 0.4e-6 emu,
    # half the bulk rotational drag, moments started along +x); measured at this scale: spinning
    # 1.00 at 50 Hz, bond order 0.81 (1.46 bonds per particle) at 150 Hz (criterion > 0.5, > 1)
    RP.reproduce("fig2", "small", str(tmp_path))
    v = _verdicts(tmp_path, "fig2")
    assert len(v) == 2 and all(x.startswith("met") for x in v), v


@pytest.mark.slow
def test_fig4_fig8b_full_model_single_roller_small(tmp_path):
    """~2 min. fig4 runs the full-model lone roller at reproduce.FULL_ROLLER_SETTING (contact
    friction zeta = 0.94, set beforehand for a slip of 0.275; pair cell; lid 5 a above the wall;
    w tau = 4; the pressure closure and the volume held with a background pressure). Measured at
    this scale (2 spacings per radius, 3 periods, window periods 2-3): straight to 0.00 % over
    3.80 radii, 1.050 turns per period, V/(w a) = 0.267 (0.299 at 3 spacings and 10 periods).
    The bound 0.4 is this resolution's; 0.35 holds at 3 spacings."""
    RP.reproduce("fig4", "small", str(tmp_path))
    res = json.loads((tmp_path / "results.json").read_text())
    assert (tmp_path / "fig4_single_roller.png").is_file()
    num = res["figures"]["fig4"]["numbers"]
    assert all(r["verdict"].startswith("met") for r in res["figures"]["fig4"]["rows"] if r["verdict"])
    assert 0.2 <= num["speed_over_w_a"] <= 0.4



def test_fig10_fig11_tiny_heading_runs_report_every_strobe_frame(tmp_path):
    """The fig10 and fig11 pipeline at a tiny size (8 rollers, 40 periods, heading setting): every
    frame of the second half (20) is a stroboscopic frame of each phase, the lock fraction is
    reported, the vortex cloud turns (rotation rate 0.42 Hz measured), and the plots are written."""
    runs = RP.Runs(RP.Scale(rollers_n=8, rollers_periods=40, spinners_n=8, spinners_periods=10), seed=0,
                   roller_params=sweep.load_config(HEADING_TOML), params_source=HEADING_TOML)
    f10, f11 = RP.fig10(runs, str(tmp_path)), RP.fig11(runs, str(tmp_path))
    assert 0.1 < f10.numbers["rotation_frequency"] < 5.0  # the 60 Hz cloud turns (measured 0.42 Hz)
    for phase in ("gas", "flock", "vortex"):
        num = f11.numbers[phase]
        assert num["frames"] == 20 and num["bands"] is not None and 0.0 <= num["locked_fraction"] <= 1.0, num
    assert (tmp_path / "fig10_eye_spectrum.png").exists() and (tmp_path / "fig11_cos_theta.png").exists()


def test_fig6_vortex_fluid_field_small(tmp_path):
    """fig6 at the small scale with the heading setting (48 rollers, 800 periods; the vortex at 60 Hz,
    measured phi_R -0.77): the rollers' wall Stokes flow 3 a above the wall turns with them (fluid
    rotational order measured +0.855; a wrong sign of the rotlet or of the mirroring for a clockwise
    vortex gives < 0), its ring-mean peak lies within the cloud (0.95 mm against a 90 % radius of
    1.04 mm), and its axisymmetric vertical flow is small against the swirl (ring-mean |w| 0.29 mm/s
    against a 8.65 mm/s peak): without inertia an azimuthal forcing drives no overturning."""
    out = tmp_path / "fig6"
    RP.reproduce("fig6", "small", str(out), params=HEADING_TOML)
    report = (out / "report.md").read_text()
    assert RP.MODEL_WALL_FLOW in report and "![fig6](fig6_vortex_flow.png)" in report
    assert (out / "fig6_vortex_flow.png").read_bytes()[:4] == b"\x89PNG"
    num = json.loads((out / "results.json").read_text())["figures"]["fig6"]["numbers"]
    assert abs(num["phi_R"]) > 0.5, num  # the run is a vortex
    assert num["order"] > 0.5, num
    assert 0.0 < num["r_peak"] <= 1.5 * num["r90"], num
    assert num["w_ring_max_abs"] < 0.1 * num["v_peak"], num
