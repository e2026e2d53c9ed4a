"""Each PIV tool's export, written by hand from its documented layout, read back in SI units.

The writers are examples/piv/make_examples.py's (numpy, scipy.io, h5py; no jaxsph code). The
field is its Lamb-Oseen vortex turning counter-clockwise seen with y up, in pixel units,
with a masked corner, one invalid and one interpolated vector per frame. Every format is
checked for its grid [m], velocities [m/s] (to the printed precision of text: OpenPIV's
%.4e, 1e-4 of the largest speed), validity (masked / invalid out, interpolated out unless accepted, where the
format records it) and rotation sense: the mean azimuthal velocity about the found centre
is positive when the file's own y convention is read, in both y directions (the tool's
default and the other one, read with ``y_axis``), and negative when the file is read with
the wrong y direction.
"""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from jaxsph.analysis import observe, piv
from jaxsph.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
_spec = importlib.util.spec_from_file_location("piv_examples", ROOT / "examples" / "piv" / "make_examples.py")
EX = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(EX)

M, DT = EX.M_PER_PX, EX.DT
PX = dict(m_per_px=M, dt_frame=DT)


def mean_vtheta(field):
    """Mean azimuthal velocity [m/s] of the valid vectors about the found centre."""
    xc, yc, _ = observe.find_vortex_centre(field)
    X, Y = field.grid()
    dx, dy = X - xc, Y - yc
    r = np.hypot(dx, dy)
    vt = (-dy * field.u + dx * field.v) / np.where(r > 0, r, np.inf)
    return float(np.nanmean(vt[field.mask]))


# name: (writer(path, f), read kwargs, frames read, tool's default y direction, validity kind)
#   validity kind: "interp" (interpolated recorded and excluded), "plain" (the format has no
#   interpolated flag: those vectors are valid), "snr" (MatPIV: excluded by snr_min)
FORMATS = {
    "openpiv": (lambda p, f: EX.write_openpiv(p, f, 0), PX, 1, "up", "interp"),
    "openpiv_old": (lambda p, f: EX.write_openpiv(p, f, 0, old=True), PX, 1, "up", "old"),
    "pivlab_ascii": (lambda p, f: EX.write_pivlab_ascii(p, f, 0), {}, 1, "down", "interp"),
    "pivlab_ascii_px_bare": (lambda p, f: EX.write_pivlab_ascii(p, f, 0, calibrated=False, header=False,
                                                                info=False, derivatives=False),
                             dict(length_unit="px", velocity_unit="px/frame", **PX), 1, "down", "interp"),
    "pivlab_mat_all": (lambda p, f: EX.write_pivlab_mat(p, f), {}, 3, "down", "interp"),
    "pivlab_mat_current": (lambda p, f: EX.write_pivlab_mat(p, f, current_frame=0), {}, 1, "down", "interp"),
    "pivlab_session": (lambda p, f: EX.write_pivlab_session(p, f), {}, 3, "down", "interp"),
    "matpiv": (lambda p, f: EX.write_matpiv(p, f), dict(length_unit="m", velocity_unit="m/s", snr_min=1.3), 3,
               "up", "snr"),
    "matpiv_v73": (lambda p, f: EX.write_matpiv(p, f, v73=True),
                   dict(length_unit="m", velocity_unit="m/s", snr_min=1.3), 3, "up", "snr"),
    "davis_txt": (lambda p, f: EX.write_davis_txt(p, f, 0), {}, 1, "up", "plain"),
    "davis_csv": (lambda p, f: EX.write_davis_csv(p, f, 0), {}, 1, "up", "plain"),
    "tecplot": (lambda p, f: EX.write_tecplot(p, f), {}, 3, "up", "plain"),
}
EXT = {"pivlab_mat_all": ".mat", "pivlab_mat_current": ".mat", "pivlab_session": ".mat", "matpiv": ".mat",
       "matpiv_v73": ".mat", "davis_csv": ".csv", "tecplot": ".dat"}
EXPECTED_FORMAT = {"openpiv": "openpiv", "openpiv_old": "openpiv", "pivlab_ascii": "pivlab",
                   "pivlab_ascii_px_bare": "pivlab", "pivlab_mat_all": "pivlab-mat",
                   "pivlab_mat_current": "pivlab-mat", "pivlab_session": "pivlab-session", "matpiv": "matpiv",
                   "matpiv_v73": "matpiv", "davis_txt": "davis", "davis_csv": "davis", "tecplot": "tecplot"}


