"""Calibrating from PIV exports: one synthetic field written in every format, each calibrated.

The field: a tiny reduced-rollers run at alpha_s = 0.3, kernel-averaged onto a 0.2 mm PIV
grid (``observe.grid_average``), one frame, nodes with no roller near masked. It is placed in
an image (pixel scale 12.5 um/px, 0.05 s between frames, the centre of mass at a known
pixel) and written by the writers of examples/piv/make_examples.py in each tool's layout and
convention (PIVlab's y down, OpenPIV's px and px/frame, DaVis's mm and m/s, ...), with 17
significant digits where the format is text. Each file is calibrated through ``jaxsph
calibrate`` in-process (a tiny campaign: 12 rollers, one window of one field period, three
Adam steps for alpha_s from 0.42) with the centre given in the file's own coordinates. Pass
criterion: every format's fitted alpha_s equals the OpenPIV one within 1e-3 relative, and its
step from the start within 1 % (the fields agree to ~1e-15, so any reader that misplaces,
misorients, misscales or misvalidates a vector changes the fit far more). All formats: a slow
test (~13 calibrations); the default suite calibrates two and compares the data vectors every
format gives the fit.
"""

import importlib.util
import textwrap
from pathlib import Path

import h5py
import numpy as np
import pytest

from jaxsph import cli, reduced
from jaxsph.analysis import observe

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("piv_examples", ROOT / "examples" / "piv" / "make_examples.py")
EX = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(EX)

# n_sub = 36 resolves the rotation at 40 Hz, 50 Oe and 10 steps a period (reduced.required_n_sub); the
# campaign would raise a smaller value to it, and the data are made with the same model
MODEL = dict(n=12, disc_radius=1.2e-3, seed=0, steps_per_period=10, n_sub=36)
CENTRE_PX = (104.0, 88.0)  # the colloids' centre of mass in the image (y up) [px]


def model_field():
    """The example dict (px, px/frame, y up) of one model frame about its centre of mass."""
    s0, p, st = reduced.rollers_scene(MODEL["n"], disc_radius=MODEL["disc_radius"], seed=0, alpha_s=0.3,
                                      steps_per_period=MODEL["steps_per_period"], n_sub=MODEL["n_sub"],
                                      n_periods=1, record_every=MODEL["steps_per_period"])
    _, traj = reduced.simulate_jit(s0, p, st)
    r, v = np.asarray(traj.r[-1], float), np.asarray(traj.v[-1], float)
    x_px = EX.STEP / 2 + EX.STEP * np.arange(EX.NX)
    y_px = EX.STEP / 2 + EX.STEP * np.arange(EX.NY)
    gx = (x_px - CENTRE_PX[0]) * EX.M_PER_PX
    gy = (y_px - CENTRE_PX[1]) * EX.M_PER_PX
    u, vv, w = (np.asarray(a, float) for a in observe.grid_average(r - r.mean(0), v, gx, gy, 2e-4))
    X, Y = np.meshgrid(x_px, y_px)
    to_px = EX.DT / EX.M_PER_PX
    mask = (w < 0.05).astype(int)[None]
    U, V = np.where(mask == 1, 0.0, u[None] * to_px), np.where(mask == 1, 0.0, vv[None] * to_px)
    return {"X": X, "Y": Y, "U": U, "V": V, "flags": np.zeros_like(mask), "mask": mask}


CAMPAIGN = """
name = "piv_twin"
[model]
n = {n}
disc_radius = {disc_radius}
seed = {seed}
steps_per_period = {steps_per_period}
n_sub = {n_sub}
[windows]
starts = "seeds"
spinup_periods = 0
n_windows = 1
relax_periods = 0
observe_periods = 1
checkpoint = false
[data]
kind = "field"
{data}
[observable]
width = 3e-4
frames_per_period = 1
[fit]
method = "adam"
steps = 3
learning_rate = 0.02
gtol = 1e-12
[params.alpha_s]
init = 0.42
transform = "bounded"
lower = 0.01
upper = 1.0
"""

PX = 'm_per_px = 12.5e-6\ndt_frame = 0.05'
CX, CY = CENTRE_PX
CY_DOWN = EX.H_PX - CY  # the same point in image coordinates (y down)
MM = EX.M_PER_PX * 1e3


