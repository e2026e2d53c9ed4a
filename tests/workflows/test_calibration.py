"""Calibration layer: optimisers, Gauss-Newton errors, gradients, twin experiments, configs.

Twin experiments: data are made by the reduced roller model at known (alpha_s, alpha_t,
alpha_r) through the same observation operator (radial profiles of V_theta, V_r and |v|
from windows started at independent seeds), with Gaussian noise of known sigma added;
the fit starts 30-50 % away. Pass criteria: each parameter within 3 % of the truth and
within 3 reported standard errors.
"""

import textwrap
from pathlib import Path

import h5py
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import calibration as C
from jaxsph import cli, reduced
from jaxsph.analysis import observables, piv
from jaxsph.scenes import roller_cases

TRUTH = {"alpha_s": 0.3, "alpha_t": 1.131e-6, "alpha_r": 5.429e-15}
CHEAP = "steps_per_period = 20\nn_sub = 5"  # coarser steps: gradient tests only
R_GRID = np.round(np.arange(0.2, 1.65, 0.2), 3) * 1e-3


def _assert_loss_gradient_matches_fd(prob, specs, h=1e-6, rtol=1e-3):
    """d loss/d z (unconstrained coordinates, at the start values) against central differences."""
    f = jax.jit(lambda z: prob.loss(C.to_physical(specs, z)))
    z0 = C.to_unconstrained(specs, {s.name: s.init for s in specs}, jnp.float64)
    g = np.asarray(jax.jit(jax.grad(lambda z: prob.loss(C.to_physical(specs, z))))(z0))
    for k in range(z0.size):
        e = jnp.zeros_like(z0).at[k].set(h)
        fd = (float(f(z0 + e)) - float(f(z0 - e))) / (2 * h)
        assert abs(g[k] - fd) <= rtol * abs(fd), (specs[k].name, g[k], fd)


def small_campaign(tmp_path, *, n=12, n_windows=3, init=None, method="lbfgs", steps=25,
                   truth=TRUTH, extra_fit="", write_data=True, sigma=2e-5, seed=1, dtype=None,
                   model_extra="", phi_r_sigma=None):
    """A small rollers campaign in tmp_path; data generated at ``truth`` (+ noise sigma).

    phi_r_sigma: also use the rotational order phi_R as a target, its datum the model value
    at the truth plus Gaussian noise of this sigma (written into [data])."""
    init = init or {"alpha_s": 0.42, "alpha_t": 0.7 * truth["alpha_t"], "alpha_r": 1.4 * truth["alpha_r"]}
    params = "".join(textwrap.dedent(f"""
        [params.{k}]
        init = {init[k]!r}
        transform = "{'bounded' if k == 'alpha_s' else 'log'}"
        {'lower = 0.01' if k == 'alpha_s' else ''}
        {'upper = 1.0' if k == 'alpha_s' else ''}
        truth = {truth[k]!r}
        """) for k in init)
    toml = textwrap.dedent(f"""
        name = "twin"
        [model]
        n = {n}
        noise = 0.5
        disc_radius = 1.6e-3
        seed = 0
        {model_extra}
        [windows]
        starts = "seeds"
        spinup_periods = 0
        n_windows = {n_windows}
        relax_periods = 0
        observe_periods = 1
        [data]
        path = "v_theta.csv"
        radial_path = "v_r.csv"
        speed_path = "speed.csv"
        PHI_R_LINES
        [observable]
        width = 1.5e-4
        frames_per_period = 4
        [fit]
        method = "{method}"
        steps = {steps}
        tol = 1e-6
        {extra_fit}
        """) + params
    p = tmp_path / "twin.toml"
    p.write_text(toml.replace("PHI_R_LINES", ""))
    if write_data:
        camp = C.load_campaign(p, require_data=False)
        dummy = {c: piv.RadialProfile(R_GRID, np.zeros_like(R_GRID), None, "", {}) for c in C.COMPONENTS}
        fwd = C.Forward(camp, dummy, spin_params=truth, dtype=dtype)
        fwd.with_phi_r = phi_r_sigma is not None  # phi_R appended as the last entry
        pred = np.asarray(jax.jit(fwd.predict)(truth), float)
        rng = np.random.default_rng(seed)
        if phi_r_sigma is not None:
            phi = float(np.clip(pred[-1] + phi_r_sigma * rng.normal(), -1, 1))
            pred = pred[:-1]
            p.write_text(toml.replace("PHI_R_LINES", f"phi_R = {phi!r}\nphi_R_sigma = {phi_r_sigma!r}"))
        noisy = pred + sigma * rng.normal(size=pred.shape)
        k = R_GRID.size
        for i, name in enumerate(("v_theta", "v_r", "speed")):
            piv.write_profile(tmp_path / f"{name}.csv", piv.RadialProfile(
                R_GRID, noisy[i * k:(i + 1) * k], np.full(k, sigma), "", {}))
    return p


