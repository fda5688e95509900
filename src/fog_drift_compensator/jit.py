"""``njit`` for the package's compiled kernels, with numba's start-up BLAS probe deferred.

numba's CPU target, when it first loads or compiles a kernel, imports
``numba.np.arraymath``, whose module body checks that a BLAS is available by importing
``scipy.linalg.cython_blas``: about 0.17 s of every ``fogdc`` start and node start on this
machine (scipy.linalg and, through its array-API layer, numpy.f2py), although none of the
package's kernels calls BLAS. Importing this module runs that check once with a probe that
only looks for scipy (``importlib.util.find_spec``), then puts numba's own ``ensure_blas``
back: the real import still happens, inside numba, when a kernel that needs BLAS
(``np.dot`` on arrays, ``np.linalg``) is compiled. The only thing the probe changes is the
flag the check sets (whether ``np.dot`` on 1-D arrays compiles to BLAS or to a loop), and
only if scipy is installed but fails to import. If numba's layout differs from the one
expected (another numba version), nothing is changed.
"""

from __future__ import annotations

import importlib.util
import sys

from numba import njit

__all__ = ['loaded_signatures', 'njit']


def _defer_blas_probe() -> bool:
    """Import ``numba.np.arraymath`` with a find_spec probe for scipy in place of numba's
    BLAS import; True if the probe was used."""
    if 'numba.np.arraymath' in sys.modules:
        return False
    try:
        import numba.np.linalg as nplinalg
    except ImportError:  # pragma: no cover - another numba layout
        return False
    real = getattr(nplinalg, 'ensure_blas', None)
    if real is None:  # pragma: no cover - another numba layout
        return False

    def probe() -> None:
        if importlib.util.find_spec('scipy') is None:
            raise ImportError('scipy is required for linear algebra')

    nplinalg.ensure_blas = probe
    try:
        import numba.np.arraymath  # noqa: F401 - its module body runs the check
    finally:
        nplinalg.ensure_blas = real
    return True


_defer_blas_probe()


def loaded_signatures(*modules) -> dict[str, set[str]]:
    """The argument-type signatures numba holds (compiled, or loaded from its cache) for
    each compiled kernel defined in ``modules``, by ``module.name``.

    A kernel called with a new combination of argument types is compiled or loaded on that
    call (20-40 ms here); comparing this before and after a stream of calls shows whether a
    warm-up covered them (``Compensator.warm_up``).
    """
    out: dict[str, set[str]] = {}
    for mod in modules:
        for name, obj in vars(mod).items():
            if hasattr(obj, 'signatures') and hasattr(obj, 'py_func'):
                out[f'{mod.__name__}.{name}'] = {str(s) for s in obj.signatures}
    return out
