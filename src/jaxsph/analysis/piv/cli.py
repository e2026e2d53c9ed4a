"""``jaxsph piv``: what a PIV export holds, and its radial velocity profiles.

    jaxsph piv inspect FILES... [reading options]
    jaxsph piv profile FILES... --out profile.csv [--radial-out radial.csv] [--centre X Y] [--bin W]

FILES: files or globs (quote them: ``"piv/exp_*.txt"``), a glob's matches sorted naturally.
The reading options are the campaign's [data] keys (docs/piv.md). ``profile`` writes the
azimuthal velocity V_theta(r) about the vortex centre (found from the vorticity, or given in
the file's own coordinates and length unit) as the CSV a campaign reads (``[data] kind =
"profile"``, columns r [mm], V [mm/s], sigma [mm/s]: the spread over frames), and with
``--radial-out`` the radial velocity V_r(r) in the same layout.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from jaxsph import units
from jaxsph.analysis import piv
from jaxsph.analysis.piv import profile as piv_profile
from jaxsph.errors import ConfigError, InputError

EXAMPLES = """examples:
  jaxsph piv inspect examples/piv/pivlab_all_frames.mat
  jaxsph piv inspect "examples/piv/openpiv_exp*.txt" --m-per-px 12.5e-6 --dt-frame 0.05
  jaxsph piv profile "examples/piv/openpiv_exp*.txt" --m-per-px 12.5e-6 --dt-frame 0.05 --out profile.csv"""


def _reading_options(p):
    p.add_argument("files", nargs="+", metavar="FILES", help="PIV files or globs (quoted)")
    p.add_argument("--format", choices=piv.FORMATS, default="auto", help="file format (default: detected)")
    p.add_argument("--length-unit", default=None, help="length unit of files without units (m, mm, um, px)")
    p.add_argument("--velocity-unit", default=None, help="velocity unit of files without units (m/s, mm/s, "
                                                         "px/frame, ...)")
    p.add_argument("--m-per-px", type=float, default=None, metavar="M", help="image scale [m/px]")
    p.add_argument("--dt-frame", type=float, default=None, metavar="S",
                   help="time between frames [s] (px/frame units, frame times of a series)")
    p.add_argument("--fps", type=float, default=None, help="frames per second [1/s] (instead of --dt-frame)")
    p.add_argument("--y-axis", choices=piv.Y_AXES, default="auto",
                   help="y direction of the file (down: image rows, turned up on reading; default: the format's)")
    p.add_argument("--accept-interpolated", action="store_true",
                   help="keep vectors the PIV tool interpolated or replaced (default: excluded)")
    p.add_argument("--stage", choices=("original", "filtered", "smoothed"), default=None,
                   help="PIVlab .mat stage (default: smoothed, else filtered, else original)")


def add_arguments(parser):
    """Arguments of ``jaxsph piv``: the sub-subcommands inspect and profile."""
    parser.formatter_class = argparse.RawDescriptionHelpFormatter
    parser.epilog = EXAMPLES
    sub = parser.add_subparsers(dest="piv_command", required=True, metavar="{inspect,profile}")
    ins = sub.add_parser("inspect", help="what was read: format, grid, units, valid / invalid / interpolated "
                                         "vectors, frames and times", description="Say what PIV files hold.",
                         epilog=EXAMPLES, formatter_class=argparse.RawDescriptionHelpFormatter)
    _reading_options(ins)
    prof = sub.add_parser("profile", help="azimuthal (and radial) velocity profiles about the vortex centre, "
                                          "as the CSV a campaign reads",
                          description="Radial profiles of PIV files about the vortex centre.", epilog=EXAMPLES,
                          formatter_class=argparse.RawDescriptionHelpFormatter)
    _reading_options(prof)
    prof.add_argument("--out", required=True, help="V_theta(r) CSV to write (r [mm], V [mm/s], sigma [mm/s])")
    prof.add_argument("--radial-out", default=None, help="also write V_r(r) to this CSV (same columns)")
    prof.add_argument("--centre", nargs=2, type=float, default=None, metavar=("X", "Y"),
                      help="vortex centre in the file's coordinates and length unit (default: found from the "
                           "vorticity)")
    prof.add_argument("--bin", default=None, metavar="WIDTH",
                      help="radial bin width, e.g. '0.2 mm' (bare number in m; default: the grid spacing)")
    prof.add_argument("--r-max", default=None, metavar="R",
                      help="outer radius, e.g. '2 mm' (default: the distance from the centre to the nearest "
                           "edge of the field)")


def _read(args):
    return piv.read_field(args.files if len(args.files) > 1 else args.files[0], format=args.format,
                          y_axis=args.y_axis, length_unit=args.length_unit, velocity_unit=args.velocity_unit,
                          m_per_px=args.m_per_px, dt_frame=args.dt_frame, fps=args.fps,
                          accept_interpolated=args.accept_interpolated, stage=args.stage)


def _mm(a):
    return f"{1e3 * a:.4g}"


def inspect(field) -> list:
    """The lines ``jaxsph piv inspect`` prints for a field."""
    from jaxsph.analysis import observe

    m = field.meta
    files = m.get("files", [field.source])
    c = m["counts"]
    nx, ny = field.shape[1], field.shape[0]
    hx = np.diff(field.x).mean() if nx > 1 else float("nan")
    hy = np.diff(field.y).mean() if ny > 1 else float("nan")
    lines = [f"files: {len(files)} ({files[0]}{' .. ' + files[-1] if len(files) > 1 else ''})",
             f"format: {m.get('format')} ({m.get('tool', 'generic table')}); units: "
             f"{m.get('length_unit')}, {m.get('velocity_unit')}; y axis: {m.get('y_axis')}"
             + (" (turned up)" if m.get("y_axis") == "down" else ""),
             f"grid: {nx} x {ny} vectors, spacing {_mm(hx)} x {_mm(hy)} mm, x {_mm(field.x[0])}..{_mm(field.x[-1])} "
             f"mm, y {_mm(field.y[0])}..{_mm(field.y[-1])} mm"]
    if field.times is not None and field.n_frames > 1:
        lines.append(f"frames: {field.n_frames}, t = {field.times[0]:.6g}..{field.times[-1]:.6g} s "
                     f"(mean interval {np.diff(field.times).mean():.6g} s)")
    else:
        lines.append(f"frames: {field.n_frames}" + ("" if field.times is None else f", t = {field.times[0]:.6g} s")
                     + ("" if field.times is not None else ", no frame times (give --dt-frame or --fps)"))
    lines.append(f"vectors: {c['vectors']}: valid {c['valid']}, invalid {c['invalid']}, interpolated "
                 f"{c['interpolated']} ({'kept' if m.get('accept_interpolated') else 'excluded'})")
    speed = np.hypot(field.u, field.v)[field.mask]
    lines.append(f"speed of the valid vectors: median {_mm(np.median(speed))} mm/s, max {_mm(speed.max())} mm/s")
    try:
        xc, yc, W = observe.find_vortex_centre(field)
        lines.append(f"vortex centre: ({_mm(xc)}, {_mm(yc)}) mm, rotation rate {W:.4g} 1/s "
                     f"({'counter-clockwise' if W > 0 else 'clockwise'} seen with y up)")
    except InputError as exc:
        lines.append(f"vortex centre: none found ({str(exc).split(': ', 1)[-1]})")
    return lines


def _length(text, name):
    """A length option: '0.2 mm', or a bare number in m."""
    return float(text) if _is_float(text) else units.parse_quantity(text, "length", name)


def _is_float(text):
    try:
        float(text)
        return True
    except ValueError:
        return False


def profile(args):
    from jaxsph.analysis import observe

    for opt, target in (("--out", args.out), ("--radial-out", args.radial_out)):
        if target is not None and not Path(target).resolve().parent.is_dir():
            raise ConfigError(f"{opt} {target}: folder {Path(target).resolve().parent} does not exist")
    field = _read(args)
    if args.centre is None:
        xc, yc, _ = observe.find_vortex_centre(field)
    else:
        xc, yc = piv_profile.centre_from_file(field, args.centre, args.m_per_px)
    h = max(np.diff(field.x).mean() if field.x.size > 1 else 0, np.diff(field.y).mean() if field.y.size > 1 else 0)
    width = _length(args.bin, "--bin") if args.bin is not None else h
    r_max = _length(args.r_max, "--r-max") if args.r_max is not None else \
        min(xc - field.x[0], field.x[-1] - xc, yc - field.y[0], field.y[-1] - yc)
    if not width > 0:
        raise ConfigError(f"--bin: must be > 0 m, got {width:g} m")
    if not r_max > width:
        raise ConfigError(f"--r-max: {r_max:.3g} m leaves no bin of width {width:.3g} m (the centre is "
                          f"{'near the edge of the field' if args.r_max is None else 'given too close'}); "
                          f"give --r-max or a narrower --bin")
    edges = np.arange(0.0, r_max + 1e-9 * r_max, width)
    vt, vr = piv_profile.field_profiles(field, edges, (xc, yc))
    note = (f"azimuthal velocity (counter-clockwise > 0, y up) about ({_mm(xc)}, {_mm(yc)}) mm of {field.source}; "
            f"sigma: {'standard error over ' + str(field.n_frames) + ' frames' if field.n_frames > 1 else 'standard error of the vectors in a bin (one frame)'}")
    try:
        written = [str(piv.write_profile(args.out, vt, comment=f"jaxsph piv profile: {note}"))]
        if args.radial_out:
            written.append(str(piv.write_profile(args.radial_out, vr, comment="jaxsph piv profile: radial "
                                                 "velocity (outwards > 0) " + note.split(" ", 2)[2])))
    except OSError as exc:
        raise ConfigError(f"--out: cannot write {exc.filename or args.out} ({exc.strerror or exc})") from None
    print(f"jaxsph piv profile: centre ({_mm(xc)}, {_mm(yc)}) mm, {vt.r.size} bins of {_mm(width)} mm up to "
          f"r = {_mm(edges[-1])} mm, {field.n_frames} frame(s)")
    print("   r[mm]   V_theta[mm/s]   sigma      V_r[mm/s]   sigma")
    for k in range(vt.r.size):
        st = "" if vt.sigma is None else f"{1e3 * vt.sigma[k]:9.4f}"
        sr = "" if vr.sigma is None else f"{1e3 * vr.sigma[k]:9.4f}"
        print(f"{1e3 * vt.r[k]:8.4f} {1e3 * vt.V[k]:14.5f} {st:>9} {1e3 * vr.V[k]:12.5f} {sr:>9}")
    print(f"wrote {', '.join(written)}")
    return 0


def main(args) -> int:
    """``jaxsph piv inspect`` / ``jaxsph piv profile``."""
    if args.piv_command == "inspect":
        field = _read(args)
        for line in inspect(field):
            print(line)
        return 0
    return profile(args)
