"""PIV readers: round trips for each format and one-line errors for malformed input.

Files are written here with numpy / scipy.io.savemat / h5py in the layouts the tools
write (OpenPIV ``tools.save``, PIVlab ASCII and .mat exports, MatPIV matrices, MATLAB v7.3
HDF5), read back, and compared in SI units (tolerance: 1e-12 relative for binary formats,
the printed precision for text).
"""

import h5py
import numpy as np
import pytest
import scipy.io

from jaxsph.analysis import piv
from jaxsph.errors import InputError
from jaxsph.analysis import observe

NX, NY = 6, 4
M_PER_PX = 2.5e-6  # m/px
DT = 1e-2  # s between frames


def grid_px():
    x = 16.0 + 32.0 * np.arange(NX)
    y = 16.0 + 32.0 * np.arange(NY)
    return np.meshgrid(x, y)  # (ny, nx), x along columns


def flow(X, Y, k=0):
    """A smooth test field (in file units): solid-body rotation plus a drift."""
    return -(Y - 60.0) * 0.05 + 0.3 + k, (X - 90.0) * 0.05 - 0.1 * k


def assert_one_line_error(excinfo, path, *needles):
    msg = str(excinfo.value)
    assert "\n" not in msg
    assert str(path) in msg
    for n in needles:
        assert n in msg, msg


# ----------------------------------------------------------------------------- text

def write_openpiv(path, X, Y, U, V, flags, mask, header=True):
    out = np.column_stack([a.ravel() for a in (X, Y, U, V, flags, mask)])
    np.savetxt(path, out, fmt="%.4e", delimiter="\t",
               header="x\ty\tu\tv\tflags\tmask" if header else "")


def test_openpiv_text_roundtrip_px_units(tmp_path):
    X, Y = grid_px()
    U, V = flow(X, Y)
    flags = np.zeros_like(X)
    mask = np.zeros_like(X)
    flags[1, 2] = 1  # invalid
    flags[2, 3] = 2  # interpolated
    mask[0, 0] = 1  # masked region
    # OpenPIV writes rows from the top of the image: reverse the row order in the file
    p = tmp_path / "exp_0001.txt"
    write_openpiv(p, X[::-1], Y[::-1], U[::-1], V[::-1], flags[::-1], mask[::-1])
    f = piv.read_openpiv(p, m_per_px=M_PER_PX, dt_frame=DT)  # px and px/frame: OpenPIV's units
    assert f.u.shape == (1, NY, NX)
    np.testing.assert_allclose(f.x, X[0] * M_PER_PX, rtol=1e-4)
    np.testing.assert_allclose(f.y, Y[:, 0] * M_PER_PX, rtol=1e-4)
    ok = (flags == 0) & (mask == 0)
    np.testing.assert_array_equal(f.mask[0], ok)
    assert np.all(np.isnan(f.u[0][~ok]))
    np.testing.assert_allclose(f.u[0][ok], U[ok] * M_PER_PX / DT, rtol=1e-4)
    np.testing.assert_allclose(f.v[0][ok], V[ok] * M_PER_PX / DT, rtol=1e-4)
    assert f.meta["tool"] == "OpenPIV"
    # accept_interpolated keeps flag 2
    f2 = piv.read_openpiv(p, m_per_px=M_PER_PX, fps=1 / DT, accept_interpolated=True)
    assert f2.mask[0, 2, 3] and not f2.mask[0, 1, 2]


def test_openpiv_old_five_columns_no_header(tmp_path):
    X, Y = grid_px()
    U, V = flow(X, Y)
    mask = np.zeros_like(X)
    mask[3, 5] = 1
    p = tmp_path / "old.txt"
    np.savetxt(p, np.column_stack([a.ravel() for a in (X, Y, U, V, mask)]), fmt="%.6f")
    f = piv.read_openpiv(p, length_unit="mm", velocity_unit="mm/s")
    np.testing.assert_allclose(f.x, X[0] * 1e-3)
    np.testing.assert_allclose(f.u[0][mask == 0], U[mask == 0] * 1e-3, rtol=1e-6, atol=1e-12)
    assert not f.mask[0, 3, 5]


