"""Write the example PIV exports of this folder: one synthetic vortex in each tool's layout.

    python examples/piv/make_examples.py [OUT_DIR]     (default: this folder)

Every writer here follows the tool's documented export layout with numpy, scipy.io and h5py
only (not jaxsph's readers or writers), so the files stand for what the tools write; the
tests (tests/analysis/test_piv_formats.py, tests/workflows/test_calibration_piv.py) use the
same writers on their own fields. The vortex: a Lamb-Oseen vortex turning counter-clockwise
seen with y up (core radius 0.5 mm, peak azimuthal speed 1.0 mm/s) centred at
(1.7 mm, 1.0 mm) of a 16 x 12 grid, spacing 16 px = 0.2 mm (m_per_px = 12.5 um/px), three
frames 0.05 s apart (dt_frame = 0.05 s) with 2 % noise; a masked patch, one invalid and one
interpolated vector per frame.
"""

from __future__ import annotations

import sys
from pathlib import Path

import h5py
import numpy as np
import scipy.io

M_PER_PX = 12.5e-6  # m/px
DT = 0.05  # s between frames
NX, NY, STEP = 16, 12, 16  # vectors and spacing [px]
H_PX = NY * STEP  # image height [px]
W_PX = NX * STEP  # image width [px]
CENTRE_PX = (136.0, 80.0)  # vortex centre (x, y up) [px]
CORE = 0.5e-3  # m
GAMMA = 5e-6  # circulation [m^2/s]


# --------------------------------------------------------------------------- the field

def vortex(T=3, seed=0):
    """The example vortex in pixel units, y up: dict of X, Y (ny, nx) [px] (rows ascending
    in y), U, V (T, ny, nx) [px/frame], flags (T, ny, nx) (0 valid, 1 invalid, 2 interpolated)
    and mask (T, ny, nx) (1 masked, values 0)."""
    x = STEP / 2 + STEP * np.arange(NX)
    y = STEP / 2 + STEP * np.arange(NY)
    X, Y = np.meshgrid(x, y)
    dx, dy = (X - CENTRE_PX[0]) * M_PER_PX, (Y - CENTRE_PX[1]) * M_PER_PX
    r = np.hypot(dx, dy)
    vt = GAMMA / (2 * np.pi * r) * (1 - np.exp(-(r / CORE) ** 2))  # m/s
    rng = np.random.default_rng(seed)
    to_px = DT / M_PER_PX  # m/s -> px/frame
    U = np.stack([(-vt * dy / r) * to_px * (1 + 0.02 * rng.normal(size=X.shape)) for _ in range(T)])
    V = np.stack([(vt * dx / r) * to_px * (1 + 0.02 * rng.normal(size=X.shape)) for _ in range(T)])
    flags = np.zeros(U.shape, int)
    mask = np.zeros(U.shape, int)
    mask[:, :2, :3] = 1  # a masked corner (bottom left, y up)
    for k in range(T):
        flags[k, 5, 3 + k] = 1  # invalid (an outlier)
        flags[k, 8, 12] = 2  # interpolated
    U[mask == 1] = 0.0
    V[mask == 1] = 0.0
    return {"X": X, "Y": Y, "U": U, "V": V, "flags": flags, "mask": mask}


def image_frame(f):
    """The field in image coordinates (y down from the top, rows from the top of the image):
    y_img = H - y, v_img = -v."""
    return {"X": f["X"][::-1], "Y": H_PX - f["Y"][::-1], "U": f["U"][:, ::-1], "V": -f["V"][:, ::-1],
            "flags": f["flags"][:, ::-1], "mask": f["mask"][:, ::-1]}


def typevector(f, k):
    """PIVlab's vector type: 0 masked, 1 valid, 2 filtered (interpolated); invalid vectors
    are NaN in PIVlab's original stage."""
    return np.where(f["mask"][k] == 1, 0, np.where(f["flags"][k] == 2, 2, 1))


def pivlab_uv(f, k):
    """PIVlab writes masked and invalid vectors as NaN."""
    bad = (f["mask"][k] == 1) | (f["flags"][k] == 1)
    return np.where(bad, np.nan, f["U"][k]), np.where(bad, np.nan, f["V"][k])


