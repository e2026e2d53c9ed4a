"""An earlier attempt at the rollers' phase order, kept as a record (not in the default test suite).

Effective inertia and rotational drag alone (experiments/reduced/sweep_rollers_phases.toml, no
heading alignment) give no vortex; the supported setting is calibrate/sweep_rollers_heading.toml
(tests/workflows/test_sweep.py::test_rollers_phase_order_heading_4x4). Run with

    python -m pytest -q -m slow experiments/reduced/test_phase_order_effective.py
"""

import os

import numpy as np
import pytest

from jaxsph import sweep as S


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason=(
    "no vortex at high frequency even with effective inertia and rotational drag "
    "(experiments/reduced/sweep_rollers_phases.toml: I x 55, alpha_r x 20, Lambda(50 Oe) = 40, 6.4, 2.5, 1.1 at "
    "10, 25, 40, 60 Hz). Measured (N = 64, 150 periods, last 50): |phi_R| at 50 Oe = 0.086, 0.085, "
    "0.330, 0.105 (speed 0.57, 2.30, 1.40, 2.84 mm/s; polar 0.16, 0.13, 0.33, 0.18): gas, gas, "
    "intermittent flocking, gas; max |phi_R| at 60 Hz over H0 = 30-75 Oe is 0.28. The model's "
    "only heading-turning torque is the dipole torque: it binds colliding rollers into polar "
    "doublets (flocks) but nothing turns a flock tangentially in the trap, so no vortex forms"))
def test_rollers_phase_order_effective_4x4():
    """The paper's order on the effective-parameter config, at the paper's 50 Oe: gas at 10 Hz
    (|phi_R| < 0.1 with the rollers moving, speed > 0.2 mm/s), flocking at an intermediate
    frequency (0.15 < |phi_R| < 0.5 and polar order > 0.2 at 25 or 40 Hz), and a vortex at 60 Hz
    (|phi_R| > 0.6 at some H0 >= 50 Oe). All three are checked together, so the failure message
    names which is missing. 4x4 grid compiled once, N = 64, 150 periods (~3 min on 2 cores)."""
    cfg = S.load_config(os.path.join(os.path.dirname(__file__), "sweep_rollers_phases.toml"))
    s0, base, st = S.build_model(cfg)
    S.clear_runner_cache()
    before = S.trace_count()
    n_window = cfg.window_periods * cfg.steps_per_period // st.every
    m = S.run_sweep(s0, base, st, cfg.f, cfg.H0, n_window=n_window)  # as the CLI: one batch
    assert S.trace_count() - before == 1
    assert cfg.f == (10.0, 25.0, 40.0, 60.0) and cfg.H0 == (30.0, 50.0, 60.0, 75.0)
    phi, polar, speed = m["phi_R"], m["polar"], m["speed"]
    gas = phi[0, 1] < 0.1 and speed[0, 1] > 0.2e-3
    flock = any(0.15 < phi[i, 1] < 0.5 and polar[i, 1] > 0.2 for i in (1, 2))
    vortex = phi[3, 1:].max() > 0.6
    assert gas and flock and vortex, (f"gas {gas}, flocking {flock}, vortex {vortex}: |phi_R| = "
                                      f"{np.array2string(phi, precision=3)}, polar = "
                                      f"{np.array2string(polar, precision=3)}")
