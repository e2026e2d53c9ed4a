"""``jaxsph piv inspect`` and ``jaxsph piv profile`` on the example exports."""

from pathlib import Path

import numpy as np
import pytest

from jaxsph import cli
from jaxsph.analysis import piv

EX = Path(__file__).resolve().parents[2] / "examples" / "piv"
PX = ["--m-per-px", "12.5e-6", "--dt-frame", "0.05"]
CORE, GAMMA = 0.5e-3, 5e-6  # the examples' Lamb-Oseen vortex (examples/piv/make_examples.py)


def lamb_oseen(r):
    return GAMMA / (2 * np.pi * r) * (1 - np.exp(-(r / CORE) ** 2))


def test_inspect_reports_what_was_read(capsys):
    assert cli.main(["piv", "inspect", str(EX / "openpiv_exp*.txt")] + PX) == 0
    out = capsys.readouterr().out
    assert "files: 3" in out and "format: openpiv (OpenPIV)" in out and "px, px/frame" in out
    assert "16 x 12 vectors, spacing 0.2 x 0.2 mm" in out
    assert "frames: 3, t = 0..0.1 s" in out
    # per frame: 6 masked + 1 invalid + 1 interpolated (excluded) of 192
    assert "vectors: 576: valid 552, invalid 24, interpolated 3 (excluded)" in out
    assert "vortex centre: (1.699, 1.001) mm" in out  # (1.7, 1.0) mm and 2 % noise and "counter-clockwise" in out
    assert cli.main(["piv", "inspect", str(EX / "pivlab_session.mat"), "--accept-interpolated"]) == 0
    out = capsys.readouterr().out
    assert "y axis: down (turned up)" in out and "valid 555" in out and "(kept)" in out


@pytest.mark.parametrize("files,extra", [("openpiv_exp*.txt", PX), ("pivlab_all_frames.mat", []),
                                         ("davis_tecplot_3zones.dat", [])])
def test_profile_matches_the_vortex_and_is_a_campaign_profile(tmp_path, capsys, files, extra):
    out, rad = tmp_path / "profile.csv", tmp_path / "radial.csv"
    rc = cli.main(["piv", "profile", str(EX / files), "--out", str(out), "--radial-out", str(rad),
                   "--bin", "0.2 mm"] + extra)
    assert rc == 0, capsys.readouterr().err
    prof, radial = piv.read_profile(out), piv.read_profile(rad)  # what a kind = "profile" campaign reads
    assert prof.r.size >= 4 and prof.sigma is not None and np.all(prof.sigma > 0)
    # annulus means of V(r) against V at the mean radius: the curvature of V within a 0.2 mm bin
    # and the 2 % noise allow 6 % beyond the innermost bin
    np.testing.assert_allclose(prof.V[1:], lamb_oseen(prof.r[1:]), rtol=0.06)
    assert np.all(np.abs(radial.V) < 0.05 * prof.V.max())  # a vortex: no radial flow
    # the error bars are the spread over the 3 frames: ~2 % noise / sqrt(3 frames x vectors per bin)
    assert np.all(prof.sigma < 0.02 * prof.V.max())


def test_profile_with_a_given_centre_in_file_units(tmp_path, capsys):
    out = tmp_path / "p.csv"
    # PIVlab: image coordinates, y down; the centre 1.0 mm from the bottom is 1.4 mm from the top
    assert cli.main(["piv", "profile", str(EX / "pivlab_all_frames.mat"), "--out", str(out),
                     "--centre", "1.7e-3", "1.4e-3"]) == 0
    assert "centre (1.7, -1.4) mm" in capsys.readouterr().out
    p = piv.read_profile(out)
    np.testing.assert_allclose(p.V[1:], lamb_oseen(p.r[1:]), rtol=0.06)
