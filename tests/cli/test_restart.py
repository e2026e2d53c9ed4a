"""Restart after a real SIGKILL reaches the same final state as an uninterrupted run.

A ``jaxsph run`` subprocess is killed with SIGKILL after it has written a checkpoint beyond
step 0; the output must then not look complete, and ``--resume`` must finish the run with
the same snapshots (steps, times) and the same particle states as a run that was never
interrupted (bit for bit: same program, same inputs, same neighbour-list rebuilds).
"""

import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from jaxsph import checkpoint as jck
from jaxsph import io as jio
from jaxsph import cli

# 256 particles, 2000 steps (~3 s of stepping on 2 cores): long enough to be caught mid-run.
CFG = """
[scene]
name = "taylor_green"
n = 16
[time]
t_end = 0.2
dt = 1e-4
[output]
snapshot_every = 50
checkpoint_every = 400
"""

def jaxsph_run(*args):
    return [sys.executable, "-m", "jaxsph.cli", "run", *map(str, args)]


def _env():
    env = dict(os.environ)
    env.pop("JAX_ENABLE_X64", None)
    return env


def _checkpoint_step(path):
    try:
        return jck.read_checkpoint(path).step
    except Exception:  # not there yet
        return -1


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("restart")
    cfg = d / "cfg.toml"
    cfg.write_text(CFG)
    env = _env()
    # the uninterrupted reference and the run to be killed go side by side
    ref = subprocess.Popen(jaxsph_run(cfg, "--out", d / "ref.h5", "--quiet"), env=env,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    victim = subprocess.Popen(jaxsph_run(cfg, "--out", d / "cut.h5", "--quiet"), env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    ckpt = d / "cut.ckpt.h5"
    deadline = time.monotonic() + 120
    killed_after = None
    while time.monotonic() < deadline and victim.poll() is None:
        step = _checkpoint_step(ckpt)
        if step > 0:
            time.sleep(0.1)  # let it write a snapshot or two past the checkpoint
            victim.send_signal(signal.SIGKILL)
            killed_after = step
            break
        time.sleep(0.01)
    victim.wait(timeout=60)
    _, ref_err = ref.communicate(timeout=180)
    assert ref.returncode == 0, ref_err
    assert killed_after is not None, ("the run finished or failed before it could be killed: "
                                      + victim.stderr.read())
    assert victim.returncode == -signal.SIGKILL
    resume_step = jck.read_checkpoint(ckpt).step  # the checkpoint the resumed run starts from
    return d, killed_after, resume_step


def test_killed_run_leaves_no_complete_looking_file(runs):
    d, killed_after, _ = runs
    assert not (d / "cut.h5").exists()
    assert not (d / "cut.xmf").exists()
    partial = d / "cut.h5.partial"
    assert partial.exists() and not jio.is_complete(partial)
    with h5py.File(partial, "r") as f:
        assert not bool(f.attrs["complete"])
    ck = jck.read_checkpoint(d / "cut.ckpt.h5")
    assert ck.step >= killed_after > 0 and ck.step % 400 == 0


def test_resume_matches_uninterrupted_run(runs):
    d, _, resume_step = runs
    res = subprocess.run(jaxsph_run(d / "cfg.toml", "--out", d / "cut.h5", "--resume"),
                         env=_env(), capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stderr
    assert "resuming from" in res.stdout
    assert jio.is_complete(d / "cut.h5") and not (d / "cut.h5.partial").exists()
    assert not (d / "cut.ckpt.h5").exists() and (d / "cut.xmf").exists()
    a, b = jio.read_output(d / "ref.h5"), jio.read_output(d / "cut.h5")
    # same snapshots: no duplicates or gaps from the steps redone after the checkpoint
    np.testing.assert_array_equal(a["step"], b["step"])
    np.testing.assert_array_equal(a["step"], np.arange(0, 2001, 50))
    np.testing.assert_array_equal(a["time"], b["time"])
    assert a["config"] == b["config"] and a["attrs"]["dt"] == b["attrs"]["dt"]
    # The driver rebuilds the neighbour list at every checkpoint, exactly as a resumed run
    # does, so the resumed run repeats the uninterrupted one bit for bit. (Round-off alone
    # would not do here: this small vortex amplifies a one-ulp difference ~4x per 100 steps.)
    for name in ("r", "v", "rho", "p"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert int(np.searchsorted(a["step"], resume_step)) < len(a["step"]) - 1


def test_resume_of_complete_run_is_a_no_op(runs, capsys):
    d, _, _ = runs
    before = (d / "ref.h5").stat().st_mtime_ns
    rc = cli.main(["run", str(d / "cfg.toml"), "--out", str(d / "ref.h5"), "--resume"])
    assert rc == 0 and "already complete" in capsys.readouterr().out
    assert (d / "ref.h5").stat().st_mtime_ns == before