# --------------------------------------------------------------------------- writers

def write_openpiv(path, f, k=0, *, old=False, fmt="%.4e", scale=1.0, vscale=1.0):
    """openpiv.tools.save: ``np.savetxt`` of x y u v flags mask, tab separated, header line;
    older versions: x y u v mask (the validation mask, 1 = invalid). Rows from the top of the
    image as OpenPIV's grid is laid out (y up after tools.transform_coordinates)."""
    cols = [f["X"][::-1] * scale, f["Y"][::-1] * scale, f["U"][k][::-1] * vscale, f["V"][k][::-1] * vscale]
    if old:
        cols.append(((f["flags"][k] == 1) | (f["mask"][k] == 1))[::-1].astype(int))
        header = "\t".join("x y u v mask".split())
    else:
        cols += [f["flags"][k][::-1], f["mask"][k][::-1]]
        header = "\t".join("x y u v flags mask".split())
    np.savetxt(path, np.column_stack([c.ravel() for c in cols]), fmt=fmt, delimiter="\t", header=header)


def write_pivlab_ascii(path, f, k=0, *, calibrated=True, header=True, info=True, derivatives=True,
                       crlf=True, fmt="%.8g"):
    """PIVlab ASCII export of frame k (image coordinates, y down; columns x, y, u, v, Vector
    type and, with derivatives, vorticity and magnitude; comma separated, NaN where invalid)."""
    g = image_frame(f)
    u, v = pivlab_uv(g, k)
    cal, calu = (M_PER_PX, M_PER_PX / DT) if calibrated else (1.0, 1.0)
    lu, vu = ("m", "m/s") if calibrated else ("px", "px/frame")
    lines = []
    if info:
        lines += ["PIVlab by W.Th. & E.J.S., ASCII chart output - 24-Dec-2026 10:00:00",
                  f"FRAME: {k + 1}, filenames: img_{k:03d}.tif & img_{k + 1:03d}.tif, conversion factor xy "
                  f"(px -> m): {cal}, conversion factor uv (px/frame -> m/s): {calu}"]
    names = ["x", "y", "u", "v", "Vector type"] + (["vorticity", "magnitude"] if derivatives else [])
    units = [lu, lu, vu, vu, "-"] + (["1/s", vu] if derivatives else [])
    if header:
        lines.append(",".join(f"{n} [{un}]" for n, un in zip(names, units)))
    tv = typevector(g, k)
    for xx, yy, uu, vv, t in zip(g["X"].ravel() * cal, g["Y"].ravel() * cal, u.ravel() * calu,
                                 v.ravel() * calu, tv.ravel()):
        row = [fmt % xx, fmt % yy, fmt % uu, fmt % vv, "%d" % t]
        if derivatives:
            row += ["0.1", fmt % np.hypot(uu, vv)]
        lines.append(",".join("NaN" if r == "nan" else r for r in row))
    Path(path).write_bytes(("\r\n" if crlf else "\n").join(lines).encode() + (b"\r\n" if crlf else b"\n"))


def _cell(items):
    c = np.empty((len(items), 1), dtype=object)
    for i, a in enumerate(items):
        c[i, 0] = a
    return c


