"""Shared test fixtures.

Float32 is the default everywhere; tests that need float64 (gradient checks) use the
``x64`` fixture, which enables it only inside the test through ``jax.enable_x64``.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before anything loads OpenBLAS (jaxsph.reduced)
# the CLI's persistent compilation cache stays off in tests (every compile is measured fresh, and
# nothing is written under the home directory); tests/test_cli_run.py checks its rules
os.environ.setdefault("JAXSPH_CACHE_DIR", "")

import jax  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture
def x64():
    with jax.enable_x64(True):
        yield