def test_pivlab_ascii_export_csv(tmp_path):
    X, Y = grid_px()
    Xm, Ym = X * M_PER_PX, Y * M_PER_PX
    U, V = flow(X, Y)
    U, V = U * 1e-3, V * 1e-3  # m/s
    U[2, 2] = np.nan
    V[2, 2] = np.nan
    lines = ["PIVlab by W.Th. & E.J.S., ASCII chart output - 01-Jan-2024",
             f"FRAME: 1, filenames: a.tif & b.tif, conversion factor xy (px -> m): {M_PER_PX}, "
             f"conversion factor uv (px/frame -> m/s): {M_PER_PX / DT}",
             "x [m],y [m],u [m/s],v [m/s],vorticity [1/s],magnitude [m/s]"]
    for xx, yy, uu, vv in zip(Xm.ravel(), Ym.ravel(), U.ravel(), V.ravel()):
        lines.append(f"{xx:.8g},{yy:.8g},{uu:.8g},{vv:.8g},0.1,{np.hypot(uu, vv):.8g}")
    p = tmp_path / "PIVlab_0001.txt"
    p.write_text("\n".join(lines) + "\n")
    f = piv.read_pivlab_ascii(p)
    assert f.meta["tool"] == "PIVlab" and f.meta["velocity_unit"] == "m/s"
    assert f.meta["pivlab_calxy"] == pytest.approx(M_PER_PX)
    assert not f.mask[0, 2, 2] and f.mask.sum() == NX * NY - 1
    ok = f.mask[0]
    np.testing.assert_allclose(f.u[0][ok], U[ok], rtol=1e-7)
    np.testing.assert_allclose(f.v[0][ok], V[ok], rtol=1e-7)


def test_text_explicit_columns_by_name_and_index(tmp_path):
    X, Y = grid_px()
    U, V = flow(X, Y)
    valid = np.ones_like(X)
    valid[0, 1] = 0
    p = tmp_path / "custom.csv"
    rows = np.column_stack([a.ravel() for a in (valid, Y, X, U, V)])
    np.savetxt(p, rows, fmt="%.6f", delimiter=";", header="ok;ypos;xpos;Ux;Uy", comments="")
    f = piv.read_text(p, columns={"x": "xpos", "y": "ypos", "u": "Ux", "v": "Uy", "valid": "ok"},
                      length_unit="um", velocity_unit="um/s")
    np.testing.assert_allclose(f.x, X[0] * 1e-6)
    assert not f.mask[0, 0, 1] and f.mask.sum() == NX * NY - 1
    g = piv.read_text(p, columns={"x": 2, "y": 1, "u": 3, "v": 4, "valid": 0},
                      length_unit="µm", velocity_unit="µm/s")
    np.testing.assert_allclose(g.u[g.mask], f.u[f.mask])


# ----------------------------------------------------------------------------- .mat

def cell(frames):
    c = np.empty((len(frames), 1), dtype=object)
    for k, a in enumerate(frames):
        c[k, 0] = a
    return c


def pivlab_frames(T=3):
    X, Y = grid_px()
    us, vs, ts = [], [], []
    for k in range(T):
        U, V = flow(X, Y, k)
        tv = np.ones_like(X)
        tv[k, 0] = 0  # one masked vector per frame
        tv[1, 4] = 2  # a filtered (replaced) vector
        U = np.where(tv == 0, np.nan, U)
        V = np.where(tv == 0, np.nan, V)
        us.append(U)
        vs.append(V)
        ts.append(tv)
    return X, Y, us, vs, ts