def write_pivlab_mat(path, f, *, current_frame=None, stages=("original", "filtered")):
    """PIVlab .mat export (MATLAB v5): "all frames" cell arrays (T, 1), or with
    current_frame=k the same variables as matrices of frame k. Image coordinates [m] (y down)
    and velocities [m/s]; stages not computed are empty."""
    g = image_frame(f)
    T = g["U"].shape[0]
    ks = range(T) if current_frame is None else [current_frame]
    out = {"calxy": M_PER_PX, "calu": M_PER_PX / DT, "calv": M_PER_PX / DT,
           "units": "[m] respectively [m/s]"}
    for stage in ("original", "filtered", "smoothed"):
        us, vs, ts = [], [], []
        for k in ks:
            if stage in stages:
                u, v = pivlab_uv(g, k)
                us.append(u * M_PER_PX / DT)
                vs.append(v * M_PER_PX / DT)
                ts.append(typevector(g, k).astype(float))
            else:
                us.append(np.zeros((0, 0)))
                vs.append(np.zeros((0, 0)))
                ts.append(np.zeros((0, 0)))
        if current_frame is None:
            out[f"u_{stage}"], out[f"v_{stage}"] = _cell(us), _cell(vs)
            if stage != "smoothed":
                out[f"typevector_{stage}"] = _cell(ts)
        else:
            out[f"u_{stage}"], out[f"v_{stage}"] = us[0], vs[0]
            if stage != "smoothed":
                out[f"typevector_{stage}"] = ts[0]
    X, Y = g["X"] * M_PER_PX, g["Y"] * M_PER_PX
    out["x"], out["y"] = (_cell([X] * T), _cell([Y] * T)) if current_frame is None else (X, Y)
    scipy.io.savemat(path, out)


def _v73_put(f, group, name, val, refs, counter):
    """A MATLAB v7.3 variable: column-major (transposed) datasets, cells as object references."""
    if isinstance(val, np.ndarray) and val.dtype == object:
        rs = np.empty(val.shape, dtype=h5py.ref_dtype)
        for idx in np.ndindex(val.shape):
            item = val[idx]
            if id(item) not in counter:  # one dataset per distinct object (MATLAB shares them too)
                nm = f"r{len(counter)}"
                _v73_put(f, refs, nm, item, refs, counter)
                counter[id(item)] = refs[nm].ref
            rs[idx] = counter[id(item)]
        ds = group.create_dataset(name, data=rs.T)
        ds.attrs["MATLAB_class"] = np.bytes_("cell")
    elif isinstance(val, str):
        ds = group.create_dataset(name, data=np.array([ord(c) for c in val], np.uint16).reshape(-1, 1))
        ds.attrs["MATLAB_class"] = np.bytes_("char")
    else:
        a = np.atleast_2d(np.asarray(val, float))
        if a.size == 0:
            ds = group.create_dataset(name, data=np.array([0, 0], np.uint64))
            ds.attrs["MATLAB_empty"] = np.uint8(1)
        else:
            ds = group.create_dataset(name, data=a.T)
        ds.attrs["MATLAB_class"] = np.bytes_("double")


