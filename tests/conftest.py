"""Shared test fixtures.

Float32 is the default everywhere; tests that need float64 (gradient checks) use the
``x64`` fixture, which enables it only inside the test through ``jax.enable_x64``.
"""

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before anything loads OpenBLAS (see jaxsph.process)
# the CLI's persistent compilation cache (under the home directory) stays off in tests; its rules
# are checked in tests/cli/test_cli_run.py. The tests' own cache is below: temporary, one per run.
os.environ.setdefault("JAXSPH_CACHE_DIR", "")

import shutil  # noqa: E402
import tempfile  # noqa: E402

import jax  # noqa: E402
import pytest  # noqa: E402

# One XLA compilation cache for the whole test run, shared by the pytest-xdist workers and removed
# at the end: many tests build the same small scenes and compile the same programs, which the
# cache then loads instead of compiling again. The first process to load this file (pytest, or
# xdist's controller) names the directory and the workers it starts inherit the name through the
# environment; every run starts empty. JAXSPH_TEST_XLA_CACHE=0 runs without it. A directory the
# caller named in JAXSPH_TEST_XLA_CACHE_DIR is used but never removed.
_NAMED_HERE = "JAXSPH_TEST_XLA_CACHE_DIR" not in os.environ
TEST_XLA_CACHE = os.environ.setdefault("JAXSPH_TEST_XLA_CACHE_DIR",
                                       os.path.join(tempfile.gettempdir(), f"jaxsph-test-xla-{os.getpid()}"))
if os.environ.get("JAXSPH_TEST_XLA_CACHE", "1") != "0":
    jax.config.update("jax_compilation_cache_dir", TEST_XLA_CACHE)


def pytest_sessionfinish(session, exitstatus):
    # the process that named the directory (pytest, or xdist's controller after every worker is done)
    if _NAMED_HERE and not hasattr(session.config, "workerinput"):
        shutil.rmtree(TEST_XLA_CACHE, ignore_errors=True)


@pytest.fixture
def x64():
    with jax.enable_x64(True):
        yield
