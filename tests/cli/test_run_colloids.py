"""`jaxsph run` on scenes with rigid colloids: coupled stepping, colloid output, resume."""

import numpy as np
import pytest

from jaxsph import cli
from jaxsph import checkpoint as jck
from jaxsph import io as jio
from jaxsph.colloids import rigid
from jaxsph.scenes import sedimentation
from jaxsph.config import load_config
from jaxsph import driver

SED = """
[scene]
name = "sedimentation"
n_radius = 3
box_ratio = 6.0
[time]
t_end = {t_end}
{dt}
[output]
snapshot_every = 10
checkpoint_every = 20
"""


def _cfg(tmp_path, t_end=0.6, dt="dt = 0.01", name="sed.toml"):
    p = tmp_path / name
    p.write_text(SED.format(t_end=t_end, dt=dt))
    return p


def _direct(n_steps, dt, chunk):
    """The same scene stepped by rigid.CoupledSimulator directly, in the driver's chunks."""

    sc = sedimentation(n_radius=3, box_ratio=6.0)
    sim = rigid.CoupledSimulator(sc.static, sc.bodies, sc.params, sc.ext, dt)
    cs, nbrs = sc.state, sim.allocate(sc.state)
    for _ in range(n_steps // chunk):
        cs, nbrs, _ = sim.advance(cs, nbrs, chunk)
    return cs


def test_colloid_scene_run_writes_colloid_series(tmp_path, capsys):
    rc = cli.main(["run", str(_cfg(tmp_path)), "--out", str(tmp_path / "sed.h5"), "--quiet"])
    assert rc == 0, capsys.readouterr().err
    d = jio.read_output(tmp_path / "sed.h5")
    col = d["colloids"]
    assert set(col) == set(jio.COLLOID_FIELDS)
    assert col["R"].shape == (7, 1, 2) and col["V"].shape == (7, 1, 2) and col["omega"].shape == (7, 1)
    assert list(d["step"]) == [0, 10, 20, 30, 40, 50, 60]
    # what the driver wrote is what the coupled stepper gives for the same dt and steps
    cs = _direct(60, 0.01, 10)
    np.testing.assert_allclose(col["R"][-1], np.asarray(cs.colloids.R), rtol=1e-6)
    np.testing.assert_allclose(col["V"][-1], np.asarray(cs.colloids.V), rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(d["r"][-1], np.asarray(cs.sim.particles.r), rtol=1e-6)
    # the body sinks: its buoyant weight points along -y (sedimentation's gravity axis)
    assert col["V"][-1, 0, 1] < 0 and col["R"][-1, 0, 1] < col["R"][0, 0, 1]
    with __import__("h5py").File(tmp_path / "sed.h5") as f:
        # a nondimensional scene: units in its own length and time units L, T
        assert f["colloids/R"].attrs["units"] == "L" and f["colloids/omega"].attrs["units"] == "rad/T"


def test_colloid_run_resumes_bit_for_bit(tmp_path, monkeypatch, capsys):
    cfg = _cfg(tmp_path)
    assert cli.main(["run", str(cfg), "--out", str(tmp_path / "ref.h5"), "--quiet"]) == 0
    real_append = jio.OutputWriter.append

    def append_then_stop(self, state, p):
        n = real_append(self, state, p)
        if n == 5:  # after the snapshot of step 40 (checkpoint at step 40 not yet written)
            raise KeyboardInterrupt
        return n

    monkeypatch.setattr(jio.OutputWriter, "append", append_then_stop)
    assert cli.main(["run", str(cfg), "--out", str(tmp_path / "cut.h5"), "--quiet"]) == 130
    assert jck.read_checkpoint(tmp_path / "cut.ckpt.h5").step == 20
    monkeypatch.setattr(jio.OutputWriter, "append", real_append)
    assert cli.main(["run", str(cfg), "--out", str(tmp_path / "cut.h5"), "--resume", "--quiet"]) == 0
    ref, cut = jio.read_output(tmp_path / "ref.h5"), jio.read_output(tmp_path / "cut.h5")
    assert list(cut["step"]) == list(ref["step"])
    for name in ("R", "V", "orient", "omega", "f_hydro"):
        np.testing.assert_array_equal(cut["colloids"][name], ref["colloids"][name])
    np.testing.assert_array_equal(cut["r"], ref["r"])


def test_colloid_run_dt_above_the_field_limit_is_one_line_error(tmp_path, capsys):
    p = tmp_path / "roller.toml"
    p.write_text('[scene]\nname = "single_roller"\nn_radius = 2\n[time]\nt_end = 1.0\ndt = 0.5\n')
    assert cli.main(["run", str(p), "--out", str(tmp_path / "r.h5"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "time.dt = 0.5 s exceeds the stable step" in err
    assert not (tmp_path / "r.h5.partial").exists()


@pytest.mark.parametrize("key, value, match", [("dim", "4", "dim"), ("density_ratio", "-1.0", "density_ratio")])
def test_colloid_scene_bad_option_exit_2(tmp_path, capsys, key, value, match):
    p = tmp_path / "bad.toml"
    p.write_text(f'[scene]\nname = "sedimentation"\n{key} = {value}\n[time]\nt_end = 1.0\n')
    assert cli.main(["run", str(p), "--out", str(tmp_path / "b.h5")]) == 2
    err = capsys.readouterr().err
    assert match in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("name,scene", [("single_roller.toml", "single_roller"),
                                        ("roller_ensemble.toml", "roller_ensemble"),
                                        ("single_roller_friction.toml", "single_roller")])
def test_bundled_colloid_examples_are_valid_configs(name, scene):
    from pathlib import Path

    cfg = load_config(Path(__file__).resolve().parents[2] / "examples" / name)
    assert cfg.scene_name == scene
    assert cfg.t_end > 0
    if name == "single_roller_friction.toml":  # the example is reproduce's setting, three field periods
        from jaxsph import reproduce
        from jaxsph.scenes import roller_cases

        for k, v in reproduce.FULL_ROLLER_SETTING:  # the [scene.wall] table arrives as the preset's WallModel
            assert cfg.scene_kwargs[k] == v
        drv = roller_cases.drive_parameters(density_ratio=8.9, lam=2.0, omega_tau=cfg.scene_kwargs["omega_tau"], b0=1.0)
        assert cfg.t_end == pytest.approx(3.0 / drv["freq"], rel=1e-3)


def test_forced_dt_is_not_second_guessed_after_each_chunk(tmp_path, capsys):
    """time.force_dt = true: the run keeps the forced step (the after-chunk limit checks are
    off; they used to stop it at the first chunk claiming the colloids ran too fast)."""
    p = tmp_path / "roller.toml"
    p.write_text('[scene]\nname = "single_roller"\nn_radius = 2\n[time]\nt_end = 0.03\ndt = 0.003\nforce_dt = true\n'
                 '[output]\nsnapshot_every = 2\ncheckpoint_every = 4\n')
    assert cli.main(["run", str(p), "--out", str(tmp_path / "r.h5"), "--quiet"]) == 0, capsys.readouterr().err
    assert jio.read_output(tmp_path / "r.h5")["step"][-1] == 10


def test_resume_refuses_a_changed_colloid_setup(tmp_path, monkeypatch, capsys):
    """The checkpoint records a fingerprint of the bodies and the external drive; a resume
    whose scene builds different ones (e.g. after a code change) is refused, exit 2."""
    import json

    import h5py

    cfg = _cfg(tmp_path)
    real_append = jio.OutputWriter.append

    def append_then_stop(self, state, p):
        n = real_append(self, state, p)
        if n == 4:
            raise KeyboardInterrupt
        return n

    monkeypatch.setattr(jio.OutputWriter, "append", append_then_stop)
    assert cli.main(["run", str(cfg), "--out", str(tmp_path / "o.h5"), "--quiet"]) == 130
    monkeypatch.setattr(jio.OutputWriter, "append", real_append)
    capsys.readouterr()
    with h5py.File(tmp_path / "o.ckpt.h5", "r+") as f:
        extra = json.loads(f.attrs["extra_json"])
        assert len(extra["colloid_setup_sha256"]) == 64
        extra["colloid_setup_sha256"] = "0" * 64
        f.attrs["extra_json"] = json.dumps(extra)
        # a consistent checkpoint of another setup, not a damaged one (that would resume from the spare)
        f.attrs["sha256"] = jck._attrs_sha256(f.attrs)
    assert cli.main(["run", str(cfg), "--out", str(tmp_path / "o.h5"), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "colloid bodies or external drive" in err
    with h5py.File(tmp_path / "o.h5.partial", "r") as f:  # the setup is in the output too
        assert "setup/bodies/mass" in f and "setup/external/b0" in f
        # 2D force per unit length, in the nondimensional scene's units
        assert f["colloids/force"].attrs["units"] == "M/T^2" and f["colloids/orient"].attrs["units"] == "rad"


def test_resume_with_force_dt_goes_past_an_in_run_limit(tmp_path, monkeypatch, capsys):
    """A run stopped by an in-run limit (here made to fall below dt from step 30 on) resumes with
    --force-dt: the checks stay off from the checkpoint, the output says from which step, and
    the physics is that of the uninterrupted run (the checks do not touch the state)."""
    import h5py

    cfg = _cfg(tmp_path)
    assert cli.main(["run", str(cfg), "--out", str(tmp_path / "ref.h5"), "--quiet"]) == 0
    real = driver._CoupledRun.limits

    def falling(self, state, speed=0.0):
        lim = real(self, state, speed)
        if int(state.sim.step) >= 30:
            lim["contact_damping"] = 0.5 * self.dt
        return lim

    monkeypatch.setattr(driver._CoupledRun, "limits", falling)
    out = str(tmp_path / "cut.h5")
    assert cli.main(["run", str(cfg), "--out", out, "--quiet"]) == 3
    err = capsys.readouterr().err
    assert "contact_damping limit fell" in err and len(err.strip().splitlines()) == 1
    assert jck.read_checkpoint(tmp_path / "cut.ckpt.h5").step == 20
    # without the flag the resumed run stops at the same place again
    assert cli.main(["run", str(cfg), "--out", out, "--resume", "--quiet"]) == 3
    capsys.readouterr()
    assert cli.main(["run", str(cfg), "--out", out, "--resume", "--force-dt", "--quiet"]) == 0
    with h5py.File(out) as f:
        assert int(f.attrs["limits_unchecked_from_step"]) == 20
    ref, cut = jio.read_output(tmp_path / "ref.h5"), jio.read_output(out)
    assert list(cut["step"]) == list(ref["step"])
    np.testing.assert_array_equal(cut["colloids"]["R"], ref["colloids"]["R"])
    with h5py.File(tmp_path / "ref.h5") as f:
        assert "limits_unchecked_from_step" not in f.attrs


def test_force_dt_without_resume_is_refused(tmp_path, capsys):
    assert cli.main(["run", str(_cfg(tmp_path)), "--out", str(tmp_path / "x.h5"), "--force-dt"]) == 2
    err = capsys.readouterr().err
    assert "--force-dt only goes with --resume" in err and len(err.strip().splitlines()) == 1
