"""One BLAS thread while the diagnosis runs.

The diagnosis solves thousands of small least-squares problems (20 000 blocks by a few
columns). OpenBLAS splits each over its threads; on a machine whose cores are busy the
threads wait for one another, and the same diagnosis took twice the CPU time of a
single-threaded run (7.9 s against 4.0 s for a 1 h, 100 Hz, 3-axis pair at a load average
of 4 on 2 cores). :func:`single_blas_thread` sets every loaded OpenBLAS to one thread and
restores the previous count afterwards; without OpenBLAS (or off Linux) it does nothing.
"""

from __future__ import annotations

import ctypes
import threading
from contextlib import contextmanager

_NAMES = (('scipy_openblas_get_num_threads64_', 'scipy_openblas_set_num_threads64_'),
          ('scipy_openblas_get_num_threads', 'scipy_openblas_set_num_threads'),
          ('openblas_get_num_threads64_', 'openblas_set_num_threads64_'),
          ('openblas_get_num_threads', 'openblas_set_num_threads'))
_LOCK = threading.Lock()


def _openblas_controls() -> list[tuple]:
    try:
        with open('/proc/self/maps') as f:
            paths = sorted({line.split()[-1] for line in f
                            if 'openblas' in line.lower() and line.split()[-1].startswith('/')})
    except OSError:
        return []
    out = []
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for get, put in _NAMES:
            if hasattr(lib, get) and hasattr(lib, put):
                g, s = getattr(lib, get), getattr(lib, put)
                g.restype = ctypes.c_int
                s.argtypes = [ctypes.c_int]
                out.append((g, s))
                break
    return out


_STATE = {'depth': 0, 'saved': []}


@contextmanager
def single_blas_thread():
    """Run the block with one OpenBLAS thread; the previous counts are restored when the
    outermost of nested (or concurrent, in threads) blocks ends."""
    with _LOCK:
        if _STATE['depth'] == 0:
            saved = []
            for get, put in _openblas_controls():
                try:
                    saved.append((put, int(get())))
                    put(1)
                except (OSError, ValueError):
                    continue
            _STATE['saved'] = saved
        _STATE['depth'] += 1
    try:
        yield
    finally:
        with _LOCK:
            _STATE['depth'] -= 1
            if _STATE['depth'] == 0:
                for put, n in _STATE['saved']:
                    put(n)
                _STATE['saved'] = []