def _formats(f, d):
    """{name: [data] lines} after writing the field in each format into folder d."""
    hi = "%.17g"
    EX.write_openpiv(d / "openpiv_exp1.txt", f, fmt="%.17e")
    EX.write_openpiv(d / "openpiv_old.txt", f, old=True, fmt="%.17e")
    EX.write_pivlab_ascii(d / "pivlab.txt", f, fmt=hi)
    EX.write_pivlab_ascii(d / "pivlab_px.txt", f, calibrated=False, header=False, info=False,
                          derivatives=False, fmt=hi)
    EX.write_pivlab_mat(d / "pivlab_all.mat", f)
    EX.write_pivlab_mat(d / "pivlab_current.mat", f, current_frame=0)
    EX.write_pivlab_session(d / "pivlab_session.mat", f)
    EX.write_matpiv(d / "matpiv.mat", f)
    EX.write_matpiv(d / "matpiv73.mat", f, v73=True)
    EX.write_davis_txt(d / "davis.txt", f, fmt=hi)
    EX.write_davis_csv(d / "davis10.csv", f, fmt=hi)
    EX.write_tecplot(d / "davis.dat", f, fmt=hi)
    down_m = f"centre = [{CX * EX.M_PER_PX!r}, {CY_DOWN * EX.M_PER_PX!r}]"
    up_m = f"centre = [{CX * EX.M_PER_PX!r}, {CY * EX.M_PER_PX!r}]"
    up_mm = f"centre = [{CX * MM!r}, {CY * MM!r}]"
    cases = {
        "openpiv": f'path = "openpiv_exp*.txt"\n{PX}\ncentre = [{CX}, {CY}]',
        "openpiv_old": f'path = ["openpiv_old.txt"]\n{PX}\ncentre = [{CX}, {CY}]',
        "pivlab_ascii": f'path = "pivlab.txt"\n{down_m}',
        "pivlab_ascii_px": f'path = "pivlab_px.txt"\nformat = "pivlab"\nlength_unit = "px"\n'
                           f'velocity_unit = "px/frame"\n{PX}\ncentre = [{CX}, {CY_DOWN}]',
        "pivlab_mat": f'path = "pivlab_all.mat"\n{down_m}',
        "pivlab_current": f'path = "pivlab_current.mat"\n{down_m}',
        "pivlab_session": f'path = "pivlab_session.mat"\n{down_m}',
        "matpiv": f'path = "matpiv.mat"\nlength_unit = "m"\nvelocity_unit = "m/s"\n{up_m}',
        "matpiv_v73": f'path = "matpiv73.mat"\nformat = "matpiv"\nlength_unit = "m"\nvelocity_unit = "m/s"\n{up_m}',
        "davis_txt": f'path = "davis.txt"\n{up_mm}',
        "davis_csv": f'path = "davis10.csv"\n{up_mm}',
        "tecplot": f'path = "davis.dat"\n{up_mm}',
    }
    try:
        import lvpyio  # noqa: F401  (optional: pip install jaxsph[davis])
        EX.write_vc7(d / "davis.vc7", f)
        cases["davis_vc7"] = f'path = "davis.vc7"\n{up_mm}'
    except ImportError:
        pass
    return cases


def _calibrate(tmp_path, capsys, names=None):
    """{format: fitted alpha_s} of the formats ``names`` (default: all)."""
    cases = _formats(model_field(), tmp_path)
    fitted = {}
    for name, data in cases.items():
        if names is not None and name not in names:
            continue
        toml = tmp_path / f"{name}.toml"
        toml.write_text(textwrap.dedent(CAMPAIGN).format(data=data, **MODEL))
        out = tmp_path / f"out_{name}"
        rc = cli.main(["calibrate", str(toml), "--out", str(out), "--no-progress"])
        err = capsys.readouterr().err
        assert rc == 0, (name, err)
        with h5py.File(out / "result.h5", "r") as h:
            names_ = [n.decode() if isinstance(n, bytes) else str(n) for n in h["names"][()]]
            fitted[name] = float(h["values"][()][names_.index("alpha_s")])
    ref = fitted["openpiv"]
    assert abs(ref - 0.42) > 3e-3, fitted  # the fit moved: the comparison means something
    for name, val in fitted.items():
        assert val == pytest.approx(ref, rel=1e-3), (name, fitted)
        assert val - 0.42 == pytest.approx(ref - 0.42, rel=1e-2), (name, fitted)  # and by the same step
    return fitted