def test_pivlab_mat_v5_roundtrip(tmp_path):
    X, Y, us, vs, ts = pivlab_frames()
    T = len(us)
    p = tmp_path / "PIVlab_all.mat"
    empty = cell([np.zeros((0, 0))] * T)
    scipy.io.savemat(p, {"x": cell([X] * T), "y": cell([Y] * T), "u_original": cell(us),
                         "v_original": cell(vs), "typevector_original": cell(ts),
                         "u_filtered": empty, "v_filtered": empty, "typevector_filtered": empty,
                         "calxy": 1.0, "calu": 1.0, "calv": 1.0,
                         "units": "[px] respectively [px/frame]"})
    f = piv.read_mat(p, m_per_px=M_PER_PX, dt_frame=DT, accept_interpolated=True)
    assert f.meta["tool"] == "PIVlab" and f.meta["pivlab_stage"] == "original"
    assert f.u.shape == (T, NY, NX)
    np.testing.assert_allclose(f.x, X[0] * M_PER_PX, rtol=1e-12)
    for k in range(T):
        ok = ts[k] != 0
        np.testing.assert_array_equal(f.mask[k], ok)
        np.testing.assert_allclose(f.u[k][ok], us[k][ok] * M_PER_PX / DT, rtol=1e-12)
        np.testing.assert_allclose(f.v[k][ok], vs[k][ok] * M_PER_PX / DT, rtol=1e-12)
    g = piv.read_mat(p, m_per_px=M_PER_PX, dt_frame=DT, accept_interpolated=False, frames=[1])
    assert g.u.shape == (1, NY, NX) and not g.mask[0, 1, 4]
    with pytest.raises(InputError) as e:
        piv.read_mat(p, stage="filtered", m_per_px=M_PER_PX, dt_frame=DT)
    assert_one_line_error(e, p, "filtered")


def test_matpiv_mat_v5_matrices(tmp_path):
    X, Y = grid_px()
    Xc, Yc = X * 1e-2, Y[::-1] * 1e-2  # world coordinates in cm, y pointing up (rows descending)
    U, V = flow(X, Y)
    U[0, 3] = np.nan
    V[0, 3] = np.nan
    p = tmp_path / "matpiv.mat"
    scipy.io.savemat(p, {"x": Xc, "y": Yc, "u": U, "v": V, "snr": np.ones_like(U)})
    f = piv.read_mat(p, length_unit="cm", velocity_unit="cm/s")
    assert f.meta["tool"] == "MatPIV"
    np.testing.assert_allclose(f.y, Yc[::-1, 0] * 1e-2)  # ascending
    # rows were flipped to make y ascending
    np.testing.assert_allclose(f.u[0][f.mask[0]], (U[::-1] * 1e-2)[f.mask[0]])
    assert not f.mask[0, NY - 1, 3]
    with pytest.raises(InputError) as e:
        piv.read_mat(p)
    assert_one_line_error(e, p, "length_unit")


def write_v73(path, variables):
    """A MATLAB v7.3-style file: column-major (transposed) datasets, cells as references."""
    with h5py.File(path, "w") as f:
        refs = f.create_group("#refs#")
        counter = [0]

        def put(group, name, val):
            if isinstance(val, list):
                rs = []
                for item in val:
                    nm = f"r{counter[0]}"
                    counter[0] += 1
                    put(refs, nm, item)
                    rs.append(refs[nm].ref)
                ds = group.create_dataset(name, data=np.array(rs, dtype=h5py.ref_dtype).reshape(1, -1))
                ds.attrs["MATLAB_class"] = np.bytes_("cell")
            elif isinstance(val, str):
                ds = group.create_dataset(name, data=np.array([ord(c) for c in val], np.uint16).reshape(-1, 1))
                ds.attrs["MATLAB_class"] = np.bytes_("char")
            else:
                ds = group.create_dataset(name, data=np.asarray(val, float).T)
                ds.attrs["MATLAB_class"] = np.bytes_("double")

        for k, val in variables.items():
            put(f, k, val)


def test_pivlab_mat_v73_hdf5(tmp_path):
    X, Y, us, vs, ts = pivlab_frames(T=2)
    p = tmp_path / "PIVlab_v73.mat"
    write_v73(p, {"x": [X, X], "y": [Y, Y], "u_original": us, "v_original": vs,
                  "typevector_original": ts, "u_filtered": us, "v_filtered": vs,
                  "typevector_filtered": ts, "units": "[m] respectively [m/s]"})
    f = piv.read_mat(p, accept_interpolated=True)
    assert f.meta["format"] == "pivlab-mat" and f.meta["pivlab_stage"] == "filtered"
    for k in range(2):
        ok = ts[k] != 0
        np.testing.assert_array_equal(f.mask[k], ok)
        np.testing.assert_allclose(f.u[k][ok], us[k][ok], rtol=1e-12)
        np.testing.assert_allclose(f.v[k][ok], vs[k][ok], rtol=1e-12)
    np.testing.assert_allclose(f.x, X[0])
    np.testing.assert_allclose(f.y, Y[:, 0])