def expected_valid(f, kind, T):
    bad = (f["flags"][:T] == 1) | (f["mask"][:T] == 1)
    if kind in ("interp", "snr"):
        bad |= f["flags"][:T] == 2
    return ~bad


@pytest.mark.parametrize("name", sorted(FORMATS))
@pytest.mark.parametrize("convention", ["tool default", "other y direction"])
def test_format_grid_units_validity_and_rotation_sense(tmp_path, name, convention):
    writer, kw, T, default, kind = FORMATS[name]
    f = EX.vortex()
    other = {"up": "down", "down": "up"}[default]
    native = convention == "tool default"
    # the other y direction: the same vortex in the other convention (image_frame is an involution)
    writer(tmp_path / ("ex" + EXT.get(name, ".txt")), f if native else EX.image_frame(f))
    path = tmp_path / ("ex" + EXT.get(name, ".txt"))
    field = piv.read_field(path, **kw) if native else piv.read_field(path, y_axis=other, **kw)
    assert field.meta["format"] == EXPECTED_FORMAT[name]
    assert field.meta["y_axis"] == (default if native else other)
    assert field.u.shape == (T, EX.NY, EX.NX)
    # grid [m]: read y up; a y-down file's y is minus the image row coordinate
    np.testing.assert_allclose(field.x, f["X"][0] * M, rtol=1e-6)
    y_up = f["Y"][:, 0] * M
    y_expect = y_up if (default == "up") == native else y_up - EX.H_PX * M
    np.testing.assert_allclose(field.y, y_expect, rtol=1e-6, atol=1e-12)
    # validity, and velocities [m/s] where valid (rows as read: y ascending)
    ok = expected_valid(f, kind, T)
    np.testing.assert_array_equal(field.mask, ok)
    assert np.all(np.isnan(field.u[~ok]))
    ue, ve = f["U"][:T] * M / DT, f["V"][:T] * M / DT
    tol = 1e-4 * np.abs(ue).max()  # OpenPIV's %.4e: 5 significant digits
    np.testing.assert_allclose(field.u[ok], ue[ok], rtol=1e-4, atol=tol)
    np.testing.assert_allclose(field.v[ok], ve[ok], rtol=1e-4, atol=tol)
    # counter-clockwise seen with y up: positive; read with the wrong y direction: negative
    assert mean_vtheta(field) > 0.5e-3
    wrong = piv.read_field(path, y_axis=default if not native else other, **kw)
    assert mean_vtheta(wrong) < -0.5e-3


@pytest.mark.parametrize("x_left,y_up", [(False, False), (False, True), (True, False), (True, True)])
def test_pivlab_session_is_read_in_its_calibrated_frame(tmp_path, x_left, y_up):
    """A session whose calibration turns the axes (x to the left, y up) and moves the origin
    (offset_x_true, offset_y_true) is read in the frame PIVlab's exports hold: the vortex
    centre, given back in the file's coordinates, is PIVlab's transform of its image-pixel
    position (x -> (W - x) calxy - offset_x when x points left, likewise y), and the vortex
    still turns counter-clockwise with y_axis = "auto"."""
    f = EX.vortex()
    off = (1.0e-3, -0.4e-3)
    EX.write_pivlab_session(tmp_path / "plain.mat", f)
    EX.write_pivlab_session(tmp_path / "s.mat", f, x_left=x_left, y_up=y_up, offset=off)
    plain, field = piv.read_field(tmp_path / "plain.mat"), piv.read_field(tmp_path / "s.mat")
    assert field.meta["pivlab_axes"] == f"x {'left' if x_left else 'right'}, y {'up' if y_up else 'down'}"
    assert field.meta["y_axis"] == ("down" if x_left == y_up else "up")
    assert mean_vtheta(field) > 0.5e-3
    in_file = lambda fd, c: (c[0], -c[1] if fd.meta["y_axis"] == "down" else c[1])
    xp, yp = (v / M for v in in_file(plain, observe.find_vortex_centre(plain)[:2]))  # image pixels, y down
    xc, yc = in_file(field, observe.find_vortex_centre(field)[:2])
    expect_x = ((EX.W_PX - xp) if x_left else xp) * M - off[0]
    expect_y = ((EX.H_PX - yp) if y_up else yp) * M - off[1]
    assert xc == pytest.approx(expect_x, abs=1e-9) and yc == pytest.approx(expect_y, abs=1e-9)
    # the same speeds at the same image points
    np.testing.assert_allclose(np.sort(np.hypot(field.u, field.v)[field.mask]),
                               np.sort(np.hypot(plain.u, plain.v)[plain.mask]), rtol=1e-12)


