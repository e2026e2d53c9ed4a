"""Bad PIV input through the CLI: exit 2, one line on stderr naming the file and the problem.

Each case writes a malformed or unusable file (from the example writers of
examples/piv/make_examples.py, then broken by hand) and runs ``jaxsph piv inspect`` (or
``piv profile`` / ``calibrate``) in-process; two cases run in a real process.
"""

import importlib.util
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from jaxsph import cli

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("piv_examples", ROOT / "examples" / "piv" / "make_examples.py")
EX = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(EX)
PX = ["--m-per-px", "12.5e-6", "--dt-frame", "0.05"]


def _openpiv(d, name="f.txt", k=0, **mod):
    f = EX.vortex()
    f.update(mod)
    EX.write_openpiv(d / name, f, k)
    return d / name


def truncated(d):
    p = _openpiv(d)
    text = p.read_text()
    p.write_text(text[: len(text) - 20])  # cut inside the last row
    return [str(p)] + PX, p.name, "truncated"


def wrong_columns(d):
    p = d / "three.txt"
    np.savetxt(p, np.ones((12, 3)), delimiter="\t", header="x\ty\tu")
    return [str(p), "--format", "openpiv"] + PX, p.name, "3 columns; OpenPIV writes 6"


def all_invalid(d):
    f = EX.vortex()
    return [str(_openpiv(d, mask=np.ones_like(f["mask"])))] + PX, "f.txt", "no valid vector"


def grids_differ(d):
    _openpiv(d, "exp1.txt")
    f = EX.vortex()
    g = {k: (v[..., :-1] if k != "X" and k != "Y" else v[:, :-1]) for k, v in f.items()}
    EX.write_openpiv(d / "exp2.txt", g, 0)
    return [str(d / "exp*.txt")] + PX, "exp2.txt", "differs from that of"


def times_not_increasing(d):
    p = d / "zones.dat"
    EX.write_tecplot(p, EX.vortex(), times=[0.0, 0.1, 0.05])
    return [str(p)], p.name, "frame times do not increase"


def px_without_scale(d):
    return [str(_openpiv(d))], "f.txt", "unit in px needs m_per_px"


def nan_coordinates(d):
    f = EX.vortex()
    X = f["X"].astype(float).copy()
    X[3, 4] = np.nan
    return [str(_openpiv(d, X=X))] + PX, "f.txt", "non-finite (NaN or inf) x or y"


def empty_glob(d):
    return [str(d / "none_*.txt")], "none_*.txt", "no file matches"


def mat_without_velocity(d):
    p = d / "novel.mat"
    scipy.io.savemat(p, {"x": np.ones((3, 4)), "y": np.ones((3, 4)), "snr": np.ones((3, 4))})
    return [str(p)], p.name, "no velocity variable"


def corrupt_mat(d):
    p = d / "corrupt.mat"
    p.write_bytes(b"MATLAB 5.0 MAT-file" + bytes(range(256)) * 3)
    return [str(p)], p.name, "not a readable MATLAB .mat file"


def bad_vector_type(d):
    p = d / "old_pivlab.txt"  # old PIVlab: vorticity in the fifth column, read as the vector type
    f = EX.vortex()
    rows = [f"{x},{y},{u},{v},{0.37}" for x, y, u, v in zip(f["X"].ravel(), f["Y"].ravel(), f["U"][0].ravel(),
                                                          f["V"][0].ravel())]
    p.write_text("\n".join(rows) + "\n")
    return [str(p), "--length-unit", "px", "--velocity-unit", "px/frame"] + PX, p.name, "vector type"


def davis_count_mismatch(d):
    p = d / "B00001.txt"
    EX.write_davis_txt(p, EX.vortex())
    p.write_text("\n".join(p.read_text().splitlines()[:-16]) + "\n")  # a row of vectors lost
    return [str(p)], p.name, "the #DaVis header says"


def tecplot_truncated(d):
    p = d / "cut.dat"
    EX.write_tecplot(p, EX.vortex(), frames=[0])
    p.write_text("\n".join(p.read_text().splitlines()[:-5]) + "\n")
    return [str(p)], p.name, "truncated file?"


def unknown_unit(d):
    p = d / "furlong.csv"
    p.write_text("x [furlong],y [furlong],u [m/s],v [m/s]\n0,0,1,1\n1,0,1,1\n0,1,1,1\n1,1,1,1\n")
    return [str(p)], p.name, "unknown length unit 'furlong'"


def irregular_grid(d):
    f = EX.vortex()
    X = f["X"].astype(float).copy()
    X[:, -1] += 9.0
    return [str(_openpiv(d, X=X))] + PX, "f.txt", "regular grid"


def empty_stage(d):
    p = d / "orig.mat"
    EX.write_pivlab_mat(p, EX.vortex(), stages=("original",))
    return [str(p), "--stage", "smoothed"], p.name, "stage 'smoothed' holds no data"


def mixed_formats(d):
    a = _openpiv(d, "a.txt")
    b = d / "b.txt"
    EX.write_davis_txt(b, EX.vortex())
    return [str(a), str(b)] + PX, "a.txt", "different formats"


def duplicate_points(d):
    p = _openpiv(d)
    lines = p.read_text().splitlines()
    lines[2] = lines[1]
    p.write_text("\n".join(lines) + "\n")
    return [str(p)] + PX, p.name, "duplicate (x, y)"


def binary_as_text(d):
    p = d / "image.txt"
    p.write_bytes(bytes(range(128, 256)) * 8)
    return [str(p)], p.name, "not a text file"


def directory(d):
    (d / "frames.txt").mkdir()
    return [str(d / "frames.txt")], "frames.txt", "not a file"


