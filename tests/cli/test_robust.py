"""What `jaxsph run` checks before it allocates or writes (jaxsph.resources), checksummed
checkpoints with a spare (jaxsph.checkpoint), the output lock, and the shared CLI options
(--quiet before or after the subcommand, --set, --dry-run, default output locations)."""

import subprocess
import sys

import h5py
import numpy as np
import pytest

from jaxsph import checkpoint as jck
from jaxsph import cli, resources
from jaxsph import io as jio
from jaxsph.config import parse_config, run_scenes
from jaxsph.errors import ConfigError, InputError

CFG = """
[scene]
name = "taylor_green"
n = 12
[time]
t_end = 0.02
dt = 1e-3
[output]
snapshot_every = 2
checkpoint_every = 4
"""


def _write(tmp_path, text=CFG, name="cfg.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


# --------------------------------------------------------------------------- estimate


@pytest.mark.parametrize("toml", [
    '[scene]\nname = "taylor_green"\nn = 12',
    '[scene]\nname = "poiseuille"\nn = 10\nn_periodic = 12',
    '[scene]\nname = "hydrostatic"\nn = 10\nwidth_ratio = 1.5',
    '[scene]\nname = "periodic_box"\ndim = 2\nn = 10',
    '[scene]\nname = "stokes_drag"\nn_radius = 3\nbox_ratio = 6.0',
    '[scene]\nname = "rotating_sphere"\nn_radius = 3',
    '[scene]\nname = "shear_spin"\nn_radius = 2',
])
def test_particle_estimate_bounds_the_built_scene(toml):
    cfg = parse_config(toml + '\n[time]\nt_end = 1.0\n')
    est = resources.estimate_run(cfg)
    scene = run_scenes()[cfg.scene_name](**cfg.scene_kwargs)
    n = int(jio.fluid_state(scene.state).particles.r.shape[0])
    # the estimate counts lattice sites (a body's sites are replaced by its member particles), an
    # upper bound within 30 % of the count
    assert n <= est.particles <= 1.3 * n
    assert est.dim == scene.static.dim


def test_taylor_green_estimate_by_hand():
    est = resources.estimate_run(parse_config('[scene]\nname = "taylor_green"\nn = 100\n'
                                              '[time]\nt_end = 1.0\ndt = 1e-3\n[output]\nsnapshot_every = 10\n'))
    # list radius 3 h (1 + 0.18) with h = dx: pi 3.54^2 = 39.4 sites, times 1.25 -> 50 slots
    assert est.particles == 10_000 and est.width == 50
    assert est.n_steps == 1000 and est.n_snapshots == 101
    assert est.memory == pytest.approx(10_000 * (50 * 24 * 4 + 128 * 2) + 16 * 101)
    # 101 snapshots of r, v (2 each), rho, p in float32, plus three checkpoint copies of 9 floats
    assert est.disk == pytest.approx(10_000 * 4 * (101 * 6 + 3 * 9))


def test_memory_beyond_the_machine_is_refused(monkeypatch):
    est = resources.estimate_run(parse_config('[scene]\nname = "taylor_green"\nn = 2000\n[time]\nt_end = 1.0\n'))
    monkeypatch.setattr(resources, "available_memory", lambda: 2.0**30)
    with pytest.raises(ConfigError, match=r"4,000,000 particles need ~1[0-9.]* GiB of memory, 1 GiB available: "
                                          r"lower scene.n"):
        resources.check_estimate(est)


def test_disk_beyond_the_folder_is_refused(tmp_path, monkeypatch):
    est = resources.estimate_run(parse_config('[scene]\nname = "taylor_green"\nn = 100\n'
                                              '[time]\nt_end = 1.0\ndt = 1e-3\n[output]\nsnapshot_every = 1\n'))
    monkeypatch.setattr(resources, "free_disk", lambda folder: 1e6)
    with pytest.raises(ConfigError, match="1,001 snapshots of 10,000 particles need ~.* free in .*raise "
                                          "output.snapshot_every"):
        resources.check_estimate(est, tmp_path)


def test_step_limits():
    assert resources.check_steps(1.0, 0.3) == 4  # ceil
    assert resources.check_steps(1.0, 0.25) == 4  # exact, no extra step from rounding
    with pytest.raises(ConfigError, match="2\\^24 steps"):
        resources.check_steps(1.0, 1e-8)  # 1e8 steps: float32 time would stop advancing
    assert resources.check_steps(1.0, 1e-8, itemsize=8) == 100_000_000
    with pytest.raises(ConfigError, match="int32"):
        resources.check_steps(1.0, 1e-10, itemsize=8)
    with pytest.raises(ConfigError, match="= inf steps"):
        resources.check_steps(1e300, 1e-300, itemsize=8)


# --------------------------------------------------------------------------- checkpoints


def _checkpoint(tmp_path, step_data=0.0):
    cfg = parse_config(CFG)
    sc = run_scenes()[cfg.scene_name](**cfg.scene_kwargs)
    path = tmp_path / "c.ckpt.h5"
    jck.write_checkpoint(path, state=sc.state, params=sc.params, static=sc.static, config=cfg, dt=1e-3,
                         n_steps=20, n_snapshots=1, run_id="x")
    return path, sc, cfg


def _flip_data(path, dataset="state/particles.r"):
    """Flip bytes in the middle of a dataset's stored array (the file keeps its size)."""
    with h5py.File(path, "r") as f:
        ds = f[dataset]
        offset = ds.id.get_offset() + ds.id.get_storage_size() // 2
    _flip(path, offset, 8)


def _flip_metadata(path, group="state"):
    """Overwrite the object header of a group: h5py then cannot open it."""
    with h5py.File(path, "r") as f:
        addr = h5py.h5o.get_info(f[group].id).addr
    _flip(path, addr, 32)


def _flip(path, offset, n):
    with open(path, "r+b") as fh:
        fh.seek(offset)
        data = bytearray(fh.read(n))
        fh.seek(offset)
        fh.write(bytes(b ^ 0xFF for b in data))


@pytest.mark.parametrize("damage", [_flip_data, _flip_metadata], ids=["data", "metadata"])
def test_damaged_checkpoint_is_detected(tmp_path, damage):
    path, sc, _ = _checkpoint(tmp_path)
    ck = jck.read_checkpoint(path)
    np.testing.assert_array_equal(ck.state_leaves["particles.r"], np.asarray(sc.state.particles.r))
    damage(path)
    with pytest.raises(InputError, match=r"c.ckpt.h5 is damaged \("):
        jck.read_checkpoint(path)


def test_a_new_checkpoint_keeps_the_previous_as_spare(tmp_path):
    path, sc, cfg = _checkpoint(tmp_path)
    jck.write_checkpoint(path, state=sc.state._replace(step=sc.state.step + 4), params=sc.params,
                         static=sc.static, config=cfg, dt=1e-3, n_steps=20, n_snapshots=3, run_id="x")
    assert jck.read_checkpoint(path).step == 4 and jck.read_checkpoint(jck.spare_path(path)).step == 0
    assert not path.with_name(path.name + ".tmp").exists()
    notes = []
    _flip_data(path)
    assert jck.read_latest(path, say=notes.append).step == 0
    assert len(notes) == 1 and "is damaged" in notes[0] and "(step 0)" in notes[0]
    # the spare took the damaged file's place; no spare is left to fall back to
    assert jck.read_checkpoint(path).step == 0 and not jck.spare_path(path).exists()


def _interrupted_run(tmp_path, monkeypatch, out):
    """A run stopped (Ctrl-C) after the snapshot of step 12: checkpoints of steps 8 (latest) and 4 (spare)."""
    real = jio.OutputWriter.append

    def append_then_stop(self, state, p):
        n = real(self, state, p)
        if n == 7:
            raise KeyboardInterrupt
        return n

    monkeypatch.setattr(jio.OutputWriter, "append", append_then_stop)
    assert cli.main(["run", str(_write(tmp_path)), "--out", str(out), "--quiet"]) == 130
    monkeypatch.setattr(jio.OutputWriter, "append", real)
    ckpt = out.with_name("cut.ckpt.h5")
    assert jck.read_checkpoint(ckpt).step == 8 and jck.read_checkpoint(jck.spare_path(ckpt)).step == 4
    assert not resources.lock_path(out).exists()  # released on the way out
    return ckpt


@pytest.mark.parametrize("damage", [_flip_data, _flip_metadata], ids=["data", "metadata"])
def test_resume_from_the_spare_when_the_latest_checkpoint_is_damaged(tmp_path, monkeypatch, capsys, damage):
    cfg = _write(tmp_path)
    assert cli.main(["run", str(cfg), "--out", str(tmp_path / "ref.h5"), "--quiet"]) == 0
    out = tmp_path / "cut.h5"
    ckpt = _interrupted_run(tmp_path, monkeypatch, out)
    capsys.readouterr()
    damage(ckpt)
    assert cli.main(["run", str(cfg), "--out", str(out), "--resume", "--quiet"]) == 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "cut.ckpt.h5 is damaged" in err[0], err
    assert "resuming from the previous checkpoint cut.ckpt.h5.prev (step 4)" in err[0]
    ref, cut = jio.read_output(tmp_path / "ref.h5"), jio.read_output(out)
    assert list(cut["step"]) == list(ref["step"])
    np.testing.assert_array_equal(cut["r"], ref["r"])  # the same run, bit for bit
    assert not ckpt.exists() and not jck.spare_path(ckpt).exists() and not resources.lock_path(out).exists()


def test_resume_with_no_usable_checkpoint_is_one_line(tmp_path, monkeypatch, capsys):
    out = tmp_path / "cut.h5"
    ckpt = _interrupted_run(tmp_path, monkeypatch, out)
    _flip_data(ckpt)
    _flip_metadata(jck.spare_path(ckpt))
    capsys.readouterr()
    assert cli.main(["run", str(tmp_path / "cfg.toml"), "--out", str(out), "--resume", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("jaxsph run: error: no usable checkpoint: ") and "spare" in err[0]


# --------------------------------------------------------------------------- the lock


def test_lock_of_a_live_run_refuses_and_a_stale_one_is_taken_over(tmp_path, capsys):
    cfg = _write(tmp_path)
    out = tmp_path / "o.h5"
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        import socket

        resources.lock_path(out).write_text(f"{other.pid} {socket.gethostname()}\n")
        assert cli.main(["run", str(cfg), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and f"another jaxsph run (pid {other.pid}) is writing it" in err[0]
        assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg.toml", "o.h5.lock"]
    finally:
        other.kill()
        other.wait()
    # its process is gone (as after SIGKILL): the next run takes the lock over and releases it
    assert cli.main(["run", str(cfg), "--out", str(out), "--quiet"]) == 0
    assert jio.is_complete(out) and not resources.lock_path(out).exists()


def test_lock_is_exclusive_within_a_process(tmp_path):
    with resources.OutputLock(tmp_path / "a.h5") as lock:
        assert lock.path.read_text().split()[0] == str(__import__("os").getpid())
    assert not (tmp_path / "a.h5.lock").exists()


# --------------------------------------------------------------------------- shared options


@pytest.mark.parametrize("argv", [["--quiet", "run", "c.toml"], ["run", "c.toml", "--quiet"],
                                  ["sweep", "s.toml", "--quiet"], ["--quiet", "calibrate", "c.toml"],
                                  ["calibrate", "c.toml", "--no-progress"], ["reproduce", "fig7", "--quiet"],
                                  ["validate", "couette", "--quiet"]])
def test_quiet_before_or_after_the_subcommand(argv):
    command = next(a for a in argv if not a.startswith("-"))
    assert cli.build_parser(command).parse_args(argv).quiet is True
    plain = [a for a in argv if a not in ("--quiet", "--no-progress")]
    assert cli.build_parser(command).parse_args(plain).quiet is False


@pytest.mark.parametrize("command", sorted(cli.SUBCOMMANDS))
def test_every_subcommand_help_has_an_example(command, capsys):
    with pytest.raises(SystemExit):
        cli.main([command, "--help"])
    lines = capsys.readouterr().out.splitlines()
    assert any(f"jaxsph {command} " in line for line in lines[1:] if not line.startswith("usage:"))


def test_dry_run_prints_estimate_and_config_with_set_and_writes_nothing(tmp_path, capsys):
    cfg = _write(tmp_path)
    assert cli.main(["run", str(cfg), "--dry-run", "--set", "scene.n=20", "--set", "time.t_end=0.1"]) == 0
    out = capsys.readouterr().out
    assert "scene taylor_green: 2D, up to 400 particles, 50 neighbour slots each, float32" in out
    assert "steps: 100 (51 snapshots)" in out  # step 0 and every 2nd step
    assert "n = 20\n" in out and "t_end = 0.1\n" in out  # the resolved config, overrides in
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg.toml"]


def test_set_values_are_toml_or_a_bare_string():
    from jaxsph.schema import parse_override

    assert parse_override("scene.n=40") == (["scene", "n"], 40)
    assert parse_override("time.dt=1e-3") == (["time", "dt"], 1e-3)
    assert parse_override("time.force_dt=true") == (["time", "force_dt"], True)
    assert parse_override("grid.f=[10, 20]") == (["grid", "f"], [10, 20])
    assert parse_override("scene.name=couette") == (["scene", "name"], "couette")
    assert parse_override("scene.wall.lubrication=\"film\"") == (["scene", "wall", "lubrication"], "film")
    with pytest.raises(ConfigError, match="not a TOML value"):
        parse_override("grid.f=[10,")


def test_set_on_sweep_and_calibrate_reaches_the_config(capsys):
    root = __import__("pathlib").Path(__file__).resolve().parents[2]
    assert cli.main(["sweep", str(root / "calibrate" / "sweep_rollers.toml"), "--dry-run", "--set", "model.n=8",
                     "--set", "grid.H0=[25]"]) == 0
    assert "N = 8, 4 x 1 = 4 grid points" in capsys.readouterr().out
    assert cli.main(["calibrate", str(root / "calibrate" / "rollers_vortex.toml"), "--dry-run",
                     "--set", "fit.steps=5"]) == 0
    assert "(at most 5 iterations)" in capsys.readouterr().out


def test_run_without_out_writes_beside_the_config(tmp_path, capsys):
    cfg = _write(tmp_path, name="tg.toml")
    assert cli.main(["run", str(cfg), "--quiet"]) == 0
    assert jio.is_complete(tmp_path / "out" / "tg.h5") and (tmp_path / "out" / "tg.xmf").exists()


def test_campaign_data_file_that_is_empty_is_named(tmp_path, capsys):
    import shutil
    from pathlib import Path

    root = Path(__file__).resolve().parents[2] / "calibrate"
    shutil.copytree(root / "data", tmp_path / "data")
    (tmp_path / "data" / "rollers_vortex_profile.csv").write_bytes(b"")
    camp = tmp_path / "c.toml"
    camp.write_text((root / "rollers_vortex.toml").read_text())
    assert cli.main(["calibrate", str(camp), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["jaxsph calibrate: error: data.path: 'data/rollers_vortex_profile.csv' is empty"]
    assert not (tmp_path / "o").exists()


def test_dry_run_refuses_what_the_output_folder_cannot_hold(tmp_path, capsys, monkeypatch):
    cfg = _write(tmp_path)
    # 11 snapshots and 3 checkpoints of 144 particles: 144 x 4 B x (11 x 6 + 3 x 9) = 53.6 kB
    monkeypatch.setattr(resources, "free_disk", lambda folder: 5e4)
    assert cli.main(["run", str(cfg), "--dry-run", "--out", str(tmp_path / "o.h5")]) == 2
    cap = capsys.readouterr()
    assert "steps: 20 (11 snapshots)" in cap.out
    assert cap.err.strip().startswith("jaxsph run: error: output: 11 snapshots of 144 particles need ~")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["cfg.toml"]