def test_every_format_gives_the_campaign_the_same_data(tmp_path):
    """What the fit sees: each format's data vector, mask and grid about the centre agree
    with OpenPIV's to 1e-9 relative (the text formats carry 17 digits)."""
    from jaxsph import calibration as C

    cases = _formats(model_field(), tmp_path)
    ref = None
    for name, data in cases.items():
        toml = tmp_path / f"{name}.toml"
        toml.write_text(textwrap.dedent(CAMPAIGN).format(data=data, **MODEL))
        camp = C.load_campaign(toml)
        field = C.load_data(camp)
        target, sigma, mask = C.data_vectors(camp, field)
        got = (field.x, field.y, target, mask)
        if ref is None:
            ref = got
            assert sigma is None and 0.2 < mask.mean() < 0.9
            continue
        np.testing.assert_allclose(got[0], ref[0], rtol=0, atol=1e-12, err_msg=name)
        np.testing.assert_allclose(got[1], ref[1], rtol=0, atol=1e-12, err_msg=name)
        np.testing.assert_array_equal(got[3], ref[3], err_msg=name)
        np.testing.assert_allclose(got[2][mask], ref[2][mask], rtol=1e-9, atol=1e-15, err_msg=name)
    assert len(cases) >= 12


def test_two_formats_calibrate_to_the_same_value(tmp_path, capsys):
    """OpenPIV (px, y up, a glob) and PIVlab .mat (m, y down) through jaxsph calibrate."""
    fitted = _calibrate(tmp_path, capsys, names=("openpiv", "pivlab_mat"))
    assert len(fitted) == 2


@pytest.mark.slow
def test_every_format_calibrates_to_the_same_value(tmp_path, capsys):
    fitted = _calibrate(tmp_path, capsys)
    assert len(fitted) >= 12


@pytest.mark.parametrize("data", [
    'path = "{ex}/openpiv_exp*.txt"\nm_per_px = 12.5e-6\ndt_frame = "50 ms"',
    'path = ["{ex}/openpiv_exp1.txt", "{ex}/openpiv_exp2.txt", "{ex}/openpiv_exp3.txt"]\nm_per_px = 12.5e-6\nfps = 20.0',
    'path = "{ex}/pivlab_all_frames.mat"',
    'path = "{ex}/pivlab_all_frames.mat"\ncentre = [1.7e-3, 1.4e-3]',  # y down: 1.4 mm from the top
    'path = "{ex}/davis_tecplot_3zones.dat"\ncentre = [1.7, 1.0]',  # mm, as the file
], ids=["glob", "list", "pivlab found", "pivlab given", "tecplot given"])
def test_field_data_is_centred_on_the_vortex(tmp_path, data):
    """The examples' vortex at (1.7, 1.0) mm (y up): found or given, the campaign's grid is
    relative to it, within 0.02 mm (2 % noise) when found and exactly when given."""
    from jaxsph import calibration as C

    toml = tmp_path / "c.toml"
    body = data.format(ex=ROOT / "examples" / "piv")
    toml.write_text(textwrap.dedent(CAMPAIGN).format(data=body, **MODEL))
    field = C.load_data(C.load_campaign(toml))
    assert field.n_frames == 3
    xc, yc = field.meta["centre"]
    y_img = field.meta["y_axis"] == "down"
    np.testing.assert_allclose((xc, yc), (1.7e-3, (1.0e-3 - EX.H_PX * EX.M_PER_PX) if y_img else 1.0e-3),
                               atol=2e-5 if "centre" not in data else 1e-12)
    # the grid relative to the centre: the vortex at the origin
    i, j = np.argmin(np.abs(field.x)), np.argmin(np.abs(field.y))
    assert abs(field.x[i]) <= 0.5 * EX.STEP * EX.M_PER_PX + 2e-5 and abs(field.y[j]) <= 0.5 * EX.STEP * EX.M_PER_PX + 2e-5
    if field.times is not None:
        np.testing.assert_allclose(field.times, [0.0, 0.05, 0.1])