def missing_v(d):
    p = d / "nov.csv"
    p.write_text("x [mm],y [mm],u [m/s],w [m/s]\n0,0,1,1\n1,0,1,1\n")
    return [str(p)], p.name, "missing column(s) v"


def matpiv_no_units(d):
    p = d / "matpiv.mat"
    EX.write_matpiv(p, EX.vortex())
    return [str(p)], p.name, "does not state units"


def text_in_a_cell(d):
    p = d / "text_cell.mat"
    c = np.empty((1, 1), dtype=object)
    c[0, 0] = "not a matrix"
    scipy.io.savemat(p, {"x": c, "y": c, "u_original": c, "v_original": c, "units": "[m] respectively [m/s]"})
    return [str(p)], p.name, "not readable as a mat file"


CASES = [text_in_a_cell, truncated, wrong_columns, all_invalid, grids_differ, times_not_increasing, px_without_scale,
         nan_coordinates, empty_glob, mat_without_velocity, corrupt_mat, bad_vector_type, davis_count_mismatch,
         tecplot_truncated, unknown_unit, irregular_grid, empty_stage, mixed_formats, duplicate_points,
         binary_as_text, directory, missing_v, matpiv_no_units]


def assert_one_line(capsys, rc, culprit, needle, command="piv"):
    out = capsys.readouterr()
    err = out.err.strip()
    assert rc == 2, (rc, out.err)
    assert "\n" not in err and "Traceback" not in err, err
    assert err.startswith(f"jaxsph {command}: error: "), err
    assert culprit in err and needle in err, err


@pytest.mark.parametrize("case", CASES, ids=[c.__name__ for c in CASES])
def test_bad_piv_input_is_a_one_line_error(tmp_path, capsys, case):
    argv, culprit, needle = case(tmp_path)
    rc = cli.main(["piv", "inspect"] + argv)
    assert_one_line(capsys, rc, culprit, needle)


def test_vc7_without_lvpyio_through_the_cli(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "lvpyio", None)
    p = tmp_path / "B00001.vc7"
    p.write_bytes(b"\x00" * 64)
    assert_one_line(capsys, cli.main(["piv", "inspect", str(p)]), p.name, "pip install jaxsph[davis]")


def test_profile_of_a_field_without_rotation(tmp_path, capsys):
    f = EX.vortex()
    f["U"] = np.full_like(f["U"], 3.0)  # uniform flow: no vortex
    f["V"] = np.full_like(f["V"], -1.0)
    p = _openpiv(tmp_path, U=f["U"], V=f["V"])
    rc = cli.main(["piv", "profile", str(p), "--out", str(tmp_path / "prof.csv")] + PX)
    assert_one_line(capsys, rc, p.name, "no vortex found")
    assert not (tmp_path / "prof.csv").exists()  # nothing half-written


CAMPAIGN = """
[model]
n = 4
[data]
{data}
[params.alpha_s]
init = 0.4
transform = "bounded"
lower = 0.01
upper = 1.0
"""


@pytest.mark.parametrize("data,culprit,needle", [
    ('kind = "field"\npath = "piv/exp_*.txt"', "data.path", "no file matches"),
    ('kind = "field"\npath = "uniform.txt"\nm_per_px = 12.5e-6\ndt_frame = 0.05', "uniform.txt", "no vortex found"),
    ('kind = "field"\npath = "uniform.txt"\nm_per_px = 12.5e-6\ndt_frame = 0.05\ncentre = [1, 2, 3]',
     "data.centre", "must be [x, y]"),
    ('kind = "field"\npath = "uniform.txt"\nm_per_px = 12.5e-6\ndt_frame = 0.05\ncentre = [5000, 20]',
     "uniform.txt", "outside the field"),
    ('kind = "profile"\npath = "uniform.txt"\ny_axis = "down"', "data.y_axis", "only for kind = 'field'"),
    ('kind = "field"\npath = []', "data.path", "non-empty array"),
    ('kind = "field"\npath = "uniform.txt"\ndt_frame = 0.05\nfps = 20.0', "data.dt_frame", "give one of them"),
], ids=["empty glob", "no rotation", "centre of 3", "centre outside", "field key for a profile", "empty list",
        "dt_frame and fps"])
def test_bad_piv_campaign_is_a_one_line_error(tmp_path, capsys, data, culprit, needle):
    f = EX.vortex()
    _openpiv(tmp_path, "uniform.txt", U=np.full_like(f["U"], 3.0), V=np.full_like(f["V"], -1.0))
    toml = tmp_path / "c.toml"
    toml.write_text(textwrap.dedent(CAMPAIGN).format(data=data))
    rc = cli.main(["calibrate", str(toml), "--out", str(tmp_path / "out"), "--no-progress"])
    assert_one_line(capsys, rc, culprit, needle, command="calibrate")


def test_bad_piv_input_in_a_real_process(tmp_path):
    for case in (truncated, empty_glob):
        argv, culprit, needle = case(tmp_path)
        r = subprocess.run([sys.executable, "-m", "jaxsph.cli", "piv", "inspect"] + argv, capture_output=True,
                           text=True, timeout=120)
        err = r.stderr.strip()
        assert r.returncode == 2 and "\n" not in err and culprit in err and needle in err, r.stderr


def test_profile_into_a_missing_folder(tmp_path, capsys):
    p = _openpiv(tmp_path)
    rc = cli.main(["piv", "profile", str(p), "--out", str(tmp_path / "no" / "prof.csv")] + PX)
    assert_one_line(capsys, rc, "--out", "does not exist")