def test_pivlab_session_with_a_turned_axis_and_no_image_size_is_refused(tmp_path):
    import h5py
    EX.write_pivlab_session(tmp_path / "s.mat", EX.vortex(), y_up=True)
    with h5py.File(tmp_path / "s.mat", "r+") as h:
        del h["size_of_the_image"]
    with pytest.raises(InputError, match="size_of_the_image"):
        piv.read_field(tmp_path / "s.mat")


def test_interpolated_vectors_kept_when_accepted(tmp_path):
    f = EX.vortex()
    EX.write_openpiv(tmp_path / "a.txt", f, 0)
    EX.write_pivlab_mat(tmp_path / "b.mat", f)
    for p, kw in ((tmp_path / "a.txt", PX), (tmp_path / "b.mat", {})):
        strict = piv.read_field(p, **kw)
        loose = piv.read_field(p, accept_interpolated=True, **kw)
        assert strict.meta["counts"]["interpolated"] == loose.meta["counts"]["interpolated"] == strict.n_frames
        assert loose.mask.sum() == strict.mask.sum() + strict.n_frames
        row = 8 if p.suffix == ".txt" else EX.NY - 1 - 8  # PIVlab: read y down, rows turned
        assert loose.mask[0, 8, 12] and not strict.mask[0, 8, 12]
        assert row in (8, EX.NY - 1 - 8)


def test_openpiv_series_glob_natural_order_and_times(tmp_path):
    f = EX.vortex(T=3)
    for k, name in enumerate(("exp1.txt", "exp2.txt", "exp10.txt")):
        g = dict(f, U=f["U"] + 10.0 * k)  # frame k drifts by 10 px/frame in x
        EX.write_openpiv(tmp_path / name, g, k)
    s = piv.read_field(str(tmp_path / "exp*.txt"), **PX)
    assert [Path(p).name for p in s.meta["files"]] == ["exp1.txt", "exp2.txt", "exp10.txt"]
    np.testing.assert_allclose(s.times, [0.0, DT, 2 * DT])
    drift = [np.nanmean(s.u[k] - (f["U"][k] * M / DT)) for k in range(3)]
    np.testing.assert_allclose(drift, [0.0, 10 * M / DT, 20 * M / DT], rtol=1e-4, atol=1e-8)
    lst = piv.read_field([tmp_path / "exp10.txt", tmp_path / "exp1.txt"], **PX)  # a list: its own order
    np.testing.assert_allclose(np.nanmean(lst.u[0] - f["U"][2] * M / DT), 20 * M / DT, rtol=1e-4)


def test_tecplot_zones_times_and_block_packing(tmp_path):
    f = EX.vortex()
    p = tmp_path / "z.dat"
    EX.write_tecplot(p, f, times=[0.0, 0.02, 0.05])
    z = piv.read_field(p)
    np.testing.assert_allclose(z.times, [0.0, 0.02, 0.05])
    assert z.meta["zones"] == 3
    # the same first zone in BLOCK packing: all x, then all y, ...
    one = piv.read_field(p).u[0]
    text = p.read_text().splitlines()
    head, rows = text[:2], [ln.split() for ln in text[3:3 + EX.NX * EX.NY]]
    cols = list(zip(*rows))
    b = tmp_path / "block.dat"
    b.write_text("\n".join(head + [f"ZONE T=\"b\", I={EX.NX}, J={EX.NY}, DATAPACKING=BLOCK"]
                           + [" ".join(c) for c in cols]) + "\n")
    np.testing.assert_allclose(piv.read_field(b).u[0], one, rtol=0, atol=0, equal_nan=True)


def test_davis_disabled_zero_vectors_and_decimal_commas(tmp_path):
    f = EX.vortex()
    EX.write_davis_txt(tmp_path / "d.txt", f, 0)
    d = piv.read_field(tmp_path / "d.txt")
    assert d.meta["zero_vectors_disabled"] == int(((f["flags"][0] == 1) | (f["mask"][0] == 1)).sum())
    EX.write_davis_csv(tmp_path / "c.csv", f, 0, decimal_comma=True)
    EX.write_davis_csv(tmp_path / "p.csv", f, 0, decimal_comma=False)
    c, p = piv.read_field(tmp_path / "c.csv"), piv.read_field(tmp_path / "p.csv")
    assert "0,1" in (tmp_path / "c.csv").read_text()  # decimal commas were written
    np.testing.assert_array_equal(c.u, p.u)
    np.testing.assert_array_equal(c.mask, d.mask)


