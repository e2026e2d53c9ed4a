"""The unbatched Cholesky of reduced.spd_solver (jaxsph.reduced.seq_linalg).

With several CPU host devices jaxlib's batched LAPACK kernels hung the sharded sweeps (see
reduced.solve.unbatched_cholesky); there the Cholesky factor and solve stay unbatched under
vmap. Checked here: values and (float64) gradients against LU solves, nested vmap and
broadcast operands, and in subprocesses with two host devices that a sharded sweep runs, uses
no batched LAPACK call, maps each device over its own shard only, and matches the one-device
(batched Cholesky) result to 1e-5.
"""

import json
import os
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsph import reduced as R
from jaxsph.reduced import seq_linalg
from jaxsph.reduced import solve as RS


def _spd(key, batch, n, dtype=jnp.float32):
    k = jax.random.normal(key, batch + (n, n), dtype)
    return jnp.einsum("...ij,...kj->...ik", k, k) / n + jnp.eye(n, dtype=dtype)


def test_sequential_solve_values_nested_and_broadcast():
    a = _spd(jax.random.PRNGKey(0), (2, 3), 24)
    b = jax.random.normal(jax.random.PRNGKey(1), (2, 3, 24))
    ref = jnp.linalg.solve(a, b[..., None])[..., 0]
    solve = lambda m, v: seq_linalg.cho_solve(seq_linalg.cho_factor(m), v)
    np.testing.assert_allclose(jax.jit(jax.vmap(jax.vmap(solve)))(a, b), ref, rtol=2e-4, atol=1e-5)
    # one matrix, a batch of right-hand sides (factor unbatched, solve batched); matrix rhs
    c = seq_linalg.cho_factor(a[0, 0])
    x = jax.vmap(lambda v: seq_linalg.cho_solve(c, v))(b[0])
    np.testing.assert_allclose(x, jnp.linalg.solve(a[0, 0], b[0].T).T, rtol=2e-4, atol=1e-5)
    xm = jax.vmap(lambda m: seq_linalg.cho_solve(seq_linalg.cho_factor(m), jnp.eye(24)))(a[1])
    np.testing.assert_allclose(xm, jnp.linalg.inv(a[1]), rtol=2e-4, atol=1e-5)
    # the batched forms contain no batched LAPACK call
    hlo = jax.jit(jax.vmap(solve)).lower(a[0], b[0]).compile().as_text()
    calls = [ln for ln in hlo.splitlines() if "lapack_" in ln and "custom-call(" in ln]
    assert calls and all("f32[3," not in ln.split("custom-call(")[0] for ln in calls), calls


def test_sequential_spd_solver_gradients_float64(x64, monkeypatch):
    """vmap of grad through spd_solver on the unbatched path = grad through an LU solve."""
    assert not RS.unbatched_cholesky()  # one CPU device: the batched kernels
    monkeypatch.setattr(RS, "unbatched_cholesky", lambda: True)
    a = _spd(jax.random.PRNGKey(2), (3,), 16, jnp.float64)
    b = jax.random.normal(jax.random.PRNGKey(3), (3, 16), jnp.float64)

    def loss(solver):
        return lambda m, v: jnp.sum(jnp.sin(3.0 * solver(m, v)))

    ours_fn = jax.jit(jax.vmap(jax.grad(loss(lambda m, v: R.spd_solver(m, name=R.IMPLICIT_FACTOR)(v)), (0, 1))))
    hlo = ours_fn.lower(a, b).compile().as_text()
    calls = [ln for ln in hlo.splitlines() if "lapack_" in ln and "custom-call(" in ln]
    assert calls and all("f64[3," not in ln.split("custom-call(")[0] for ln in calls), calls  # unbatched
    ours = ours_fn(a, b)
    ref = jax.vmap(jax.grad(loss(jnp.linalg.solve), (0, 1)))(a, b)
    for g, r in zip(ours, ref):
        np.testing.assert_allclose(g, r, rtol=1e-10, atol=1e-12)


