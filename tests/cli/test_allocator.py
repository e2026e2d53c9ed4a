"""jaxsph.process: glibc keeps freed blocks for the next malloc (no fresh, zero-filled pages)."""

import os
import subprocess
import sys

import pytest

PROBE = """
import resource
import numpy as np
import jaxsph
from jaxsph import process
process.configure()
x = np.ones(6 << 20, np.float32); del x  # a 24 MiB block, allocated and freed once
r0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(20):
    x = np.ones(6 << 20, np.float32); x.sum(); del x
print(process.tune_malloc(), (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - r0) / 20)
"""


def _probe(setting):
    env = {**os.environ, "JAXSPH_MALLOC_TUNING": setting}
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, check=True, capture_output=True, text=True).stdout
    applied, faults = out.split()
    return applied == "True", float(faults)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc malloc settings are Linux-only")
def test_tuned_malloc_reuses_a_freed_24_mib_block_without_page_faults():
    """With the settings applied by jaxsph.process.configure(), a 24 MiB array allocated and freed 20 times costs
    < 5 minor page faults a time (a fresh mapping would fault 6,144 pages). Opting out with
    JAXSPH_MALLOC_TUNING=0 leaves glibc's defaults (reported as not applied)."""
    applied, faults = _probe("1")
    if not applied:
        pytest.skip("not glibc: mallopt unavailable")
    assert faults < 5, faults
    assert _probe("0")[0] is False


def test_importing_jaxsph_changes_no_process_state():
    """``import jaxsph`` (and its main subpackages) leaves the environment and malloc alone;
    ``jaxsph.reduced`` is reachable as an attribute."""
    code = ("import os, jaxsph; jaxsph.reduced; jaxsph.sph; jaxsph.colloids; "
            "from jaxsph import process; print(os.environ.get('OPENBLAS_NUM_THREADS'), process._applied)")
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    out = subprocess.run([sys.executable, "-c", code], env=env, check=True, capture_output=True, text=True).stdout
    assert out.split() == ["None", "None"]
