"""jaxsph sweep: config validation, compile-once batching, sharding, outputs, phase order."""

import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from jaxsph import cli
from jaxsph import reduced as R
from jaxsph import sweep as S

SMALL = """
[model]
kind = "rollers"
n = 8
seed = 1
[params]
radius = "60 um"
moment = "2e-5 emu"
disc_radius = "0.6 mm"
[time]
steps_per_period = 10
n_sub = 4
n_periods = 4
window_periods = 2
[grid]
f = [10, 20]
H0 = [25, 50]
"""


@pytest.fixture
def small_cfg(tmp_path):
    p = tmp_path / "small.toml"
    p.write_text(SMALL)
    return p


def test_cli_writes_outputs_and_compiles_once(small_cfg, tmp_path, capsys):
    out = tmp_path / "out"
    S.clear_runner_cache()
    before = S.trace_count()
    argv = ["sweep", str(small_cfg), "--grid", "f=10,20,30,40", "--grid", "H0=10,25,50,75", "--out", str(out),
            "--batch-size", "6"]
    assert cli.main(argv) == 0
    # a 4x4 grid: 16 points in batches of 6 (last one padded): one trace for all three batches
    assert S.trace_count() - before == 1
    assert cli.main(argv) == 0  # second call: cached, no retrace
    assert S.trace_count() - before == 1
    with h5py.File(out / "sweep.h5") as fh:
        assert fh["phi_R"].shape == (4, 4)
        np.testing.assert_allclose(fh["f"][:], [10, 20, 30, 40])
        assert np.all(np.isfinite(fh["speed"][:]))
        assert "n = 8" in fh.attrs["config"]
    assert (out / "phase_diagram.png").stat().st_size > 1000
    assert "|phi_R|" in capsys.readouterr().out


def test_batched_equals_unbatched(small_cfg):
    cfg = S.load_config(small_cfg)
    s0, base, st = S.build_model(cfg)
    a = S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=2, batch_size=None)
    b = S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=2, batch_size=3)
    for k in a:
        np.testing.assert_allclose(a[k], b[k], rtol=1e-5, atol=1e-9)