_SHARDED = """
import json, jax, jax.numpy as jnp, numpy as np
from jaxsph import reduced as R, sweep as S
from jaxsph.reduced import solve as RS
cfg = S.SweepConfig(n=32, steps_per_period=40, n_sub=10, n_periods=3, window_periods=1,
                    f=(10.0, 25.0, 40.0, 60.0), H0=(25.0, 50.0))
s0, base, st = S.build_model(cfg)
m = S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=1)
out = dict(devices=jax.device_count(), unbatched=RS.unbatched_cholesky(),
           **{k: np.asarray(v).tolist() for k, v in m.items()})
if jax.device_count() > 1:
    # each device factors its own 4 matrices one by one: no batched LAPACK call, a loop of 4
    mesh = jax.sharding.Mesh(np.array(jax.devices()), ("batch",))
    shard = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    k = jax.random.normal(jax.random.PRNGKey(0), (8, 16, 16))
    a = jax.device_put(jnp.einsum("bij,bkj->bik", k, k) / 16 + jnp.eye(16), shard)
    b = jax.device_put(jax.random.normal(jax.random.PRNGKey(1), (8, 16)), shard)
    loss = lambda m, v: jnp.sum(jnp.sin(R.spd_solver(m, name=R.IMPLICIT_FACTOR)(v)))
    f = jax.jit(jax.vmap(jax.grad(loss, (0, 1))))
    hlo = f.lower(a, b).compile().as_text()
    calls = [ln.split("custom-call(")[0] for ln in hlo.splitlines() if "lapack_" in ln and "custom-call(" in ln]
    out["lapack_results"] = calls
    out["loops_local"] = all("f32[8," not in ln for ln in hlo.splitlines() if " while(" in ln)
    ga, gb = f(a, b)
    ref = [jax.grad(loss, (0, 1))(np.asarray(a)[i], np.asarray(b)[i]) for i in range(8)]
    errs = []
    for i in range(8):
        ra, rb = jax.grad(loss, (0, 1))(np.asarray(a)[i], np.asarray(b)[i])
        errs += [float(jnp.max(jnp.abs(ga[i] - ra))), float(jnp.max(jnp.abs(gb[i] - rb)))]
    out["grad_err"] = max(errs)
print("RESULT " + json.dumps(out))
"""


def _run(devices):
    env = dict(os.environ, JAX_PLATFORMS="cpu", OPENBLAS_NUM_THREADS="1")
    env["XLA_FLAGS"] = " ".join([f for f in env.get("XLA_FLAGS", "").split() if "device_count" not in f]
                                + ([f"--xla_force_host_platform_device_count={devices}"] if devices > 1 else []))
    try:
        res = subprocess.run([sys.executable, "-c", textwrap.dedent(_SHARDED)], env=env, capture_output=True,
                             text=True, timeout=120)
    except subprocess.TimeoutExpired:
        pytest.fail(f"sweep on {devices} host device(s) did not finish in 120 s (LAPACK deadlock?)")
    line = [ln for ln in res.stdout.splitlines() if ln.startswith("RESULT ")]
    assert res.returncode == 0 and line, res.stderr[-2000:]
    return json.loads(line[-1][7:])


def test_two_device_sweep_sequential_cholesky_matches_one_device():
    """Two host devices (unbatched Cholesky) against one (batched Cholesky), to 1e-5. With the
    batched kernels the same 2-device sweep hung 2 / 2 times (killed at 60 s); the unbatched one
    finished 10 / 10 (~3.5 s each)."""
    two, one = _run(2), _run(1)
    assert two["devices"] == 2 and two["unbatched"] is True
    assert one["devices"] == 1 and one["unbatched"] is False
    assert two["lapack_results"] and all("f32[8," not in c and "f32[4," not in c for c in two["lapack_results"])
    assert two["loops_local"]
    assert two["grad_err"] < 1e-5
    metrics = [k for k in one if k not in ("devices", "unbatched")]
    assert "phi_R" in metrics and "speed" in metrics
    for k in metrics:
        np.testing.assert_allclose(two[k], one[k], rtol=1e-5, atol=1e-9, err_msg=k)
    assert np.isfinite(one["phi_R"]).all() and np.max(one["speed"]) > 0