def test_matpiv_v73_matrices(tmp_path):
    X, Y = grid_px()
    U, V = flow(X, Y)
    p = tmp_path / "matpiv73.mat"
    write_v73(p, {"x": X, "y": Y, "u": U, "v": V})
    f = piv.read_mat(p, length_unit="px", velocity_unit="px/s", m_per_px=M_PER_PX)
    np.testing.assert_allclose(f.u[0], U * M_PER_PX, rtol=1e-12)
    np.testing.assert_allclose(f.y, Y[:, 0] * M_PER_PX, rtol=1e-12)


# ----------------------------------------------------------------------------- HDF5, profiles

def test_hdf5_roundtrip(tmp_path):
    X, Y = grid_px()
    us, vs = zip(*(flow(X, Y, k) for k in range(4)))
    u = np.stack(us) * 1e-3
    v = np.stack(vs) * 1e-3
    mask = np.ones_like(u, bool)
    mask[2, 1, 1] = False
    u[2, 1, 1] = np.nan
    v[2, 1, 1] = np.nan
    field = piv.PIVField(x=X[0] * 1e-6, y=Y[:, 0] * 1e-6, u=u, v=v, mask=mask,
                         times=np.arange(4) * 0.05, source="synthetic", meta={})
    p = tmp_path / "field.h5"
    piv.write_hdf5(p, field)
    assert not list(tmp_path.glob(".*tmp*"))
    g = piv.read_hdf5(p)
    np.testing.assert_array_equal(g.mask, mask)
    np.testing.assert_allclose(g.u[mask], u[mask], rtol=0, atol=0)
    np.testing.assert_allclose(g.times, field.times)
    np.testing.assert_allclose(g.x, field.x)
    # foreign units in attributes are converted
    with h5py.File(p, "r+") as f:
        f["u"][...] = f["u"][()] * 1e3
        f["u"].attrs["units"] = "mm/s"
    h = piv.read_field(p)
    np.testing.assert_allclose(h.u[mask], u[mask], rtol=1e-12)
    mu, mv, n, su, sv = piv.time_average(h)
    assert n[1, 1] == 3 and n[0, 0] == 4
    np.testing.assert_allclose(mu[1, 1], np.nanmean(u[:, 1, 1]), rtol=1e-12)


def test_profile_roundtrip_and_units(tmp_path):
    r = np.linspace(0.1e-3, 2e-3, 12)
    V = 5e-3 * (r / 0.7e-3) * np.exp(1 - r / 0.7e-3)
    s = np.full_like(r, 2e-4)
    p = tmp_path / "profile.csv"
    piv.write_profile(p, piv.RadialProfile(r, V, s, "x", {}), comment="synthetic test")
    g = piv.read_profile(p)
    np.testing.assert_allclose(g.r, r, rtol=1e-7)
    np.testing.assert_allclose(g.V, V, rtol=1e-7)
    np.testing.assert_allclose(g.sigma, s, rtol=1e-7)
    q = tmp_path / "noheader.txt"
    np.savetxt(q, np.column_stack([r * 1e6, V * 1e6]))
    h = piv.read_profile(q, length_unit="um", velocity_unit="um/s")
    assert h.sigma is None
    np.testing.assert_allclose(h.V, V, rtol=1e-7)


# ----------------------------------------------------------------------------- errors

def _openpiv_file(tmp_path, name="f.txt", **mod):
    X, Y = grid_px()
    U, V = flow(X, Y)
    arrs = dict(X=X, Y=Y, U=U, V=V, flags=np.zeros_like(X), mask=np.zeros_like(X))
    arrs.update(mod)
    p = tmp_path / name
    write_openpiv(p, **arrs)
    return p


