"""The deferred BLAS probe of ``fog_drift_compensator.jit``: a replay start does not import
scipy.linalg, numba's own ``ensure_blas`` is back in place, and kernels that do use BLAS or
LAPACK still compile and compute right."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def test_replay_start_does_not_import_scipy_linalg(tmp_path):
    code = (
        'import sys\n'
        'from fog_drift_compensator.replay import replay_bag\n'
        f'replay_bag({str(ROOT / "bags" / "sim_static.mcap")!r}, {str(tmp_path / "o.mcap")!r})\n'
        'import numba.np.arraymath as am\n'
        'print("scipy.linalg" in sys.modules, am._HAVE_BLAS)\n'
    )
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, timeout=300)
    assert out.stdout.split() == ['False', 'True']
    assert (tmp_path / 'o.mcap').stat().st_size > 0


def test_numba_blas_and_lapack_still_work():
    import numba.np.linalg as nplinalg

    from fog_drift_compensator.jit import _defer_blas_probe, njit

    assert nplinalg.ensure_blas.__module__ == 'numba.np.linalg'
    assert _defer_blas_probe() is False  # arraymath already imported: nothing to do

    @njit(cache=False)
    def dot_solve(a, b, x):
        return np.dot(a, b), np.linalg.solve(a, x), np.dot(x, x)

    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 4)) + 4 * np.eye(4)
    b = rng.normal(size=(4, 3))
    x = rng.normal(size=4)
    ab, s, xx = dot_solve(a, b, x)
    np.testing.assert_allclose(ab, a @ b, rtol=1e-12)
    np.testing.assert_allclose(a @ s, x, rtol=1e-10, atol=1e-12)
    assert abs(xx - x @ x) < 1e-12


def test_loaded_signatures_lists_a_new_signature_after_a_call():
    """``loaded_signatures`` sees a kernel's signature appear on its first call with new
    argument types (what the warm-up tests compare)."""
    import types

    import numpy as np

    from fog_drift_compensator.jit import loaded_signatures, njit

    mod = types.ModuleType('scratch_kernels')

    @njit
    def twice(x):
        return 2.0 * x

    mod.twice = twice
    before = loaded_signatures(mod)
    assert before == {'scratch_kernels.twice': set()}
    twice(np.ones(3))
    after = loaded_signatures(mod)['scratch_kernels.twice']
    assert len(after) == 1 and 'float64' in next(iter(after))
    twice(np.ones(3))  # the same types: nothing new
    assert loaded_signatures(mod)['scratch_kernels.twice'] == after
