"""The BLAS thread pool of numpy and scipy, limited while the daemon runs.

numpy and scipy each ship an OpenBLAS whose thread pool has one thread per core. A
product large enough (a few hundred thousand multiply-adds: the appearance model's exact
re-solve ``X^T X``, ``(X^T X + lambda I)^-1`` on 69 x 69, the prior fits' Jacobians) is
split over the pool, and its threads then busy-wait for the next one. On the robot's 2
cores both are the detector's (OpenVINO runs one inference thread per core): the BLAS
threads and the inference threads take the cores from each other. Measured on this
project's 2-core machine (load 16): the appearance model's re-solve took 54-72 ms wall
(9-13 ms CPU) with the pool, 0.2-1 ms with one thread. The daemon's products are small
(at most ~100 x 100), so one thread is the faster choice for all of them, and the frame
path keeps the cores.

:func:`set_blas_threads` sets every loaded OpenBLAS (found in ``/proc/self/maps``, set
through its ``openblas_set_num_threads``) and returns the previous counts, for
:func:`restore_blas_threads`. Best effort: another BLAS, another system, nothing loaded
yet - nothing happens. Results: OpenBLAS splits a product over its threads by blocks of
the output, each block summed in the same order, so one thread or two give the same
numbers here (the sim main job and the trackers' accuracy figures are unchanged).
"""

from __future__ import annotations

import ctypes
import re

# the symbol suffixes of OpenBLAS builds: plain, scipy-openblas (32-bit ints), scipy-openblas64
_PREFIXES = ("openblas", "scipy_openblas")
_SUFFIXES = ("", "64_")


def _loaded_openblas() -> list[str]:
    try:
        with open("/proc/self/maps") as f:
            maps = f.read()
    except OSError:
        return []
    return sorted(set(re.findall(r"(/\S*openblas\S*\.so[.\d]*)\s*$", maps, flags=re.M)))


def _functions(path: str) -> tuple | None:
    try:
        lib = ctypes.CDLL(path)
    except OSError:
        return None
    for p in _PREFIXES:
        for s in _SUFFIXES:
            get, put = getattr(lib, f"{p}_get_num_threads{s}", None), getattr(lib, f"{p}_set_num_threads{s}", None)
            if get is not None and put is not None:
                get.restype, put.restype, put.argtypes = ctypes.c_int, None, [ctypes.c_int]
                return get, put
    return None


def blas_threads() -> dict[str, int]:
    """Thread count of each loaded OpenBLAS."""
    out = {}
    for path in _loaded_openblas():
        fn = _functions(path)
        if fn is not None:
            out[path] = int(fn[0]())
    return out


def set_blas_threads(n: int) -> dict[str, int]:
    """Set every loaded OpenBLAS to ``n`` threads; returns the previous counts (for :func:`restore_blas_threads`)."""
    before = {}
    for path in _loaded_openblas():
        fn = _functions(path)
        if fn is None:
            continue
        before[path] = int(fn[0]())
        fn[1](int(n))
    return before


def restore_blas_threads(before: dict[str, int]) -> None:
    for path, n in before.items():
        fn = _functions(path)
        if fn is not None:
            fn[1](int(n))