def test_error_missing_column(tmp_path):
    p = tmp_path / "nov.csv"
    p.write_text("x [m],y [m],u [m/s],w [m/s]\n0,0,1,1\n1,0,1,1\n")
    with pytest.raises(InputError) as e:
        piv.read_text(p)
    assert_one_line_error(e, p, "missing column", "v")
    with pytest.raises(InputError) as e:
        piv.read_text(p, columns={"x": "x", "v": "nope"})
    assert_one_line_error(e, p, "nope")
    q = tmp_path / "prof.csv"
    q.write_text("radius [mm],speed [mm/s],sigma [mm/s],extra\n0.1,1,0.1,3\n")
    with pytest.raises(InputError) as e:
        piv.read_profile(q, columns={"r": "radius", "V": "speed", "q": 3})
    assert_one_line_error(e, q, "unknown column role")


def test_error_nan_only_field(tmp_path):
    X, _ = grid_px()
    p = _openpiv_file(tmp_path, U=np.full_like(X, np.nan), V=np.full_like(X, np.nan))
    with pytest.raises(InputError) as e:
        piv.read_text(p, length_unit="mm", velocity_unit="mm/s")
    assert_one_line_error(e, p, "no valid vector")
    q = tmp_path / "nanprof.csv"
    q.write_text("r [mm],V [mm/s]\n0.1,nan\n0.2,nan\n")
    with pytest.raises(InputError) as e:
        piv.read_profile(q)
    assert_one_line_error(e, q, "no finite")


def test_error_inconsistent_grid(tmp_path):
    X, Y = grid_px()
    Xbad = X.copy()
    Xbad[:, -1] += 20.0  # last column irregular
    p = _openpiv_file(tmp_path, "irregular.txt", X=Xbad)
    with pytest.raises(InputError) as e:
        piv.read_text(p, length_unit="px", velocity_unit="px/frame", m_per_px=1e-6, dt_frame=1e-3)
    assert_one_line_error(e, p, "regular grid")
    # a missing grid point
    q = tmp_path / "hole.txt"
    lines = q.parent.joinpath("irregular.txt").read_text().splitlines()
    p2 = _openpiv_file(tmp_path, "full.txt")
    lines = p2.read_text().splitlines()
    q.write_text("\n".join(lines[:5] + lines[6:]) + "\n")
    with pytest.raises(InputError) as e:
        piv.read_text(q, length_unit="mm", velocity_unit="mm/s")
    assert_one_line_error(e, q, "do not fill")
    # .mat with u not matching x
    m = tmp_path / "shape.mat"
    scipy.io.savemat(m, {"x": X, "y": Y, "u": np.zeros((NY + 1, NX)), "v": np.zeros((NY + 1, NX))})
    with pytest.raises(InputError) as e:
        piv.read_mat(m, length_unit="mm", velocity_unit="mm/s")
    assert_one_line_error(e, m, "do not match")
    # .mat with x not a meshgrid
    m2 = tmp_path / "nomesh.mat"
    scipy.io.savemat(m2, {"x": X + np.random.default_rng(0).normal(size=X.shape), "y": Y,
                          "u": X, "v": X})
    with pytest.raises(InputError) as e:
        piv.read_mat(m2, length_unit="mm", velocity_unit="mm/s")
    assert_one_line_error(e, m2, "meshgrid")
    # HDF5 with mismatched u shape
    h = tmp_path / "bad.h5"
    good = piv.PIVField(x=X[0], y=Y[:, 0], u=np.zeros((1, NY, NX)), v=np.zeros((1, NY, NX)),
                        mask=np.ones((1, NY, NX), bool), times=None, source="t", meta={})
    piv.write_hdf5(h, good)
    with h5py.File(h, "r+") as f:
        del f["v"]
        f.create_dataset("v", data=np.zeros((1, NY, NX + 1))).attrs["units"] = "m/s"
        del f["valid"]
    with pytest.raises(InputError) as e:
        piv.read_hdf5(h)
    assert_one_line_error(e, h, "do not match")


