"""WCSPH against analytic solutions (float32, the default precision).

Resolutions: channels 20 particles across the gap (10 along each periodic direction);
Taylor-Green 50 x 50 particles, quintic kernel h = dx, Re = 100, c0 = 10 U, particle
shifting beta = 0.5; hydrostatic tank 30 particles deep (2D), 10 deep (3D; measured error 0.0066 at 10, 0.0057 at 12).
"""

import pytest

from jaxsph import validation
from jaxsph import scenes
from jaxsph.cli import main


@pytest.mark.parametrize("case", ["poiseuille", "couette"])
def test_channel_startup_2d(case):
    res = validation.CASES[case](dim=2)
    assert len(res["errors_at_times"]) == 3
    assert res["tolerance"] == 0.01
    assert res["error"] < 0.01, res


@pytest.mark.parametrize("case", ["poiseuille", "couette"])
def test_channel_startup_3d(case):
    res = validation.CASES[case](dim=3)
    assert res["tolerance"] == 0.02
    assert res["error"] < 0.02, res


def test_channel_metric_detects_wrong_viscosity():
    """Guard: the SPH profile at nu is > 2 % of u_max away from the series at 1.1 nu."""
    import numpy as np

    sc = scenes.poiseuille(dim=2)
    (st, _), = validation.run_to_times(sc, (0.1125,))[0]
    nf = sc.static.n_fluid
    y0 = float(np.min(np.asarray(sc.state.particles.r[:nf, 1]))) - 0.5 * sc.static.dx
    y = np.asarray(st.particles.r[:nf, 1], float) - y0
    u = np.asarray(st.particles.v[:nf, 0], float)
    umax = 2e-4 * 1e-3**2 / (8 * 1e-6)
    right = validation.poiseuille_series(y, 0.1125, L=1e-3, nu=1e-6, force=2e-4)
    wrong = validation.poiseuille_series(y, 0.1125, L=1e-3, nu=1.1e-6, force=2e-4)
    assert np.max(np.abs(u - right)) / umax < 0.01
    assert np.max(np.abs(u - wrong)) / umax > 0.02


def test_taylor_green_decay():
    res = validation.fluid.taylor_green(n=50, re=100.0, t_end=1.0)
    assert res["error"] < 0.02, res


def test_taylor_green_decay_with_conserved_volume():
    """The same case with Static.conserve_volume (the plain run's mean density rises 1.4 % by
    t = 1; here it stays put): still within the 2 % tolerance (measured 1.4 %, plain 0.3 %)."""
    res = validation.fluid.taylor_green(n=50, re=100.0, t_end=1.0, conserve_volume=True)
    assert res["error"] < 0.02, res


def test_hydrostatic_tank_2d():
    res = validation.fluid.hydrostatic(dim=2, n=30)
    assert res["error"] < 0.01, res  # every fluid particle, corners and surface included
    assert res["spurious_speed"] < 1e-3, res


def test_hydrostatic_tank_3d():
    res = validation.fluid.hydrostatic(dim=3, n=10)
    assert res["error"] < 0.01, res
    assert res["spurious_speed"] < 1e-3, res


def test_validate_cli_json(capsys):
    import json

    rc = main(["validate", "couette", "--set", "n=12", "--set", "times=0.0225,0.045,0.1125", "--json"])
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert {"case", "metric", "error", "tolerance", "passed"} <= set(out)
    assert out["case"] == "couette" and rc == (0 if out["passed"] else 1)
    # the progress bar goes to stderr, named by the case and counting every step to the last time
    last = cap.err.replace("\r", "\n").strip().splitlines()[-1]
    assert last.startswith("couette") and f"{out['steps']}/{out['steps']}" in last, cap.err


def test_validate_cli_quiet_has_no_progress_bar(capsys):
    main(["validate", "couette", "--set", "n=12", "--set", "times=0.0225", "--json", "--quiet"])
    cap = capsys.readouterr()
    assert cap.err == "" and '"case": "couette"' in cap.out


def test_validate_cli_bad_option(capsys):
    assert main(["validate", "couette", "--set", "viscosity=1"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "viscosity" in err[0]