# ----------------------------------------------------------------------------- core pieces

@pytest.mark.parametrize("transform,init,kw", [("log", 2.0, {}), ("bounded", 0.4, dict(lower=0.0, upper=1.0)),
                                               ("identity", -3.0, {})])
def test_transforms_roundtrip_and_bounds(transform, init, kw):
    s = C.ParamSpec("p", init, transform, **kw)
    z = s.to_z(jnp.asarray(init))
    np.testing.assert_allclose(s.from_z(z), init, rtol=1e-6)
    if transform == "bounded":
        assert 0.0 < float(s.from_z(60.0)) <= 1.0 and 0.0 <= float(s.from_z(-60.0)) < 1.0
    if transform == "log":
        assert float(s.from_z(-80.0)) > 0


@pytest.mark.parametrize("method,kw", [("lbfgs", {}), ("adam", dict(learning_rate=0.1, steps=400))])
def test_fit_quadratic_both_optimisers(method, kw):
    # minimum at a = 3 (log transform), b = 0.25 (bounded in (0, 1)), from 40-50 % away
    specs = [C.ParamSpec("a", 4.5, "log"), C.ParamSpec("b", 0.36, "bounded", lower=0.0, upper=1.0)]
    loss = lambda p: (p["a"] / 3.0 - 1.0) ** 2 + 10.0 * (p["b"] - 0.25) ** 2
    tr = C.fit(loss, specs, method=method, progress=False, **({"steps": 60} | kw))
    assert tr.values["a"] == pytest.approx(3.0, rel=1e-3)
    assert tr.values["b"] == pytest.approx(0.25, rel=1e-3)
    assert tr.loss_history[-1] < 1e-6 * tr.loss_history[0]


def test_fit_stops_on_the_gradient_norm():
    """With gtol the fit stops at the first iterate whose gradient norm (in z) is <= gtol, says
    so, and is then already near the minimum; with gtol = 0 it iterates on to the loss test."""
    specs = [C.ParamSpec("a", 4.5, "log"), C.ParamSpec("b", 0.36, "bounded", lower=0.0, upper=1.0)]
    loss = lambda p: (p["a"] / 3.0 - 1.0) ** 2 + 10.0 * (p["b"] - 0.25) ** 2
    loose = C.fit(loss, specs, steps=60, tol=1e-12, gtol=1e-2, progress=False)
    full = C.fit(loss, specs, steps=60, tol=1e-12, gtol=0.0, progress=False)
    assert loose.converged and "gradient norm" in loose.reason and "fit.gtol" in loose.reason
    g = loose.grad_norm_history
    assert g[-2] <= 1e-2 and np.all(g[:-2] > 1e-2)  # the stopping iterate is the first below gtol
    assert len(loose.loss_history) < len(full.loss_history)
    assert loose.values["a"] == pytest.approx(3.0, rel=2e-2)
    assert loose.values["b"] == pytest.approx(0.25, rel=2e-2)
    assert "gradient norm" not in full.reason


def test_gauss_newton_matches_linear_least_squares(x64):
    # y = a x + b with known noise: GN covariance must equal the exact OLS covariance
    rng = np.random.default_rng(0)
    x = np.linspace(0, 1, 40)
    sig = 0.1
    y = 2.0 * x + 0.5 + sig * rng.normal(size=x.size)
    A = np.column_stack([x, np.ones_like(x)])
    coef, *_ = np.linalg.lstsq(A, y, rcond=None)
    specs = [C.ParamSpec("a", 1.0, "identity"), C.ParamSpec("b", 1.0, "identity")]
    res_fn = lambda p, s: (p["a"] * x + p["b"] - y) / s
    vals = {"a": coef[0], "b": coef[1]}
    se, cov, chi2, _ = C.gauss_newton(lambda p: res_fn(p, sig), specs, vals, sigma_given=True)
    np.testing.assert_allclose(cov, sig**2 * np.linalg.inv(A.T @ A), rtol=1e-10)
    se2, cov2, chi2b, _ = C.gauss_newton(lambda p: res_fn(p, 1.0), specs, vals, sigma_given=False)
    s2 = np.sum((A @ coef - y) ** 2) / (x.size - 2)
    np.testing.assert_allclose(cov2, s2 * np.linalg.inv(A.T @ A), rtol=1e-10)
    assert chi2 == pytest.approx(s2 / sig**2, rel=1e-10)


