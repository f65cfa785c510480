"""rpfd.blas: the OpenBLAS thread pools are set and restored; the daemon runs with one BLAS thread."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg  # noqa: F401  (loads scipy's own OpenBLAS)

from rpfd.blas import blas_threads, restore_blas_threads, set_blas_threads


def test_set_and_restore_blas_threads():
    np.ones((4, 4)) @ np.ones((4, 4))
    start = blas_threads()
    if not start:
        pytest.skip("no OpenBLAS loaded (another BLAS)")
    before = set_blas_threads(1)
    try:
        assert before == start
        assert all(n == 1 for n in blas_threads().values())
        a = np.arange(12.0).reshape(3, 4)
        assert np.array_equal(a @ a.T, np.einsum("ij,kj->ik", a, a))  # still computes
    finally:
        restore_blas_threads(before)
    assert blas_threads() == start


def test_daemon_runs_with_one_blas_thread(monkeypatch):
    """While the daemon runs (virtual clock) every OpenBLAS has one thread; afterwards the previous counts."""
    import rpfd.daemon.pipeline as P
    from rpfd.daemon import clock
    from rpfd.profile import load_profile

    seen = []
    real_tick = P.ControlStep.tick

    def tick(self, *a, **kw):
        if not seen:
            seen.append(blas_threads())
        return real_tick(self, *a, **kw)

    monkeypatch.setattr(P.ControlStep, "tick", tick)
    start = blas_threads()
    prof = load_profile("configs/sim.yaml")
    prof.sim.duration_s = 0.5
    prof.logging.enabled = False
    clock.run(P.Daemon(prof, install_signals=False, virtual_clock=True).run(), virtual=True)
    assert seen and all(n == P.BLAS_THREADS for n in seen[0].values())
    assert blas_threads() == start