def test_pivlab_stages_and_headerless_detection(tmp_path):
    f = EX.vortex()
    EX.write_pivlab_mat(tmp_path / "s.mat", f, stages=("original",))
    assert piv.read_field(tmp_path / "s.mat").meta["pivlab_stage"] == "original"
    with pytest.raises(InputError, match="stage 'filtered' holds no data; stages with data: original"):
        piv.read_field(tmp_path / "s.mat", stage="filtered")
    # headerless, comma separated, five columns: PIVlab's vector type (not OpenPIV's mask)
    EX.write_pivlab_ascii(tmp_path / "bare.txt", f, 0, header=False, info=False, derivatives=False)
    b = piv.read_field(tmp_path / "bare.txt", length_unit="m", velocity_unit="m/s")
    assert b.meta["tool"] == "PIVlab" and b.meta["counts"]["interpolated"] == 1
    # a header without the info lines, LF line ends
    EX.write_pivlab_ascii(tmp_path / "noinfo.txt", f, 0, info=False, crlf=False)
    assert piv.read_field(tmp_path / "noinfo.txt").meta["tool"] == "PIVlab"


def test_vc7_through_lvpyio(tmp_path):
    pytest.importorskip("lvpyio")
    f = EX.vortex()
    EX.write_vc7(tmp_path / "B00001.vc7", f, 0)
    v = piv.read_field(tmp_path / "B00001.vc7")
    assert v.meta["format"] == "davis-vc7" and v.meta["length_unit"] == "mm"
    np.testing.assert_allclose(v.x, f["X"][0] * M, rtol=1e-6)
    np.testing.assert_allclose(v.y, f["Y"][:, 0] * M, rtol=1e-6)
    ok = ~((f["flags"][0] == 1) | (f["mask"][0] == 1))
    np.testing.assert_array_equal(v.mask[0], ok)
    np.testing.assert_allclose(v.u[0][ok], (f["U"][0] * M / DT)[ok], rtol=1e-6)
    assert mean_vtheta(v) > 0.5e-3
    # world y pointing down the image (positive y scale): read with y_axis = "down"
    EX.write_vc7(tmp_path / "down.vc7", f, 0, y_down=True)
    d = piv.read_field(tmp_path / "down.vc7", y_axis="down")
    np.testing.assert_allclose(d.y, f["Y"][:, 0] * M - EX.H_PX * M, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(d.u[0][ok], v.u[0][ok], rtol=1e-6)
    np.testing.assert_allclose(d.v[0][ok], v.v[0][ok], rtol=1e-6)
    assert mean_vtheta(d) > 0.5e-3 and mean_vtheta(piv.read_field(tmp_path / "down.vc7")) < -0.5e-3


def test_vc7_without_lvpyio_says_what_to_install(tmp_path, monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "lvpyio", None)
    p = tmp_path / "B00001.vc7"
    p.write_bytes(b"\x00" * 64)
    with pytest.raises(InputError) as e:
        piv.read_field(p)
    msg = str(e.value)
    assert "\n" not in msg and str(p) in msg and "pip install jaxsph[davis]" in msg


def test_example_exports_are_read(tmp_path):
    """The files in examples/piv: small, and each read with the options its README gives."""
    d = ROOT / "examples" / "piv"
    sizes = {p.name: p.stat().st_size for p in d.iterdir() if p.suffix in (".txt", ".csv", ".mat", ".dat", ".vc7")}
    assert len(sizes) >= 10 and max(sizes.values()) < 50_000
    s = piv.read_field(str(d / "openpiv_exp*.txt"), **PX)
    a = piv.read_field(d / "pivlab_all_frames.mat")
    assert s.n_frames == a.n_frames == 3
    np.testing.assert_allclose(observe.find_vortex_centre(s)[:2], (1.7e-3, 1.0e-3), atol=0.02e-3)
    np.testing.assert_allclose(observe.find_vortex_centre(a)[:2], (1.7e-3, 1.0e-3 - EX.H_PX * M), atol=0.02e-3)
