"""The fluid split over 2 host CPU devices gives the one-device state.

The 2-device run is a subprocess (tests/sph/sharded_case.py): XLA_FLAGS must make the devices
visible before jax is imported. The one-device reference runs here meanwhile. Every case has a
particle count that 2 does not divide; the slow ones use the cell-list search or overflow the
list (a wider one is allocated mid-run). Tolerance per field (r, v, rho, acc): |two - one| <=
tol x max |one|, tol = 64 float32 ulp (64 x 1.19e-7) for the float32 Taylor-Green vortices and
1e-12 for the float64 walled Poiseuille channel; 16 times that for the acceleration, a sum of
pressure terms far larger than itself. The one-device program loops over its blocks directly and
the sharded one through a vmap over the devices, which XLA fuses differently, so their sums round
differently: two one-device programs that differ only so (the loop with and without a vmap of
one) end the 50 float32 Taylor-Green steps 2 ulp apart in r, 21 in v, 4 in rho and 449 in acc.
A missing halo or a wrongly split row would be off by orders of magnitude more.
"""

import os
import subprocess
import sys

import jax
import numpy as np
import pytest

import sharded_case
from jaxsph.errors import ConfigError
from jaxsph.sph.sharding import select_devices

HERE = os.path.dirname(os.path.abspath(__file__))
TOL = {np.dtype(np.float32): 64 * np.finfo(np.float32).eps, np.dtype(np.float64): 1e-12}


DEFAULT_CASES = ("poiseuille", "taylor_green")
SLOW_CASES = ("taylor_green_cells", "taylor_green_overflow")  # the cell-list search; a list overflow


def _start_two_devices(cases, out):
    """Start the 2-device runs of ``cases`` in one subprocess; returns (process, wait() -> out)."""
    env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2", JAX_PLATFORMS="cpu")
    proc = subprocess.Popen([sys.executable, os.path.join(HERE, "sharded_case.py"), str(out), "2", *cases],
                            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def wait():
        _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err[-3000:]
        return out

    return proc, wait


@pytest.fixture(scope="module")
def two_devices(tmp_path_factory):
    """The 2-device runs of the default cases, all in one subprocess started now."""
    proc, wait = _start_two_devices(DEFAULT_CASES, tmp_path_factory.mktemp("two_devices"))
    yield wait
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def _compare(case, one, two):
    assert int(two["step"]) == int(one["step"]) == 50
    # the same list reallocations (the overflow case must have had some)
    assert int(two["n_reallocations"]) == int(one["n_reallocations"])
    assert int(one["n_reallocations"]) > 0 or not case.endswith("overflow")
    assert two["t"] == pytest.approx(float(one["t"]), rel=1e-12)
    for key in ("r", "v", "rho", "acc"):
        tol = TOL[one["r"].dtype] * (16 if key == "acc" else 1)
        assert two[key].shape == one[key].shape and two[key].dtype == one[key].dtype
        scale = np.max(np.abs(one[key]))
        assert scale > 0, key
        np.testing.assert_array_less(np.abs(two[key] - one[key]), tol * scale + np.finfo(one["r"].dtype).tiny,
                                     err_msg=f"{case}: field {key}")
    # the list kept between calls is split by rows: 2 shards of ceil(n / 2) rows each
    rows = -(-int(one["n"]) // 2)
    assert two["shard_shapes"].tolist() == [[rows, int(two["width"])]] * 2
    # and the compiled chunk holds the in-program list as rows of ceil(n / 2) per device
    assert bool(two["list_rows_split"])


@pytest.mark.parametrize("case", DEFAULT_CASES)
def test_two_devices_equal_one(case, two_devices):
    one = sharded_case.run(case, None)  # the one-device reference, while the subprocess runs
    _compare(case, one, np.load(two_devices() / f"{case}.npz"))


@pytest.mark.slow
@pytest.mark.parametrize("case", SLOW_CASES)
def test_two_devices_equal_one_slow(case, tmp_path):
    proc, wait = _start_two_devices([case], tmp_path)
    try:
        one = sharded_case.run(case, None)
        _compare(case, one, np.load(wait() / f"{case}.npz"))
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_device_count_errors():
    n = len(jax.devices())
    with pytest.raises(ConfigError, match=rf"devices = {n + 1}: only {n} "):
        select_devices(n + 1)
    with pytest.raises(ConfigError, match="devices = 0: must be a positive integer"):
        select_devices(0)
    with pytest.raises(ConfigError, match="non-empty list of jax devices"):
        select_devices([])
    assert select_devices(1) == jax.devices()[:1]
