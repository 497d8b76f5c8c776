"""Run small dense linear algebra single-threaded.

The solver's matrices are tall and thin (thousands of rows, 13 columns). Multi-threaded OpenBLAS
makes their SVD 20-60x slower on a 2-core machine (threads spin against each other and against
other processes), and the bootstrap's workers would oversubscribe the cores. numpy and scipy each
ship their own OpenBLAS; :func:`single_threaded` limits both for the duration of a block and
restores the previous counts. It uses ``threadpoolctl`` when installed, else the OpenBLAS entry
points directly; when neither is available it does nothing (results are the same, only slower).
"""

from __future__ import annotations

import contextlib
import ctypes

_SETTERS = ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
            "openblas_set_num_threads64_", "openblas_set_num_threads")
_GETTERS = ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
            "openblas_get_num_threads64_", "openblas_get_num_threads")
_libs: dict = {}
_scanned_with_scipy = False


def _openblas_libs() -> list:
    """(get, set) function pairs of every OpenBLAS loaded in this process (rescanned until
    scipy's copy, which it loads lazily, has been seen)."""
    global _scanned_with_scipy
    if _scanned_with_scipy:
        return [v for v in _libs.values() if v is not None]
    try:
        with open("/proc/self/maps") as fh:
            fields = [line.split() for line in fh]
    except OSError:
        return []
    for path in sorted({f[5] for f in fields if len(f) >= 6 and "openblas" in f[5].lower()}):
        _scanned_with_scipy = _scanned_with_scipy or "scipy" in path
        if path in _libs:
            continue
        _libs[path] = None
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        get = next((getattr(lib, n) for n in _GETTERS if hasattr(lib, n)), None)
        set_ = next((getattr(lib, n) for n in _SETTERS if hasattr(lib, n)), None)
        if get is not None and set_ is not None:
            get.restype = ctypes.c_int
            set_.argtypes = [ctypes.c_int]
            _libs[path] = (get, set_)
    return [v for v in _libs.values() if v is not None]


@contextlib.contextmanager
def single_threaded():
    """Context manager: BLAS/LAPACK calls inside run on one thread."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        threadpool_limits = None
    if threadpool_limits is not None:
        with threadpool_limits(limits=1, user_api="blas"):
            yield
        return
    libs = _openblas_libs()
    before = [get() for get, _ in libs]
    for _, set_ in libs:
        set_(1)
    try:
        yield
    finally:
        for (_, set_), n in zip(libs, before, strict=True):
            set_(n)