def test_weighted_residuals_exclude_nan_and_masked():
    pred = jnp.array([1.0, 2.0, 3.0, 4.0])
    data = jnp.array([1.5, jnp.nan, 2.0, 0.0])
    r, n = C.weighted_residuals(pred, data, jnp.array([0.5, 1.0, 1.0, 1.0]), jnp.array([True, True, True, False]))
    np.testing.assert_allclose(r, [-1.0, 0.0, 1.0, 0.0])
    assert int(n) == 2
    g = jax.grad(lambda p: jnp.sum(C.weighted_residuals(p, data)[0] ** 2))(pred)
    assert np.all(np.isfinite(g)) and float(g[1]) == 0.0


def test_save_result_atomic(tmp_path, monkeypatch):
    res = C.FitResult(names=["a"], values=np.array([1.0]), stderr=np.array([0.1]), cov=np.eye(1) * 0.01,
                      init=np.array([1.4]), loss_history=np.array([2.0, 1.0]), chi2_red=1.0,
                      n_data=3, sigma_given=True, method="lbfgs", converged=True, wall_s=1.0)
    curves = {"x": np.arange(3.0), "data": np.ones(3), "sigma": np.ones(3) * 0.1,
              "model_init": np.zeros(3), "model_fit": np.ones(3), "x_units": "m", "y_units": "m/s"}
    h5p, png = C.save_result(tmp_path / "out", res, curves, campaign="t")
    with h5py.File(h5p) as f:
        np.testing.assert_allclose(f["values"][()], [1.0])
        np.testing.assert_allclose(f["stderr"][()], [0.1])
    assert png.stat().st_size > 1000
    # a crash while writing leaves neither a result.h5 nor a partial file behind
    out2 = tmp_path / "crash"

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(h5py.File, "create_dataset", boom)
    with pytest.raises(RuntimeError):
        C.save_result(out2, res, curves, campaign="t")
    assert list(out2.iterdir()) == []


# ----------------------------------------------------------------------------- gradients

def test_loss_gradient_matches_central_differences(tmp_path, x64):
    """d loss / d z (z = transformed parameters) vs central differences, float64, on the
    calibration's windows. Tolerance 1e-3 relative per parameter; step 1e-6 in z. The loss
    includes the rotational-order target phi_R; its residual is checked against
    observables.rotational_order of the windows' trajectories."""
    p = small_campaign(tmp_path, n=6, n_windows=2, dtype=jnp.float64, model_extra=CHEAP, phi_r_sigma=0.05)
    camp = C.load_campaign(p)
    prob = C.Problem(camp, dtype=jnp.float64)
    assert prob.target.dtype == jnp.float64
    specs = camp.specs
    # phi_R: the last residual is (mean signed phi_R over observed frames and windows - datum)/sigma
    assert prob.forward.with_phi_r and prob.n_valid == 3 * R_GRID.size + 1
    theta = {s.name: s.init for s in specs}
    pars = prob.forward.params(theta)
    trajs = [reduced.simulate(jax.tree_util.tree_map(lambda a: a[w], prob.forward.starts), pars,
                              prob.forward.static)[1] for w in range(2)]
    phi = np.mean([np.asarray(observables.rotational_order(t.r, t.v)) for t in trajs])
    r_last = float(prob.residuals(theta)[-1])
    assert r_last == pytest.approx((phi - camp.data["phi_R"]) / 0.05, rel=1e-9, abs=1e-12)
    _assert_loss_gradient_matches_fd(prob, specs)


def test_grad_of_vmapped_loss_equals_member_gradients(tmp_path, x64):
    p = small_campaign(tmp_path, n=6, n_windows=2, dtype=jnp.float64, model_extra=CHEAP)
    camp = C.load_campaign(p)
    prob = C.Problem(camp, dtype=jnp.float64)
    specs = camp.specs
    lz = lambda z: prob.loss(C.to_physical(specs, z))
    z0 = C.to_unconstrained(specs, {s.name: s.init for s in specs}, jnp.float64)
    Z = jnp.stack([z0, z0 + jnp.array([0.2, -0.1, 0.05]), z0 - jnp.array([0.1, 0.2, -0.15])])
    gb = jax.jit(jax.grad(lambda Z: jnp.sum(jax.vmap(lz)(Z))))(Z)
    g1 = jax.jit(jax.grad(lz))
    for b in range(Z.shape[0]):
        np.testing.assert_allclose(gb[b], g1(Z[b]), rtol=1e-9, atol=0)


# ----------------------------------------------------------------------------- twin experiments

def _check_recovery(res, truth, rel=0.03, nsig=3.0):
    for n, v, e in zip(res.names, res.values, res.stderr):
        t = truth[n]
        assert abs(v - t) <= rel * abs(t), f"{n}: fitted {v:.5g}, truth {t:.5g} ({100 * (v - t) / t:+.2f} %)"
        assert abs(v - t) <= nsig * e, f"{n}: error {v - t:.3g} not covered by {nsig} x stderr {e:.3g}"


