"""`jaxsph run` end to end: the bundled example, unstable runs, overwrite and resume rules; the
command's top-level options (--help, --version, --x64)."""

import re
import subprocess
import sys
import time
import types
from pathlib import Path

import h5py
import numpy as np
import pytest

from jaxsph import cli
from jaxsph import checkpoint as jck
from jaxsph import io as jio
from jaxsph.config import load_config
from jaxsph.scenes import REGISTRY
from jaxsph import driver
import jaxsph

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "taylor_green_2d.toml"

SMALL = """
[scene]
name = "taylor_green"
n = 12
[time]
t_end = {t_end}
{dt}
[output]
snapshot_every = {snap}
checkpoint_every = {ckpt}
"""


def run_cli(argv):
    return cli.main(argv)


def write(tmp_path, t_end=0.02, dt="dt = 1e-3", name="cfg.toml", snap=10, ckpt=20):
    p = tmp_path / name
    p.write_text(SMALL.format(t_end=t_end, dt=dt, snap=snap, ckpt=ckpt))
    return p


# dt forced to ~20x the acoustic limit: blows up within a few steps. A checkpoint after
# every step makes "the last good checkpoint" exactly the step before the failure.
UNSTABLE = dict(t_end=1.0, dt="dt = 0.05\nforce_dt = true", snap=1, ckpt=1)


def test_bundled_example_runs(tmp_path, capsys):
    rc = run_cli(["run", str(EXAMPLE), "--out", str(tmp_path / "tg.h5")])
    out = capsys.readouterr().out
    assert rc == 0
    assert re.search(r"time-step limits \[s\]: acoustic .* viscous .* force .*", out)
    assert re.search(r"^dt = \S+ s", out, re.M)
    d = jio.read_output(tmp_path / "tg.h5")
    assert np.all(np.isfinite(d["r"])) and d["step"][-1] == d["attrs"]["n_steps"]
    assert d["time"][-1] == pytest.approx(d["config"]["time"]["t_end"], rel=1e-5)
    assert (tmp_path / "tg.xmf").exists()
    # what the example's comment promises: the vortex decays as exp(-8 pi^2 t / Re)
    vmax = np.sqrt((d["v"][-1] ** 2).sum(-1)).max()
    re_ = d["config"]["scene"]["re"]
    assert vmax / np.exp(-8 * np.pi**2 * d["time"][-1] / re_) == pytest.approx(1.0, abs=0.05)


def test_unstable_run_exits_3_and_keeps_last_checkpoint(tmp_path, capsys):
    cfg = write(tmp_path, **UNSTABLE)
    rc = run_cli(["run", str(cfg), "--out", str(tmp_path / "o.h5")])
    cap = capsys.readouterr()
    assert "FORCED" in cap.out  # the start-up line says dt is above the stable limit
    # stderr: the progress bar (closed with a newline), then the one-line error message
    msg = cap.err.strip().splitlines()[-1]
    assert rc == 3 and msg.startswith("jaxsph run: unstable:"), cap.err
    assert cap.err.count("jaxsph run:") == 1
    m = re.search(r"unstable at step (\d+)", msg)
    assert m, msg
    bad_step = int(m.group(1))
    assert "likely cause" in msg and "o.ckpt.h5" in msg
    # nothing looks complete; the partial output and the last good checkpoint are kept
    assert not (tmp_path / "o.h5").exists() and not (tmp_path / "o.xmf").exists()
    partial = tmp_path / "o.h5.partial"
    with h5py.File(partial, "r") as f:
        assert not bool(f.attrs["complete"]) and f.attrs["status"].startswith("unstable")
        assert f["step"][-1] < bad_step
    ck = jck.read_checkpoint(tmp_path / "o.ckpt.h5")
    assert ck.step == bad_step - 1
    rho = ck.state_leaves["particles.rho"]
    assert np.all(np.isfinite(ck.state_leaves["particles.r"])) and 0.5 < rho.min() <= rho.max() < 1.5


