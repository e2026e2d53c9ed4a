"""A corpus of malformed inputs for `jaxsph run`, `calibrate`, `sweep` and `reproduce --params`.

Each case must end with exit status 2, exactly one line on stderr (``jaxsph CMD: error: ...``)
that names the culprit, no traceback, and nothing left in the folder but the inputs (no output,
partial, checkpoint or lock file). The cases run in-process through ``jaxsph.cli.main``; a few
of the issue's cases also run as real subprocesses.
"""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from jaxsph import cli

ROOT = Path(__file__).resolve().parents[2]

RUN = """
[scene]
name = "taylor_green"
n = 12
[time]
t_end = 0.01
dt = 1e-3
[output]
snapshot_every = 5
"""

SWEEP = """
[model]
kind = "rollers"
n = 8
[params]
radius = "60 um"
moment = "2e-5 emu"
[time]
n_periods = 4
window_periods = 2
[grid]
f = [10, 20]
H0 = [25]
"""

CAMPAIGN = (ROOT / "calibrate" / "rollers_vortex.toml").read_text()


def _edit(text, old, new):
    assert old in text, old
    return text.replace(old, new, 1)


# (id, file text or bytes, extra argv, a fragment the error line must contain)
RUN_CASES = [
    ("scene-n-float", _edit(RUN, "n = 12", "n = 12.0"), [], "scene.n"),
    ("scene-n-string", _edit(RUN, "n = 12", 'n = "12"'), [], "scene.n"),
    ("scene-n-too-small", _edit(RUN, "n = 12", "n = 2"), [], "n"),
    ("scene-unknown-name", _edit(RUN, '"taylor_green"', '"taylor_grey"'), [], "scene.name"),
    ("scene-unknown-key", _edit(RUN, "n = 12", "n = 12\nwidth = 3"), [], "scene.width"),
    ("scene-dtype-float16", _edit(RUN, "n = 12", 'n = 12\ndtype = "float16"'), [], "dtype"),
    ("scene-kernel-unknown", _edit(RUN, "n = 12", 'n = 12\nkernel = "gauss"'), [], "kernel"),
    ("scene-U-nan", _edit(RUN, "n = 12", "n = 12\nU = nan"), [], "scene.U"),
    ("scene-U-inf", _edit(RUN, "n = 12", "n = 12\nU = inf"), [], "scene.U"),
    ("scene-U-1e200", _edit(RUN, "n = 12", "n = 12\nU = 1e200"), [], "scene.U"),
    ("scene-U-1e30-overflows-float32", _edit(RUN, "n = 12", "n = 12\nU = 1e30"), [], "rho0 c0^2"),
    ("scene-n-1e5-memory", _edit(RUN, "n = 12", "n = 100000"), [], "lower scene.n"),
    ("scene-n-negative-large", _edit(RUN, "n = 12", "n = -100000"), [], "scene.n = -100000"),
    ("scene-n-huge-int", _edit(RUN, "n = 12", "n = 9223372036854775807"), [], "memory"),
    ("scene-wall-on-fluid-scene", RUN + "[scene.wall]\nwall_friction = 1.0\n", [], "scene.wall"),
    ("roller-wall-unknown-key", '[scene]\nname = "single_roller"\n[scene.wall]\nzeta = 1.0\n[time]\nt_end = 1.0\n',
     [], "scene.wall.zeta"),
    ("time-missing", "[scene]\nname = \"taylor_green\"\n", [], "time"),
    ("t_end-zero", _edit(RUN, "t_end = 0.01", "t_end = 0"), [], "time.t_end"),
    ("t_end-negative", _edit(RUN, "t_end = 0.01", "t_end = -1.0"), [], "time.t_end"),
    ("t_end-string", _edit(RUN, "t_end = 0.01", 't_end = "1"'), [], "time.t_end"),
    ("t_end-inf", _edit(RUN, "t_end = 0.01", "t_end = inf"), [], "time.t_end"),
    ("t_end-1e12-auto-dt", _edit(_edit(RUN, "t_end = 0.01", "t_end = 1e12"), "dt = 1e-3", 'dt = "auto"'), [],
     "steps"),
    ("dt-1e-30", _edit(RUN, "dt = 1e-3", "dt = 1e-30"), [], "steps"),
    ("dt-zero", _edit(RUN, "dt = 1e-3", "dt = 0"), [], "time.dt"),
    ("dt-word", _edit(RUN, "dt = 1e-3", 'dt = "fast"'), [], "time.dt"),
    ("dt-above-t_end", _edit(RUN, "dt = 1e-3", "dt = 1.0"), [], "time.dt"),
    ("force_dt-with-auto", _edit(RUN, "dt = 1e-3", 'dt = "auto"\nforce_dt = true'), [], "time.force_dt"),
    ("force_dt-int", _edit(RUN, "dt = 1e-3", "dt = 1e-3\nforce_dt = 1"), [], "time.force_dt"),
    ("snapshot_every-zero", _edit(RUN, "snapshot_every = 5", "snapshot_every = 0"), [], "output.snapshot_every"),
    ("checkpoint-not-multiple", _edit(RUN, "snapshot_every = 5", "snapshot_every = 5\ncheckpoint_every = 7"), [],
     "output.checkpoint_every"),
    ("unknown-table", RUN + "[solver]\norder = 2\n", [], "solver"),
    ("duplicated-key", _edit(RUN, "n = 12", "n = 12\nn = 14"), [], "malformed TOML"),
    ("duplicated-table", RUN + "[time]\nt_end = 1.0\n", [], "malformed TOML"),
    ("malformed", RUN + "[solver\nx = 1\n", [], "malformed TOML"),
    ("empty-file", "", [], "empty"),
    ("binary-file", b"\x89HDF\r\n\x1a\n\x00\x00\xff\xfe", [], "not a text file"),
    ("set-no-equals", RUN, ["--set", "scene.n"], "--set"),
    ("set-unknown-key", RUN, ["--set", "scene.nn=4"], "scene.nn"),
    ("set-into-a-value", RUN, ["--set", "scene.n.x=4"], "scene.n"),
    ("set-bad-type", RUN, ["--set", "time.t_end=soon"], "time.t_end"),
    ("resume-and-overwrite", RUN, ["--resume", "--overwrite"], "--overwrite"),
    ("force-dt-without-resume", RUN, ["--force-dt"], "--force-dt"),
    ("out-folder-missing", RUN, ["--out", "/no/such/dir/x.h5"], "/no/such/dir"),
    ("out-is-a-folder", RUN, ["--out", "{tmp}"], "is a directory"),
    ("resume-without-checkpoint", RUN, ["--resume"], "no checkpoint"),
]