@pytest.mark.parametrize("text, match", [
    ("[model]\nkind = 'swimmers'\n", "model.kind"),
    ("[model]\nn = 0\n", "model.n"),
    ("[params]\nradius = '60 parsec'\n", "params.radius"),
    ("[params]\nfoo = 1\n", "params.foo"),
    ("[params]\ninertia_factor = 0\n", "params.inertia_factor"),
    ("[params]\nhydro = 1\n", "params.hydro"),  # removed options are unknown keys
    ("[params]\nfriction = 1\n", "params.friction"),
    ("[params]\nfriction_mode = 'full'\n", "params.friction_mode"),
    ("[params]\nnoise_mode = 'vertical'\n", "params.noise_mode"),
    ("[model]\nkind = 'spinners'\n[params]\nnoise_mode = 'heading'\n", "params.noise_mode"),
    ("[bogus]\n", "bogus"),
    ("[grid]\nf = []\n", "grid.f"),
    ("[time]\nn_periods = 2\nwindow_periods = 5\n", "window_periods"),
    ("not toml = = =", "TOML"),
    ("[params]\nradius_um = 60.0\n", "params.radius_um: renamed to params.radius"),
    ("[params]\nmoment = 2\n[time]\nn_sub = 0\n", "time.n_sub: must be >= 1"),
    ("[grid]\nH0 = [25, '50 Oe']\n", "grid.H0[1]: must be a number"),
    ("[phases]\ngas = [30, 50]\n", "phases: give all of gas, flock, vortex"),
    ("[phases]\ngas = [30, 50, 1]\nflock = [40, 50]\nvortex = [60, 50]\n", "phases.gas: expected [f_Hz, H0_Oe]"),
    ("[phases]\ngas = [0, 50]\nflock = [40, 50]\nvortex = [60, 50]\n", "phases.gas[0]: must be > 0"),
    ("", "the file is empty"),
])
def test_bad_config_one_line_exit_2(tmp_path, capsys, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    assert cli.main(["sweep", str(p)]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and "\n" not in err


@pytest.mark.parametrize("grid", ["g=1,2", "f=a,b", "f", "H0=-5"])
def test_bad_grid_argument(small_cfg, capsys, grid):
    assert cli.main(["sweep", str(small_cfg), "--grid", grid]) == 2
    err = capsys.readouterr().err.strip()
    assert "grid" in err and "\n" not in err


def test_missing_config_file(capsys):
    assert cli.main(["sweep", "/nonexistent/sweep.toml"]) == 2
    assert "not found" in capsys.readouterr().err


def test_example_config_loads():
    here = os.path.dirname(__file__)
    cfg = S.load_config(os.path.join(here, "..", "..", "calibrate", "sweep_rollers.toml"))
    assert cfg.kind == "rollers" and cfg.n == 64 and cfg.f == (10.0, 20.0, 40.0, 60.0)


def test_inertia_factor_scales_the_moment_of_inertia(small_cfg, tmp_path):
    """[params] inertia_factor multiplies I = 2/5 m a^2 (and alpha_r_factor alpha_r) of the base params."""
    base = S.build_model(S.load_config(small_cfg))[1]
    p = tmp_path / "eff.toml"
    p.write_text(SMALL.replace('disc_radius = "0.6 mm"', 'disc_radius = "0.6 mm"\ninertia_factor = 55.0\nalpha_r_factor = 20.0'))
    eff = S.build_model(S.load_config(p))[1]
    np.testing.assert_allclose(float(eff.inertia) / float(base.inertia), 55.0, rtol=1e-6)
    np.testing.assert_allclose(float(eff.alpha_r) / float(base.alpha_r), 20.0, rtol=1e-6)


def test_spinner_sweeps_default_to_the_spinners_resolution(tmp_path):
    """Without time.steps_per_period a spinner sweep takes spinners_scene's default (320), rollers 40."""
    body = SMALL.replace("steps_per_period = 10\n", "")
    p = tmp_path / "r.toml"
    p.write_text(body)
    assert S.load_config(p).steps_per_period == 40
    p.write_text(body.replace('kind = "rollers"', 'kind = "spinners"'))
    assert S.load_config(p).steps_per_period == 320
    p.write_text(SMALL.replace('kind = "rollers"', 'kind = "spinners"'))
    assert S.load_config(p).steps_per_period == 10  # a stated value wins


def test_spinner_sweep_records_imbalance(tmp_path):
    p = tmp_path / "sp.toml"
    p.write_text(SMALL.replace('kind = "rollers"', 'kind = "spinners"').replace('"60 um"', '"45 um"'))
    cfg = S.load_config(p)
    s0, base, st = S.build_model(cfg)
    m = S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=2)
    assert m["imbalance"].shape == (2, 2) and np.all(np.abs(m["imbalance"]) <= 1)


def test_sharded_over_two_host_devices(small_cfg):
    """Two forced CPU devices: the batch axis is split over both and results match 1 device."""
    code = textwrap.dedent(f"""
        import jax, numpy as np
        from jaxsph import sweep as S
        assert len(jax.local_devices()) == 2
        cfg = S.load_config({str(small_cfg)!r})
        s0, base, st = S.build_model(cfg)
        two = S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=2, batch_size=4)
        one = S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=2, batch_size=4, devices=jax.local_devices()[:1])
        pg = S.grid_params(base, cfg.f, cfg.H0)
        mesh = jax.sharding.Mesh(np.array(jax.local_devices()), ("batch",))
        x = jax.device_put(pg.f, jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch")))
        assert len(x.addressable_shards) == 2 and x.addressable_shards[0].data.shape == (2,)
        for k in one:
            np.testing.assert_allclose(one[k], two[k], rtol=1e-5, atol=1e-9)
        print("OK", S.trace_count())
    """)
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.strip().startswith("OK")


def test_rollers_phase_order_heading_4x4():
    """The issue's phase order on the heading-alignment config (calibrate/sweep_rollers_heading.toml,
    a stated calibration: I x 35, alpha_r x 13.3, heading noise 0.5 rad^2/s, align = selfalign = 1,
    reduced.roller_heading_rate), 4x4 grid compiled once, N = 64, 150 periods, last 50, as
    `jaxsph sweep` runs it. At 50 Oe (the paper's amplitude), as the frequency rises:
    * gas at 10 Hz: |phi_R| < 0.15 (random headings give 1/sqrt(pi N) = 0.07 at N = 64;
      0.1 is for the paper's 220), rollers moving (> 0.2 mm/s), no co-moving neighbours
      (flock_order < 0.3);
    * flocking at 40 Hz: 0.1 < |phi_R| < 0.4 (the acceptance band) with neighbours moving together
      (flock_order > 0.4);
    * vortex at 60 Hz: |phi_R| > 0.8 and flock_order > 0.8.
    The criteria apply to the mean over scene seeds 0 and 1 (two sweeps, one compilation): the
    runs are chaotic, so another jax version or CPU moves a run as another seed would. Measured,
    seeds 0-3: |phi_R| = 0.098 / 0.097 / 0.087 / 0.079, 0.18 / 0.25 / 0.13 / 0.15, 0.96 / 0.99 /
    0.84 / 0.89 at 10 / 40 / 60 Hz; flock_order 0 (no pairs closer than 4 a), 0.62-0.66,
    0.94-0.95. ~35 s on 2 cores."""
    import dataclasses

    cfg = S.load_config(os.path.join(os.path.dirname(__file__), "..", "..", "calibrate", "sweep_rollers_heading.toml"))
    S.clear_runner_cache()
    before = S.trace_count()
    runs = []
    for seed in (0, 1):
        s0, base, st = S.build_model(dataclasses.replace(cfg, seed=seed))
        assert any(isinstance(t, R.HeadingAlignment) for t in base.terms) and cfg.f == (10.0, 25.0, 40.0, 60.0) and cfg.H0 == (30.0, 50.0, 60.0, 75.0)
        n_window = cfg.window_periods * cfg.steps_per_period // st.every
        runs.append(S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=n_window))  # as the CLI: one batch
    assert S.trace_count() - before == 1  # both seeds, one compilation
    m = {k: np.mean([r[k] for r in runs], axis=0) for k in runs[0]}
    phi, flock, speed = m["phi_R"][:, 1], m["flock_order"][:, 1], m["speed"][:, 1]
    gas = phi[0] < 0.15 and speed[0] > 0.2e-3 and flock[0] < 0.3
    flocking = 0.1 < phi[2] < 0.4 and flock[2] > 0.4
    vortex = phi[3] > 0.8 and flock[3] > 0.8
    assert gas and flocking and vortex, (f"gas {gas}, flocking {flocking}, vortex {vortex}: |phi_R| = "
                                         f"{np.array2string(m['phi_R'], precision=3)}, flock_order = "
                                         f"{np.array2string(m['flock_order'], precision=3)}, speed [mm/s] = "
                                         f"{np.array2string(1e3 * m['speed'], precision=2)}")


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="with Table II values a lone reduced roller rocks instead of rolling over the "
                   "grid, and the rollers show no gas -> flock -> vortex order "
                   "(docs/notes/2026-12-24-reduced-roller-measurements.md)")
def test_rollers_phase_order_4x4():
    """Gas at low f (|phi_R| < 0.15 at 10 Hz), collective rotation at high f (|phi_R| > 0.3
    at 40-60 Hz for H0 = 50 Oe): the paper's order, Table II defaults, N = 64, 100 periods.
    Moving the lone-roller threshold into the grid with effective I and alpha_r does not fix
    it either (experiments/reduced/test_phase_order_effective.py): without the heading
    alignment term nothing turns a roller's heading toward the tangential direction in the trap."""
    cfg = S.load_config(os.path.join(os.path.dirname(__file__), "..", "..", "calibrate", "sweep_rollers.toml"))
    import dataclasses
    cfg = dataclasses.replace(cfg, n_periods=100, window_periods=30)
    s0, base, st = S.build_model(cfg)
    S.clear_runner_cache()
    before = S.trace_count()
    m = S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=30, batch_size=8)
    assert S.trace_count() - before == 1
    phi = m["phi_R"]  # (f = 10, 20, 40, 60) x (H0 = 10, 25, 50, 75)
    assert np.all(phi[0] < 0.15)
    assert phi[2:, 2].max() > 0.3