def test_overwrite_and_leftover_rules(tmp_path, capsys):
    cfg = write(tmp_path)
    out = str(tmp_path / "o.h5")
    assert run_cli(["run", str(cfg), "--out", out, "--quiet"]) == 0
    first_id = jio.read_output(out)["attrs"]["run_id"]
    # a run that died after renaming its output but before deleting its checkpoint:
    # --resume just tidies up

    c = load_config(cfg)
    sc = REGISTRY[c.scene_name](**c.scene_kwargs)
    jck.write_checkpoint(tmp_path / "o.ckpt.h5", state=sc.state, params=sc.params, static=sc.static,
                         config=c, dt=1e-3, n_steps=20, n_snapshots=1, run_id=first_id)
    assert run_cli(["run", str(cfg), "--out", out, "--resume", "--quiet"]) == 0
    assert not (tmp_path / "o.ckpt.h5").exists() and jio.is_complete(out)
    # a complete output is not replaced without --overwrite
    assert run_cli(["run", str(cfg), "--out", out, "--quiet"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert run_cli(["run", str(cfg), "--out", out, "--quiet", "--overwrite"]) == 0
    assert jio.read_output(out)["attrs"]["run_id"] != first_id
    # leftovers of an unfinished run block a fresh start: --resume or --overwrite
    (tmp_path / "x.h5.partial").write_bytes(b"")
    assert run_cli(["run", str(cfg), "--out", str(tmp_path / "x.h5"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--resume" in err and "--overwrite" in err


def test_resume_refuses_a_changed_config(tmp_path, capsys):
    cfg = write(tmp_path, **UNSTABLE)  # dies, keeps a checkpoint
    out = str(tmp_path / "o.h5")
    assert run_cli(["run", str(cfg), "--out", out, "--quiet"]) == 3
    capsys.readouterr()
    changed = write(tmp_path, **{**UNSTABLE, "dt": "dt = 0.001"}, name="changed.toml")
    assert run_cli(["run", str(changed), "--out", out, "--resume", "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "time.dt" in lines[0]
    assert (tmp_path / "o.ckpt.h5").exists() and (tmp_path / "o.h5.partial").exists()


def test_resume_without_checkpoint(tmp_path, capsys):
    cfg = write(tmp_path)
    rc = run_cli(["run", str(cfg), "--out", str(tmp_path / "none.h5"), "--resume"])
    lines = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "checkpoint" in lines[0]


def test_sigterm_marks_interrupted_and_keeps_checkpoint(tmp_path):
    """SIGTERM (a batch scheduler's notice) stops the run cleanly: exit 130, resumable."""
    import os
    import signal
    import subprocess
    import sys

    cfg = write(tmp_path, t_end=0.5, dt="dt = 1e-4", snap=50, ckpt=100)  # 5000 steps
    proc = subprocess.Popen([sys.executable, "-m", "jaxsph.cli", "run", str(cfg), "--out",
                             str(tmp_path / "o.h5"), "--quiet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if jck.read_checkpoint(tmp_path / "o.ckpt.h5").step > 0:
                break
        except Exception:
            pass
        time.sleep(0.01)
    assert proc.poll() is None, "the run ended before it could be stopped: " + proc.stderr.read()
    os.kill(proc.pid, signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted" in err
    with h5py.File(tmp_path / "o.h5.partial", "r") as f:
        assert f.attrs["status"] == "interrupted" and not bool(f.attrs["complete"])
    assert jck.read_checkpoint(tmp_path / "o.ckpt.h5").step > 0
    assert not (tmp_path / "o.h5").exists()


def test_sigterm_swallowed_inside_a_finaliser_still_stops_the_run(monkeypatch):
    """A SIGTERM that lands while Python runs a finaliser (__del__, a weakref callback) has its
    KeyboardInterrupt dropped by Python ("Exception ignored in ..."); the handler's flag must still
    stop the run at the next chunk (driver._stop_if_signalled). Seen once in CI: the run went on to
    the end and exited 0."""
    import gc
    import os
    import signal
    import sys

    dropped = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: dropped.append(u.exc_type))

    class Finalised:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(100000):  # the handler runs between these bytecodes, inside __del__
                pass

    before = signal.getsignal(signal.SIGTERM)
    with driver._sigterm_as_interrupt():
        driver._stop_if_signalled()  # nothing seen yet: no exception
        x = Finalised()
        del x
        gc.collect()
        assert dropped == [KeyboardInterrupt]  # Python dropped the handler's exception
        with pytest.raises(KeyboardInterrupt, match="signal"):
            driver._stop_if_signalled()
    driver._stop_if_signalled()  # cleared on leaving: a later run starts clean
    assert signal.getsignal(signal.SIGTERM) is before  # the caller's handler is back


def test_compilation_cache_dir_rules(tmp_path, monkeypatch):
    """The CLI's persistent XLA cache: default under XDG_CACHE_HOME, JAXSPH_CACHE_DIR names or
    (empty) disables it, a user's JAX_COMPILATION_CACHE_DIR wins, an unwritable place turns it off."""
    monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
    monkeypatch.delenv("JAXSPH_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cli.compilation_cache_dir() == str(tmp_path / "xdg" / "jaxsph" / "xla")
    assert (tmp_path / "xdg" / "jaxsph" / "xla").is_dir()
    monkeypatch.setenv("JAXSPH_CACHE_DIR", str(tmp_path / "mine"))
    assert cli.compilation_cache_dir() == str(tmp_path / "mine")
    monkeypatch.setenv("JAXSPH_CACHE_DIR", "")
    assert cli.compilation_cache_dir() is None
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    monkeypatch.setenv("JAXSPH_CACHE_DIR", str(blocker / "xla"))
    assert cli.compilation_cache_dir() is None
    monkeypatch.setenv("JAXSPH_CACHE_DIR", str(tmp_path / "mine"))
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
    assert cli.compilation_cache_dir() is None


def test_force_dt_on_a_fluid_run_is_refused_before_the_output_is_touched(tmp_path, capsys):
    """--resume --force-dt of a run without colloids: one-line refusal (exit 2), and the partial
    output keeps the status the failed run left (it is not reopened as "running")."""
    cfg = write(tmp_path, **UNSTABLE)  # dies, keeps a checkpoint and the partial output
    out = str(tmp_path / "o.h5")
    assert run_cli(["run", str(cfg), "--out", out, "--quiet"]) == 3
    capsys.readouterr()
    partial = tmp_path / "o.h5.partial"
    with h5py.File(partial, "r") as f:
        before = (str(f.attrs["status"]), int(f["step"].shape[0]))
    assert run_cli(["run", str(cfg), "--out", out, "--resume", "--force-dt", "--quiet"]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "--force-dt" in lines[0] and "not a coupled colloid run" in lines[0]
    with h5py.File(partial, "r") as f:
        assert (str(f.attrs["status"]), int(f["step"].shape[0])) == before
        assert before[0].startswith("unstable")
    assert (tmp_path / "o.ckpt.h5").exists()


def _python(code):
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)


def test_help_and_version_do_not_import_jax():
    """`jaxsph --help`, `jaxsph --version` and `jaxsph run --help` (also with --x64) answer without
    importing jax; the help text is plain."""
    code = ("import sys\nfrom jaxsph.cli import main\nfor argv in (['--help'], ['--version'], ['run', '--help'],"
            " ['--x64', 'run', '--help']):\n"
            "    try:\n        main(argv)\n    except SystemExit as e:\n        assert e.code == 0, e.code\n"
            "print('JAX_IMPORTED', 'jax' in sys.modules)\n")
    res = _python(code)
    assert res.returncode == 0, res.stderr
    assert "JAX_IMPORTED False" in res.stdout
    assert "jaxsph 0.1.0" in res.stdout.splitlines()
    assert "usage: jaxsph" in res.stdout and "``" not in res.stdout


def test_version_option_prints_the_package_version(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"jaxsph {jaxsph.__version__}" == "jaxsph 0.1.0"


@pytest.mark.parametrize("argv", [["--x64", "fake"], ["fake", "--x64"], ["fake"]])
def test_x64_is_accepted_before_or_after_the_subcommand(monkeypatch, argv):
    """--x64 on either side of the subcommand reaches the jax settings and the subcommand's args."""
    seen = {}
    fake = types.ModuleType("jaxsph_test_fake_command")
    fake.add_arguments = lambda parser: parser.add_argument("--flag", action="store_true")
    fake.main = lambda args: seen.setdefault("x64", args.x64) and 0
    monkeypatch.setitem(sys.modules, fake.__name__, fake)
    monkeypatch.setitem(cli.SUBCOMMANDS, "fake", (fake.__name__, "a test subcommand"))
    monkeypatch.setattr(cli, "_configure_jax", lambda cache, x64: seen.setdefault("configured_x64", x64))
    assert cli.main(argv) == 0
    want = "--x64" in argv
    assert seen == {"x64": want, "configured_x64": want}


def test_devices_option_gives_the_one_device_result(tmp_path):
    """`jaxsph run --devices 2` (2 host CPU devices) writes the same snapshots as one device, to
    round-off (the two programs may sum the pair terms in another order);
    more devices than visible, and --devices 0, are one-line errors."""
    cfg = tmp_path / "tg.toml"
    cfg.write_text(SMALL.format(t_end=0.02, dt="", snap=5, ckpt=100))
    code = (
        "import sys\nfrom jaxsph.cli import main\n"
        f"a = main(['run', {str(cfg)!r}, '--out', {str(tmp_path / 'one.h5')!r}, '--quiet'])\n"
        f"b = main(['run', {str(cfg)!r}, '--out', {str(tmp_path / 'two.h5')!r}, '--quiet', '--devices', '2'])\n"
        f"c = main(['run', {str(cfg)!r}, '--out', {str(tmp_path / 'three.h5')!r}, '--quiet', '--devices', '3'])\n"
        "print('RC', a, b, c)\n")
    env = dict(__import__("os").environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert "RC 0 0 2" in res.stdout, res.stdout + res.stderr
    err = [ln for ln in res.stderr.splitlines() if "error" in ln]
    assert len(err) == 1 and "devices" in err[0] and "Traceback" not in res.stderr, res.stderr
    assert not (tmp_path / "three.h5").exists() and not (tmp_path / "three.h5.partial").exists()
    with h5py.File(tmp_path / "one.h5") as f1, h5py.File(tmp_path / "two.h5") as f2:
        assert f1["r"].shape == f2["r"].shape and f1["r"].shape[0] >= 2
        ulp16 = 16 * np.finfo(np.float32).eps
        for name in ("r", "v", "rho"):  # equal within round-off: 16 float32 ulp of the field's scale
            a, b = f1[name][()], f2[name][()]
            np.testing.assert_allclose(b, a, rtol=0, atol=ulp16 * np.abs(a).max())
        # p = c0^2 (rho - rho0) (Tait, linearised) carries rho's round-off times c0^2
        c0 = float(f1["params/c0"][()])
        np.testing.assert_allclose(f2["p"][()], f1["p"][()], rtol=0,
                                   atol=ulp16 * c0**2 * np.abs(f1["rho"][()]).max())
    assert run_cli(["run", str(cfg), "--out", str(tmp_path / "z.h5"), "--devices", "0"]) == 2