def test_twin_experiment_recovers_all_three(tmp_path):
    """Profiles V_theta, V_r, |v| plus the rotational order phi_R (sigma 0.02) as targets."""
    p = small_campaign(tmp_path, n=10, steps=20, phi_r_sigma=0.02)
    camp = C.load_campaign(p)
    res, curves = C.run_campaign(camp, progress=False)
    _check_recovery(res, TRUTH)
    assert res.sigma_given and 0.2 < res.chi2_red < 3.0
    e = res.extra
    assert abs(e["phi_R_fit"] - e["phi_R_data"]) < 3 * e["phi_R_sigma"], e
    assert curves["data"].size == 3 * R_GRID.size  # phi_R is not plotted as a profile point


@pytest.mark.slow
@pytest.mark.parametrize("truth,init", [
    ({"alpha_s": 0.25, "alpha_t": 1.5e-6, "alpha_r": 4.0e-15},
     {"alpha_s": 0.35, "alpha_t": 0.9e-6, "alpha_r": 5.6e-15}),
    ({"alpha_s": 0.35, "alpha_t": 0.8e-6, "alpha_r": 7.0e-15},
     {"alpha_s": 0.21, "alpha_t": 1.2e-6, "alpha_r": 4.5e-15}),
    ({"alpha_s": 0.3, "alpha_t": 1.131e-6, "alpha_r": 5.429e-15},
     {"alpha_s": 0.18, "alpha_t": 1.6e-6, "alpha_r": 3.5e-15}),
])
def test_twin_experiments_several_parameter_sets(tmp_path, truth, init):
    p = small_campaign(tmp_path, truth=truth, init=init, steps=40)
    res, _ = C.run_campaign(C.load_campaign(p), progress=False)
    _check_recovery(res, truth)


@pytest.mark.slow
def test_twin_experiment_adam_with_clipping(tmp_path):
    p = small_campaign(tmp_path, method="adam", steps=150, extra_fit="learning_rate = 0.05\nclip_norm = 1.0",
                       init={"alpha_s": 0.4, "alpha_t": 0.8 * TRUTH["alpha_t"], "alpha_r": 1.3 * TRUTH["alpha_r"]})
    res, _ = C.run_campaign(C.load_campaign(p), progress=False)
    # Adam ends less precisely than L-BFGS: 3 % still required, coverage not required
    for n, v in zip(res.names, res.values):
        assert abs(v - TRUTH[n]) <= 0.03 * TRUTH[n], (n, v)


# ----------------------------------------------------------------------------- configs via the CLI

def _cli(argv):
    try:
        return cli.main(argv)
    except ModuleNotFoundError as exc:  # another subcommand's module not written yet
        pytest.skip(f"jaxsph.cli cannot build its parser yet: {exc}")


BAD = [
    ("unknown top-level key", "[fitt]\nsteps = 3\n", "fitt"),
    ("unknown key in a table", "[fit]\nmethod = \"lbfgs\"\nstep = 3\n", "fit.step"),
    ("wrong type", "[fit]\nsteps = \"many\"\n", "fit.steps"),
    ("unknown method", "[fit]\nmethod = \"newton\"\n", "fit.method"),
    ("unphysical model value", "[model]\nn = -4\n", "model.n"),
    ("unknown model key", "[model]\nwarp = 9\n", "model.warp"),
    ("unknown parameter", "[params.viscosity]\ninit = 1e-3\n", "params.viscosity"),
    ("non-positive drag", "[params.alpha_t]\ninit = -1e-6\n", "params.alpha_t.init"),
    ("bounded start outside bounds", "[params.alpha_s]\ninit = 1.5\ntransform = \"bounded\"\nlower = 0.0\nupper = 1.0\n",
     "params.alpha_s.init"),
    ("missing data file", "[data]\npath = \"nowhere.csv\"\n", "data.path"),
    ("frames not dividing period", "[observable]\nframes_per_period = 7\n", "frames_per_period"),
    ("phi_R outside [-1, 1]", "[data]\npath = \"d.csv\"\nphi_R = 1.5\nphi_R_sigma = 0.1\n", "data.phi_R"),
    ("phi_R without its sigma", "[data]\npath = \"d.csv\"\nphi_R = 0.5\n", "data.phi_R_sigma"),
    ("phi_R sigma not positive", "[data]\npath = \"d.csv\"\nphi_R = 0.5\nphi_R_sigma = 0.0\n", "data.phi_R_sigma"),
    ("old name radius_um", "[model]\nradius_um = 60.0\n", "model.radius_um: renamed to model.radius (length"),
    ("old name h0_oe", "[model]\nh0_oe = 50.0\n", "model.h0_oe: renamed to model.H0 (field"),
    ("old name moment_emu", "[model]\nmoment_emu = 2e-5\n", "model.moment_emu: renamed to model.moment (moment"),
    ("unknown unit", "[model]\nradius = \"60 parsec\"\n", "model.radius: unknown length unit 'parsec'"),
    ("quantity of the wrong kind", "[model]\nH0 = \"50 um\"\n", "model.H0: unknown field unit 'um'"),
    ("track key in a rollers campaign", "[model]\ntilt = 30.0\n", "model.tilt: unknown key; allowed: n, f, H0"),
    ("window ranges", "[windows]\nspinup_periods = -1\n", "windows.spinup_periods: must be >= 0"),
    ("missing data path", "[data]\nkind = \"profile\"\n", "data.path: missing required key"),
    ("init not a number", "[params.alpha_t]\ninit = \"big\"\n", "params.alpha_t.init: must be a number"),
    ("unknown transform", "[params.alpha_t]\ninit = 1e-6\ntransform = \"exp\"\n",
     "params.alpha_t.transform: must be one of 'log', 'bounded', 'identity'"),
    ("unknown params key", "[params.alpha_s]\ninit = 0.4\nstart = 1\n", "params.alpha_s.start: unknown key"),
]