SWEEP_CASES = [
    ("sweep-n-zero", _edit(SWEEP, "n = 8", "n = 0"), [], "model.n"),
    ("sweep-n-1e5-memory", _edit(SWEEP, "n = 8", "n = 100000"), [], "lower model.n"),
    ("sweep-moment-1e40-emu", _edit(SWEEP, '"2e-5 emu"', '"1e40 emu"'), [], "n_sub"),
    ("sweep-kind-unknown", _edit(SWEEP, '"rollers"', '"swimmers"'), [], "model.kind"),
    ("sweep-radius-unit", _edit(SWEEP, '"60 um"', '"60 parsec"'), [], "params.radius"),
    ("sweep-radius-negative", _edit(SWEEP, '"60 um"', '"-60 um"'), [], "params.radius"),
    ("sweep-renamed-key", _edit(SWEEP, 'radius = "60 um"', "radius_um = 60"), [], "params.radius_um"),
    ("sweep-grid-empty", _edit(SWEEP, "f = [10, 20]", "f = []"), [], "grid.f"),
    ("sweep-grid-negative", _edit(SWEEP, "f = [10, 20]", "f = [-10, 20]"), [], "grid.f"),
    ("sweep-grid-strings", _edit(SWEEP, "f = [10, 20]", 'f = ["10 Hz"]'), [], "grid.f"),
    ("sweep-window-too-long", _edit(SWEEP, "window_periods = 2", "window_periods = 9"), [], "time.window_periods"),
    ("sweep-phases-partial", SWEEP + "[phases]\ngas = [10, 50]\n", [], "phases"),
    ("sweep-unknown-table", SWEEP + "[plot]\ncmap = 1\n", [], "plot"),
    ("sweep-duplicated-key", _edit(SWEEP, "n = 8", "n = 8\nn = 9"), [], "malformed TOML"),
    ("sweep-binary", b"\x00\x01\x02\xff" * 8, [], "not a text file"),
    ("sweep-bad-grid-arg", SWEEP, ["--grid", "f=ten"], "--grid"),
    ("sweep-batch-zero", SWEEP, ["--batch-size", "0"], "--batch-size"),
    ("sweep-set-bad", SWEEP, ["--set", "model.n=-1"], "model.n"),
    ("sweep-out-is-a-file", SWEEP, ["--out", "{tmp}/cfg.toml"], "not a folder"),
]