def test_error_unknown_unit(tmp_path):
    p = _openpiv_file(tmp_path)
    with pytest.raises(InputError) as e:
        piv.read_text(p, length_unit="furlong", velocity_unit="mm/s")
    assert_one_line_error(e, p, "unknown length unit", "furlong", "mm")
    with pytest.raises(InputError) as e:
        piv.read_text(p, length_unit="mm", velocity_unit="knots")
    assert_one_line_error(e, p, "unknown velocity unit")
    with pytest.raises(InputError) as e:
        piv.read_text(p, length_unit="px", velocity_unit="px/frame")
    assert_one_line_error(e, p, "m_per_px")
    with pytest.raises(InputError) as e:
        piv.read_text(p, length_unit="px", velocity_unit="px/frame", m_per_px=1e-6)
    assert_one_line_error(e, p, "dt_frame")
    with pytest.raises(InputError) as e:
        piv.read_text(p)  # no units in an OpenPIV header
    assert_one_line_error(e, p, "unit not in the header")
    q = tmp_path / "conflict.csv"
    q.write_text("x [mm],y [mm],u [mm/s],v [mm/s]\n0,0,1,1\n1,0,1,1\n")
    with pytest.raises(InputError) as e:
        piv.read_text(q, length_unit="m")
    assert_one_line_error(e, q, "header says")


def test_error_corrupt_files(tmp_path):
    m = tmp_path / "corrupt.mat"
    m.write_bytes(b"MATLAB 5.0 MAT-file" + bytes(range(256)) * 3)
    with pytest.raises(InputError) as e:
        piv.read_mat(m)
    assert_one_line_error(e, m, "MATLAB")
    h = tmp_path / "corrupt.h5"
    h.write_bytes(b"\x89HDF\r\n\x1a\n" + b"\x00" * 64)
    with pytest.raises(InputError) as e:
        piv.read_hdf5(h)
    assert_one_line_error(e, h, "HDF5")
    t = tmp_path / "binary.txt"
    t.write_bytes(bytes(range(128, 256)) * 4)
    with pytest.raises(InputError) as e:
        piv.read_text(t)
    assert_one_line_error(e, t, "not a text file")
    r = tmp_path / "ragged.txt"
    r.write_text("x [m],y [m],u [m/s],v [m/s]\n0,0,1,1\n1,0,1\n")
    with pytest.raises(InputError) as e:
        piv.read_text(r)
    assert_one_line_error(e, r, "different numbers of columns")
    w = tmp_path / "wrongformat.h5"
    with h5py.File(w, "w") as f:
        f["x"] = np.arange(3.0)
    with pytest.raises(InputError) as e:
        piv.read_hdf5(w)
    assert_one_line_error(e, w, "jaxsph-piv")
    with pytest.raises(InputError) as e:
        piv.read_text(tmp_path / "absent.txt")
    assert_one_line_error(e, tmp_path / "absent.txt", "not found")


# ----------------------------------------------------------------------------- observation operator

def lamb_oseen_field(xc=0.13e-3, yc=-0.08e-3, gamma=2e-6, core=0.4e-3, n=41, T=3, seed=0):
    """A Lamb-Oseen vortex on a PIV grid with small noise; V(r) known analytically."""
    x = np.linspace(-2e-3, 2e-3, n)
    y = np.linspace(-2e-3, 2e-3, n)
    X, Y = np.meshgrid(x, y)
    dx, dy = X - xc, Y - yc
    r = np.hypot(dx, dy) + 1e-30
    vt = gamma / (2 * np.pi * r) * (1 - np.exp(-(r / core) ** 2))
    rng = np.random.default_rng(seed)
    u = np.stack([-vt * dy / r + 1e-5 * rng.normal(size=X.shape) for _ in range(T)])
    v = np.stack([vt * dx / r + 1e-5 * rng.normal(size=X.shape) for _ in range(T)])
    mask = np.ones(u.shape, bool)
    mask[:, 5:8, 30:33] = False  # a masked patch
    u[~mask] = np.nan
    v[~mask] = np.nan
    f = piv.PIVField(x=x, y=y, u=u, v=v, mask=mask, times=None, source="lamb-oseen", meta={})
    Vtrue = lambda rr: gamma / (2 * np.pi * rr) * (1 - np.exp(-(rr / core) ** 2))
    return f, (xc, yc), Vtrue