@pytest.mark.parametrize("label,snippet,key", BAD, ids=[b[0] for b in BAD])
def test_bad_campaign_configs_exit_2_with_one_line(tmp_path, capsys, label, snippet, key):
    (tmp_path / "d.csv").write_text("r [mm],V [mm/s]\n0.5,1.0\n1.0,2.0\n")
    tables = {"data": "[data]\npath = \"d.csv\"\n", "params": "[params.alpha_s]\ninit = 0.4\n"
              "transform = \"bounded\"\nlower = 0.0\nupper = 1.0\n"}
    head = snippet.split("\n", 1)[0]
    if head == "[data]":
        tables.pop("data")
    if head.startswith("[params."):
        tables.pop("params")
    text = snippet + "".join(tables.values())
    p = tmp_path / "bad.toml"
    p.write_text(text)
    rc = _cli(["calibrate", str(p), "--no-progress", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and key in err[0], err
    assert not (tmp_path / "o" / "result.h5").exists()


def test_model_quantities_become_the_scene_keywords(tmp_path):
    """[model] takes the sweep's names and units; Campaign.model holds the keyword arguments of
    reduced.rollers_scene, so that the scene converts them back to the same SI values."""
    (tmp_path / "d.csv").write_text("r [mm],V [mm/s]\n0.5,1.0\n1.0,2.0\n")
    tail = '[data]\npath = "d.csv"\n[params.alpha_t]\ninit = 1e-6\n'
    for model in ('radius = "60 um"\nH0 = "50 Oe"\nmoment = "2e-5 emu"\nf = "40 Hz"\ndisc_radius = "2 mm"',
                  'radius = {value = 60, unit = "um"}\nH0 = 50\nmoment = "2e-8 A m^2"\nf = 40\ndisc_radius = 2e-3'):
        (tmp_path / "c.toml").write_text("[model]\n" + model + "\n" + tail)
        camp = C.load_campaign(tmp_path / "c.toml")
        assert camp.model == {"radius_um": 60.0, "h0_oe": 50.0, "moment_emu": pytest.approx(2e-5, rel=1e-15),
                              "f": 40.0, "disc_radius": 2e-3}
    # a bare SI radius keeps its exact value through the scene's um -> m conversion
    (tmp_path / "c.toml").write_text("[model]\nradius = 6e-5\n" + tail)
    assert C.load_campaign(tmp_path / "c.toml").model["radius_um"] * 1e-6 == 6e-5
    bundled = C.load_campaign(Path(__file__).resolve().parents[2] / "calibrate" / "rollers_vortex.toml")
    assert bundled.model == {"n": 32, "f": 40.0, "h0_oe": 50.0, "radius_um": 60.0, "moment_emu": 2e-5,
                             "noise": 0.5, "disc_radius": 2e-3, "seed": 0, "steps_per_period": 40, "n_sub": 10}


def test_campaign_file_not_found(tmp_path, capsys):
    rc = _cli(["calibrate", str(tmp_path / "absent.toml")])
    assert rc == 2
    assert "not found" in capsys.readouterr().err


# ----------------------------------------------------------------------------- non-finite runs

def test_fit_raises_on_non_finite_gradient():
    """A finite loss with an infinite gradient (sqrt at its kink) stops the fit with a
    FloatingPointError naming the gradient, the iteration and the parameters."""
    specs = [C.ParamSpec("a", 3.0, "log")]
    with pytest.raises(FloatingPointError, match=r"gradient became non-finite .* iteration 0.*'a': 3"):
        C.fit(lambda p: jnp.sqrt(jnp.abs(p["a"] - 3.0)), specs, progress=False)


def _tiny_profile_campaign(tmp_path, model: str, rest: str):
    """``jaxsph calibrate``'s exit status on 4 rollers, one one-period window and a 3-point profile."""
    (tmp_path / "d.csv").write_text("r [mm],V [mm/s]\n0.2,0.1\n0.4,0.2\n0.6,0.3\n")
    text = textwrap.dedent("""
        [model]
        n = 4
        disc_radius = 6e-4
        {model}
        [windows]
        starts = "seeds"
        spinup_periods = 0
        n_windows = 1
        relax_periods = 0
        observe_periods = 1
        [data]
        path = "d.csv"
        """).format(model=model) + textwrap.dedent(rest)
    (tmp_path / "c.toml").write_text(text)
    return _cli(["calibrate", str(tmp_path / "c.toml"), "--no-progress", "--out", str(tmp_path / "o")])


def test_overflowing_calibration_is_a_one_line_cli_error(tmp_path, capsys):
    """alpha_t = 1e-40 N s/m underflows float32 to 0, the implicit step divides by it and the
    loss is NaN: the CLI prints one line naming the cause and exits 3, no traceback, no result."""
    rc = _tiny_profile_campaign(tmp_path, "steps_per_period = 20\nn_sub = 5", """
        [params.alpha_t]
        init = 1e-40
        """)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 3
    assert len(err) == 1, err
    assert "non-finite" in err[0] and "loss became nan at iteration 0" in err[0] and "alpha_t" in err[0], err
    assert not (tmp_path / "o" / "result.h5").exists()


def test_campaign_raises_an_unresolved_n_sub_and_says_so(tmp_path, capsys):
    """model.n_sub is a minimum: 2 sub-steps at 40 Hz, 50 Oe and 10 steps a period (36 needed,
    reduced.required_n_sub) are raised to 36; the fit runs on 36, the output says so and result.h5
    keeps both numbers."""
    rc = _tiny_profile_campaign(tmp_path, "steps_per_period = 10\nn_sub = 2", """
        [fit]
        steps = 1
        [params.alpha_s]
        init = 0.3
        """)
    out = capsys.readouterr().out
    assert rc == 0
    assert "model.n_sub = 2 was raised to 36" in out, out
    with h5py.File(tmp_path / "o" / "result.h5", "r") as h:
        assert (h.attrs["extra_n_sub"], h.attrs["extra_n_sub_given"]) == (36, 2)


@pytest.mark.slow
def test_main_job_gradient_matches_central_differences(x64):
    """The acceptance check on the windows the bundled campaign itself uses
    (calibrate/rollers_vortex.toml: 32 rollers, 12 one-period windows, 40 steps x 10
    sub-steps per period): d loss/d z vs central differences, float64, at the start values,
    1e-3 relative per parameter."""
    camp = C.load_campaign(Path(__file__).resolve().parents[2] / "calibrate" / "rollers_vortex.toml")
    prob = C.Problem(camp, dtype=jnp.float64)
    specs = camp.specs
    _assert_loss_gradient_matches_fd(prob, specs)


# ----------------------------------------------------------------------------- kind "track" (lone roller)
#
# Twin experiment: V(t), Omega(t) of the reduced lone roller (calibration.lone_roller_scene, the
# full model's single-roller drive Lambda = 2, w tau = 3 in scene units a = rho0 = nu = 1) at known
# alpha_s, alpha_r, 8 samples a period over periods 1-2 (40 steps a period), Gaussian noise of known sigma added; the
# fit starts 30-40 % away. Pass: within 3 % of the truth and within 3 standard errors.

TRACK_TRUTH = {"alpha_s": 0.08, "alpha_r": 1.6 * 8 * np.pi}  # alpha_r in mu a^3 (scene units)
TRACK_SIGMA = (0.01, 0.1)  # V [nu/a], Omega [nu/a^2]: ~2 % of their peak values


def _track_intervals(periods=(1, 3), per_period=8, f=None):
    f = f or roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=3.0, b0=1.0)["freq"]
    edges = np.arange(periods[0] * per_period, periods[1] * per_period + 1) / (per_period * f)
    return edges[:-1], edges[1:]


def track_campaign(tmp_path, *, init=None, truth=TRACK_TRUTH, sigma=TRACK_SIGMA, seed=3, model_extra="",
                   steps=30):
    """A track campaign in tmp_path with twin data made at ``truth`` (+ noise sigma)."""
    init = init or {"alpha_s": 0.11, "alpha_r": 0.7 * truth["alpha_r"]}
    params = "".join(textwrap.dedent(f"""
        [params.{k}]
        init = {init[k]!r}
        transform = "{'bounded' if k == 'alpha_s' else 'log'}"
        {'lower = 0.005' if k == 'alpha_s' else ''}
        {'upper = 0.5' if k == 'alpha_s' else ''}
        truth = {truth[k]!r}
        """) for k in init)
    toml = textwrap.dedent(f"""
        name = "track_twin"
        [model]
        lam = 2.0
        omega_tau = 3.0
        steps_per_period = 40
        n_sub = 5
        {model_extra}
        [data]
        kind = "track"
        path = "track.csv"
        [fit]
        method = "lbfgs"
        steps = {steps}
        tol = 1e-6
        """) + params
    p = tmp_path / "track.toml"
    p.write_text(toml)
    t0, t1 = _track_intervals()
    k = t0.size
    placeholder = C.Track(t0, t1, np.zeros(k), np.ones(k), None, None)
    C.write_track(tmp_path / "track.csv", placeholder)
    camp = C.load_campaign(p)
    fwd = C.TrackForward(camp, placeholder)
    pred = np.asarray(jax.jit(fwd.predict)({n: truth[n] for n in init}), float)
    rng = np.random.default_rng(seed)
    sv, so = sigma
    noisy = pred + np.concatenate([np.full(k, sv), np.full(k, so)]) * rng.normal(size=pred.shape)
    C.write_track(tmp_path / "track.csv", C.Track(t0, t1, noisy[:k], noisy[k:], np.full(k, sv), np.full(k, so)),
                  header=["twin data: reduced lone roller"])
    return p, pred


def test_track_twin_experiment_recovers_alpha_s_and_alpha_r(tmp_path):
    p, pred = track_campaign(tmp_path)
    k = pred.size // 2
    om = pred[k:]
    # the generating run rolls (one turn per period on average) and V = alpha_s a Omega holds
    w = 2 * np.pi * C.TrackForward(C.load_campaign(p), C.read_track(tmp_path / "track.csv")).base_params.f
    assert 0.9 < om.mean() / float(w) < 1.1, om.mean() / float(w)
    # (to the trapezoid rule of the observed Omega: step-end values, 5 steps a sample)
    np.testing.assert_allclose(pred[:k], TRACK_TRUTH["alpha_s"] * om, rtol=0.03, atol=0.005)
    res, curves = C.run_campaign(C.load_campaign(p), progress=False)
    for n, v, e in zip(res.names, res.values, res.stderr):
        tr = TRACK_TRUTH[n]
        assert abs(v - tr) <= 0.03 * tr, (n, v, tr)
        assert abs(v - tr) <= 3 * e, (n, v, tr, e)
    assert 0.5 < res.chi2_red < 1.6, res.chi2_red  # data noise of the stated sigma
    assert abs(res.extra["alpha_r_over_bulk"] - res.values[res.names.index("alpha_r")] / (8 * np.pi)) < 1e-9
    assert curves["segments"][0][0] == "V" and curves["data"].size == 2 * k


def test_track_gradient_matches_central_differences(tmp_path, x64):
    p, _ = track_campaign(tmp_path)
    prob = C.TrackProblem(C.load_campaign(p), dtype=jnp.float64)
    _assert_loss_gradient_matches_fd(prob, prob.camp.specs, rtol=1e-4)


_GOOD_TRACK = "t0,t1,V,Omega\n1.0,1.5,0.1,1.0\n1.5,2.0,0.2,2.0\n"
BAD_TRACKS = [
    ("missing column", "t0,t1,Omega\n1.0,1.5,1.0\n", "lacks column(s) V"),
    ("V all NaN", "t0,t1,V,Omega\n1.0,1.5,nan,1.0\n1.5,2.0,nan,2.0\n", "column V has no finite value"),
    ("Omega all NaN", "t0,t1,V,Omega\n1.0,1.5,0.1,nan\n", "column Omega has no finite value"),
    ("interval not increasing", "t0,t1,V,Omega\n1.0,1.5,0.1,1.0\n2.0,2.0,0.2,2.0\n", "row 2: time does not increase"),
    ("rows going back in time", "t0,t1,V,Omega\n1.0,1.5,0.1,1.0\n0.8,1.7,0.2,2.0\n", "row 2: time does not increase"),
    ("negative start", "t0,t1,V,Omega\n-1.0,1.5,0.1,1.0\n", "t0 = -1 < 0"),
    ("not a number", "t0,t1,V,Omega\n1.0,1.5,fast,1.0\n", "'fast' is not a number"),
    ("one sigma column", "t0,t1,V,Omega,V_sigma\n1.0,1.5,0.1,1.0,0.01\n", "only one of V_sigma"),
    ("zero sigma", "t0,t1,V,Omega,V_sigma,Omega_sigma\n1.0,1.5,0.1,1.0,0.0,0.1\n", "V_sigma must be finite and > 0"),
    ("header only", "# made by hand\nt0,t1,V,Omega\n", "no data rows"),
]


@pytest.mark.parametrize("label,text,msg", BAD_TRACKS, ids=[b[0] for b in BAD_TRACKS])
def test_bad_track_files_are_one_line_config_errors(tmp_path, capsys, label, text, msg):
    (tmp_path / "tr.csv").write_text(text)
    with pytest.raises(C.ConfigError, match=None) as exc:
        C.read_track(tmp_path / "tr.csv")
    assert msg in str(exc.value) and "\n" not in str(exc.value), str(exc.value)
    (tmp_path / "t.toml").write_text('[data]\nkind = "track"\npath = "tr.csv"\n[params.alpha_s]\ninit = 0.1\n')
    rc = _cli(["calibrate", str(tmp_path / "t.toml"), "--no-progress", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and msg in err[0], err
    assert not (tmp_path / "o" / "result.h5").exists()


BAD_TRACK_CONFIGS = [
    ("alpha_t does not enter", "[params.alpha_t]\ninit = 1.0\n", "params.alpha_t: does not enter a lone untrapped roller"),
    ("windows not used", "[windows]\nn_windows = 2\n", "windows: not used by data.kind = 'track'"),
    ("rollers_scene key", "[model]\nn = 4\n", "model.n: unknown key for data.kind = 'track'"),
    ("tilt along the field", "[model]\ntilt = 0.0\n", "model.tilt"),
    ("fitted and fixed", "[model]\nalpha_s = 0.2\n", "params.alpha_s: also set in [model]"),
    ("too coarse steps", "[model]\nsteps_per_period = 4\n", "model.steps_per_period = 4: too coarse"),
]


@pytest.mark.parametrize("label,snippet,msg", BAD_TRACK_CONFIGS, ids=[b[0] for b in BAD_TRACK_CONFIGS])
def test_bad_track_configs_exit_2_with_one_line(tmp_path, capsys, label, snippet, msg):
    (tmp_path / "tr.csv").write_text(_GOOD_TRACK)
    p = tmp_path / "t.toml"
    p.write_text(snippet + '[data]\nkind = "track"\npath = "tr.csv"\n[params.alpha_s]\ninit = 0.1\n')
    rc = _cli(["calibrate", str(p), "--no-progress", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and msg in err[0], err


@pytest.mark.slow
def test_full_model_campaign_runs_end_to_end(tmp_path, capsys):
    """jaxsph calibrate calibrate/roller_full_model.toml on the bundled full-model track: fits,
    writes its result, and the fitted slip equals the data's window-mean V / (Omega a) (the
    reduced lone roller has V = alpha_s a Omega exactly) to 3 %."""
    toml = Path(__file__).resolve().parents[2] / "calibrate" / "roller_full_model.toml"
    rc = _cli(["calibrate", str(toml), "--no-progress", "--out", str(tmp_path / "o")])
    out = capsys.readouterr().out
    assert rc == 0, out
    assert (tmp_path / "o" / "model_vs_data.png").stat().st_size > 0
    with h5py.File(tmp_path / "o" / "result.h5") as f:
        names = [n.decode() if isinstance(n, bytes) else n for n in f["names"][()]]
        vals = dict(zip(names, f["values"][()]))
        slip_data = float(f.attrs["extra_slip_data"])
        assert bool(f.attrs["converged"])
    assert set(names) == {"alpha_s", "alpha_r"}
    assert abs(vals["alpha_s"] / slip_data - 1) < 0.03, (vals, slip_data)
    assert vals["alpha_r"] > 0 and np.isfinite(vals["alpha_r"])


@pytest.mark.slow
def test_bundled_calibration_stops_on_convergence_with_the_same_fit(tmp_path):
    """The bundled campaign stops on its gradient test (fit.gtol) before the loss test would
    stop it, with fitted values within 0.1 standard errors of the longer fit's."""
    src = Path(__file__).resolve().parents[2] / "calibrate" / "rollers_vortex.toml"
    camp = C.load_campaign(src, out_dir=tmp_path / "a")
    res, _ = C.run_campaign(camp, progress=False)
    camp.fit["gtol"] = 0.0
    ref, _ = C.run_campaign(camp, progress=False)
    assert "fit.gtol" in res.extra["stop_reason"] and "fit.gtol" not in ref.extra["stop_reason"]
    assert len(res.loss_history) < len(ref.loss_history)
    assert np.all(np.abs(res.values - ref.values) <= 0.1 * ref.stderr), (res.values, ref.values, ref.stderr)