def write_v73(path, variables):
    """A MATLAB v7.3 (HDF5) .mat file of numpy arrays, strings and object arrays (cells)."""
    with h5py.File(path, "w", userblock_size=512) as f:
        refs = f.create_group("#refs#")
        counter = {}  # id of a cell's content -> its reference
        for k, val in variables.items():
            _v73_put(f, f, k, val, refs, counter)
    with open(path, "r+b") as fh:  # MATLAB's 128-byte text header in the user block
        fh.write(b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Thu Dec 24 10:00:00 2026 HDF5 schema 1.00 .")


def write_pivlab_session(path, f, *, calibrated=True, x_left=False, y_up=False, offset=(0.0, 0.0)):
    """PIVlab session file (MATLAB v7.3): resultslist (11 x T cells; rows 1-5 x, y, u, v,
    typevector in image pixels and px/frame, 7-9 filtered u, v, typevector, 10-11 smoothed,
    empty here), the calibration calxy [m/px], calu, calv [(m/s)/(px/frame)], negative along
    an axis that points left (x) or up (y) as PIVlab stores them, the axis directions
    (x_axis_direction 1 right, 2 left; y_axis_direction 1 down, 2 up), the origin
    offset_x_true, offset_y_true [m] and size_of_the_image [height, width] in px."""
    g = image_frame(f)
    T = g["U"].shape[0]
    rl = np.empty((11, T), dtype=object)
    empty = np.zeros((0, 0))
    for k in range(T):
        u, v = pivlab_uv(g, k)
        tv = typevector(g, k).astype(float)
        for i, a in enumerate([g["X"], g["Y"], u, v, tv, empty, u, v, tv, empty, empty]):
            rl[i, k] = a
    cal, calu = (M_PER_PX, M_PER_PX / DT) if calibrated else (1.0, 1.0)
    one = lambda x: np.array([[float(x)]])
    write_v73(path, {"resultslist": rl, "calxy": one(cal), "calu": one(-calu if x_left else calu),
                     "calv": one(-calu if y_up else calu), "x_axis_direction": one(2 if x_left else 1),
                     "y_axis_direction": one(2 if y_up else 1), "offset_x_true": one(offset[0]),
                     "offset_y_true": one(offset[1]), "size_of_the_image": np.array([[H_PX, W_PX]], float),
                     "PIVver": "2.59"})


def write_matpiv(path, f, *, v73=False):
    """MatPIV output saved with ``save``: x, y [m] (world coordinates, y up, rows from the
    top), u, v [m/s] as (ny, nx, T) matrices with NaN where MatPIV's filters removed vectors
    (flagged and masked ones here), and snr, pkh of the last frame's correlation."""
    T = f["U"].shape[0]
    bad = (f["flags"] == 1) | (f["mask"] == 1)
    u = np.where(bad, np.nan, f["U"] * M_PER_PX / DT)[:, ::-1]
    v = np.where(bad, np.nan, f["V"] * M_PER_PX / DT)[:, ::-1]
    snr = np.where(f["flags"] == 2, 1.1, 4.0)[:, ::-1]  # the interpolated vector: a weak correlation
    out = {"x": f["X"][::-1] * M_PER_PX, "y": f["Y"][::-1] * M_PER_PX, "u": np.moveaxis(u, 0, -1),
           "v": np.moveaxis(v, 0, -1), "snr": np.moveaxis(snr, 0, -1), "pkh": np.full((NY, NX, T), 0.6)}
    if v73:
        write_v73(path, out)
    else:
        scipy.io.savemat(path, out)


def write_davis_txt(path, f, k=0, *, fmt="%.6g"):
    """DaVis text export: '#DaVis <version> 2D-vector <spacing> <nx> <ny>' with the units of
    x, y and V, then x y Vx Vy [mm, m/s], tab separated, rows from the top of the image, y up;
    masked and invalid vectors written as 0 0 (disabled)."""
    bad = (f["flags"][k] == 1) | (f["mask"][k] == 1)
    u = np.where(bad, 0.0, f["U"][k] * M_PER_PX / DT)[::-1]
    v = np.where(bad, 0.0, f["V"][k] * M_PER_PX / DT)[::-1]
    head = f'#DaVis 8.4.0 2D-vector {STEP} {NX} {NY} "position" "mm" "position" "mm" "velocity" "m/s"'
    rows = [head] + ["\t".join(fmt % a for a in row) for row in zip(
        f["X"][::-1].ravel() * M_PER_PX * 1e3, f["Y"][::-1].ravel() * M_PER_PX * 1e3, u.ravel(), v.ravel())]
    Path(path).write_text("\n".join(rows) + "\n", encoding="utf-8")


def write_davis_csv(path, f, k=0, *, decimal_comma=True, fmt="%.6g"):
    """DaVis 10 CSV export: 'x [mm];y [mm];Vx [m/s];Vy [m/s];isValid', semicolon separated,
    decimal commas (German locale); invalid vectors with isValid = 0 and their values kept."""
    ok = ~((f["flags"][k] == 1) | (f["mask"][k] == 1))
    cols = [f["X"][::-1] * M_PER_PX * 1e3, f["Y"][::-1] * M_PER_PX * 1e3, f["U"][k][::-1] * M_PER_PX / DT,
            f["V"][k][::-1] * M_PER_PX / DT]
    rows = ["x [mm];y [mm];Vx [m/s];Vy [m/s];isValid"]
    for vals in zip(*(c.ravel() for c in cols), ok[::-1].ravel()):
        txt = [fmt % a for a in vals[:4]] + ["%d" % vals[4]]
        rows.append(";".join(t.replace(".", ",") if decimal_comma else t for t in txt))
    Path(path).write_text("\r\n".join(rows) + "\r\n", encoding="utf-8")


def write_tecplot(path, f, *, frames=None, fmt="%.6g", times=None):
    """Tecplot ASCII, one POINT zone per frame ('ZONE T="Frame k", I=nx, J=ny, F=POINT,
    SOLUTIONTIME=t'), variables x, y [mm], Vx, Vy [m/s] and isValid, as DaVis exports it;
    rows from the bottom (y up, I fastest)."""
    frames = range(f["U"].shape[0]) if frames is None else frames
    lines = ['TITLE = "example vortex"', 'VARIABLES = "x [mm]", "y [mm]", "Vx [m/s]", "Vy [m/s]", "isValid"']
    for n, k in enumerate(frames):
        t = k * DT if times is None else times[n]
        lines.append(f'ZONE T="Frame {k}", I={NX}, J={NY}, F=POINT, SOLUTIONTIME={t:g}')
        ok = ~((f["flags"][k] == 1) | (f["mask"][k] == 1))
        for vals in zip(f["X"].ravel() * M_PER_PX * 1e3, f["Y"].ravel() * M_PER_PX * 1e3,
                        f["U"][k].ravel() * M_PER_PX / DT, f["V"][k].ravel() * M_PER_PX / DT, ok.ravel()):
            lines.append(" ".join(fmt % a for a in vals[:4]) + " %d" % vals[4])
    Path(path).write_text("\n".join(lines) + "\n", encoding="utf-8")


def write_vc7(path, f, k=0, *, y_down=False):
    """A DaVis .vc7 file through LaVision's lvpyio (optional): one frame, the masked and
    invalid vectors masked, scales in mm (y slope negative: rows from the top, y up) and m/s.
    DaVis stores the components along the image's pixel axes; readers multiply them by the
    sign of the axis scale's slope. y_down: a positive y slope (world y pointing down the
    image, offset 0) instead."""
    import lvpyio as lv

    bad = (f["flags"][k] == 1) | (f["mask"][k] == 1)
    a = np.ma.masked_array(np.zeros((NY, NX), dtype=lv.vec2c), mask=np.zeros((NY, NX), bool))
    a["u"] = (f["U"][k] * M_PER_PX / DT)[::-1]
    a["v"] = -(f["V"][k] * M_PER_PX / DT)[::-1]  # stored along the image rows (down); the y scale turns it up
    a.mask = bad[::-1]
    buf = lv.arrays_to_buffer(a)
    fr = buf[0]
    mm = M_PER_PX * 1e3 * STEP  # mm per vector
    fr.scales.x = lv.Scale(mm, 0.0, "mm", "x")
    fr.scales.y = lv.Scale(mm, 0.0, "mm", "y") if y_down else lv.Scale(-mm, H_PX * M_PER_PX * 1e3, "mm", "y")
    fr.scales.i = lv.Scale(1.0, 0.0, "m/s", "velocity")
    lv.write_buffer(buf, str(path))


def main(out=None):
    out = Path(out) if out else Path(__file__).resolve().parent
    f = vortex()
    for k in range(3):
        write_openpiv(out / f"openpiv_exp{k + 1}.txt", f, k)
    write_openpiv(out / "openpiv_old_5col.txt", f, 0, old=True)
    write_pivlab_ascii(out / "pivlab_ascii_0001.txt", f, 0)
    write_pivlab_ascii(out / "pivlab_ascii_px_noheader.txt", f, 0, calibrated=False, header=False, info=False,
                       derivatives=False)
    write_pivlab_mat(out / "pivlab_all_frames.mat", f)
    write_pivlab_mat(out / "pivlab_current_frame.mat", f, current_frame=1)
    write_pivlab_session(out / "pivlab_session.mat", f)
    write_matpiv(out / "matpiv.mat", f)
    write_davis_txt(out / "davis_B00001.txt", f, 0)
    write_davis_csv(out / "davis10_B00001.csv", f, 0)
    write_tecplot(out / "davis_tecplot_3zones.dat", f)
    try:
        write_vc7(out / "davis_B00001.vc7", f, 0)
    except ImportError:
        print("lvpyio not installed (pip install jaxsph[davis]): no .vc7 example written")
    print(f"wrote the examples to {out}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else None)