def test_find_vortex_centre_and_field_profile():
    f, (xc, yc), Vtrue = lamb_oseen_field()
    h = f.x[1] - f.x[0]
    cx, cy, W = observe.find_vortex_centre(f, core_radius=0.3e-3)
    # tolerance: a tenth of the grid spacing (100 um)
    assert abs(cx - xc) < 0.1 * h and abs(cy - yc) < 0.1 * h
    prof = observe.field_profile(f, np.linspace(0.2e-3, 1.8e-3, 9))
    # the binned mean of V over an annulus differs from V at the mean radius by the
    # curvature of V: allow 3 %
    np.testing.assert_allclose(prof.V, Vtrue(prof.r), rtol=0.03)
    assert np.all(prof.sigma > 0)


def test_particle_observation_operators_solid_body():
    import jax
    import jax.numpy as jnp

    rng = np.random.default_rng(1)
    W = 3.0  # 1/s
    pos = rng.uniform(-1e-3, 1e-3, size=(4, 3000, 2))
    vel = np.stack([-W * pos[..., 1], W * pos[..., 0]], -1)
    gx = np.linspace(-0.6e-3, 0.6e-3, 7)
    gy = np.linspace(-0.5e-3, 0.5e-3, 6)
    u, v, w = jax.vmap(lambda p, q: observe.grid_average(p, q, gx, gy, 0.1e-3))(pos, vel)
    ut, vt, wt = observe.time_average_grid(u, v, w)
    X, Y = np.meshgrid(gx, gy)
    # kernel average of a linear field is exact up to the weighted mean offset of the
    # ~190 particles (4 frames) under each kernel: std ~ width / sqrt(190) ~ 0.07 width, so
    # allow 0.25 W width (3.5 standard deviations)
    np.testing.assert_allclose(ut, -W * Y, atol=0.25 * W * 0.1e-3)
    np.testing.assert_allclose(vt, W * X, atol=0.25 * W * 0.1e-3)
    ub, vb, nb = observe.bin_average(jnp.asarray(pos[0]), jnp.asarray(vel[0]), gx, gy)
    assert nb.sum() > 0 and np.all(np.isfinite(ub))
    rk = np.linspace(0.1e-3, 0.9e-3, 9)
    V, wk, reff = observe.particle_profile(jnp.asarray(pos), jnp.asarray(vel), rk, 0.03e-3,
                                           centre=jnp.zeros(2))
    # solid body: V = W r exactly at the weighted mean radius (float32 rounding: 1e-5)
    np.testing.assert_allclose(V, W * reff, rtol=1e-5)
    assert np.all(reff > rk)  # the 2-D outward shift of soft radial bins
    Vs, _, _ = observe.particle_profile(jnp.asarray(pos), jnp.asarray(vel), rk, 0.03e-3, centre=jnp.zeros(2),
                                        component="speed")
    np.testing.assert_allclose(Vs, W * reff, rtol=1e-5)  # |v| = W r as well
    Vr, _, _ = observe.particle_profile(jnp.asarray(pos), jnp.asarray(vel), rk, 0.03e-3, centre=jnp.zeros(2),
                                        component="v_r")
    np.testing.assert_allclose(Vr, 0.0, atol=1e-5 * W * rk.max())  # no radial flow
    # differentiable: d V(r_k) / d (scale of velocities) = V / scale
    g = jax.grad(lambda s: observe.particle_profile(jnp.asarray(pos), s * jnp.asarray(vel), rk,
                                                    0.03e-3, centre=jnp.zeros(2))[0].sum())(1.0)
    np.testing.assert_allclose(g, V.sum(), rtol=1e-4)


@pytest.mark.parametrize("kind", ["still", "uniform", "uniform with noise"])
def test_find_vortex_centre_fails_without_rotation(kind):
    f, _, _ = lamb_oseen_field()
    rng = np.random.default_rng(3)
    if kind == "still":
        u = v = np.zeros_like(f.u)
    else:
        u, v = np.full_like(f.u, 2e-3), np.full_like(f.u, -1e-3)
        if kind == "uniform with noise":
            u = u + 1e-6 * rng.normal(size=u.shape)
            v = v + 1e-6 * rng.normal(size=v.shape)
    g = f._replace(u=np.where(f.mask, u, np.nan), v=np.where(f.mask, v, np.nan), source="still.txt")
    with pytest.raises(InputError) as e:
        observe.find_vortex_centre(g)
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("still.txt: no vortex found") and "centre" in msg