CAMPAIGN_CASES = [
    ("calib-name-int", _edit(CAMPAIGN, 'name = "rollers_vortex"', "name = 5"), [], "name"),
    ("calib-method-unknown", _edit(CAMPAIGN, 'method = "lbfgs"', 'method = "newton"'), [], "fit.method"),
    ("calib-steps-negative", _edit(CAMPAIGN, "steps = 30", "steps = -1"), [], "fit.steps"),
    ("calib-windows-zero", _edit(CAMPAIGN, "n_windows = 12", "n_windows = 0"), [], "windows.n_windows"),
    ("calib-param-unknown", CAMPAIGN + "\n[params.viscosity]\ninit = 1e-3\n", [], "params.viscosity"),
    ("calib-init-string", _edit(CAMPAIGN, "init = 0.42", 'init = "0.42"'), [], "init"),
    ("calib-data-missing", _edit(CAMPAIGN, "data/rollers_vortex_profile.csv", "data/nothing.csv"), [], "data.path"),
    ("calib-data-a-folder", _edit(CAMPAIGN, '"data/rollers_vortex_profile.csv"', '"data"'), [], "is a directory"),
    ("calib-data-a-device", _edit(CAMPAIGN, '"data/rollers_vortex_profile.csv"', '"/dev/null"'), [],
     "not a regular file"),
    ("calib-unknown-table", CAMPAIGN + "\n[plot]\ndpi = 100\n", [], "plot"),
    ("calib-duplicated-table", CAMPAIGN + "\n[fit]\nsteps = 3\n", [], "malformed TOML"),
    ("calib-binary", b"\xff\xd8\xff\xe0JFIF\x00", [], "not a text file"),
    ("calib-empty", "\n\n", [], "empty"),
    ("calib-set-bad-type", CAMPAIGN, ["--set", "fit.steps=many"], "fit.steps"),
    ("calib-out-is-a-file", CAMPAIGN, ["--out", "{tmp}/cfg.toml"], "not a folder"),
]

REPRODUCE_CASES = [
    ("params-spinners", _edit(SWEEP, '"rollers"', '"spinners"'), [], "model.kind"),
    ("params-n-string", _edit(SWEEP, "n = 8", 'n = "8"'), [], "model.n"),
    ("params-unknown-table", SWEEP + "[extra]\nx = 1\n", [], "extra"),
    ("params-binary", b"\x00" * 16 + b"\xff", [], "not a text file"),
]


def _inputs(tmp_path, text):
    cfg = tmp_path / "cfg.toml"
    cfg.write_bytes(text if isinstance(text, bytes) else text.encode())
    if "data/" in (text if isinstance(text, str) else ""):  # a campaign: its data files beside it
        shutil.copytree(ROOT / "calibrate" / "data", tmp_path / "data")
    return cfg


def _listing(path):
    return sorted(str(p.relative_to(path)) for p in path.rglob("*"))


def _argv(command, cfg, extra, tmp_path):
    extra = [a.replace("{tmp}", str(tmp_path)) for a in extra]
    if command == "run":
        out = [] if "--out" in extra else ["--out", str(tmp_path / "o.h5")]
        return ["run", str(cfg), *out, *extra]
    if command == "reproduce":
        return ["reproduce", "fig7", "--params", str(cfg), "--out", str(tmp_path / "rep"), *extra]
    return [command, str(cfg), *extra]


CASES = ([("run", *c) for c in RUN_CASES] + [("sweep", *c) for c in SWEEP_CASES]
         + [("calibrate", *c) for c in CAMPAIGN_CASES] + [("reproduce", *c) for c in REPRODUCE_CASES])


def test_corpus_size():
    assert len(CASES) >= 40 and {c[0] for c in CASES} == {"run", "sweep", "calibrate", "reproduce"}


@pytest.mark.parametrize("command,name,text,extra,fragment", CASES, ids=[f"{c[0]}-{c[1]}" for c in CASES])
def test_malformed_input_is_one_line_exit_2(tmp_path, capsys, command, name, text, extra, fragment):
    cfg = _inputs(tmp_path, text)
    before = _listing(tmp_path)
    rc = cli.main(_argv(command, cfg, extra, tmp_path))
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and lines[0].startswith(f"jaxsph {command}: error: "), err
    assert "Traceback" not in err and fragment in lines[0], lines[0]
    assert _listing(tmp_path) == before  # no output, partial, checkpoint or lock file left


@pytest.mark.parametrize("argv_of,fragment", [
    (lambda d: ["run", str(_inputs(d, _edit(RUN, "n = 12", "n = 100000"))), "--out", str(d / "o.h5")],
     "lower scene.n"),
    (lambda d: ["run", str(_inputs(d, RUN)), "--out", "/no/such/dir/x.h5"], "does not exist"),
    (lambda d: ["run", str(_inputs(d, _edit(RUN, "dt = 1e-3", "dt = 1e-30"))), "--out", str(d / "o.h5")], "steps"),
    (lambda d: ["calibrate", "/dev/null"], "not a regular file"),
], ids=["n-100000", "out-folder-missing", "dt-1e-30", "calibrate-dev-null"])
def test_issue_cases_in_a_real_process(tmp_path, argv_of, fragment):
    argv = argv_of(tmp_path)
    before = _listing(tmp_path)
    env = {**os.environ, "JAXSPH_CACHE_DIR": ""}
    p = subprocess.run([sys.executable, "-m", "jaxsph.cli", *argv], capture_output=True, text=True, env=env,
                       timeout=300)
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2, p.stderr
    assert len(lines) == 1 and fragment in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert _listing(tmp_path) == before
