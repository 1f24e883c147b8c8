"""One BLAS thread while the numpy engine's own worker threads run (engine.Engine.run).

The engine runs its batches side by side in threads. A BLAS that also spreads each GEMM over every
core then oversubscribes them: on a 2-core AVX2 EPYC a 300 s clip took 3.5-3.8 s with two workers
and OpenBLAS at 2 threads, 2.6 s with OpenBLAS at 1 (docs/bench.md, round 9). numpy has no call
for this, so the thread-count setter is looked up in the OpenBLAS that the process has loaded:
numpy's wheels bundle one (symbols suffixed `64_`; numpy 2's is prefixed `scipy_`), Debian's numpy
links the system's. With no OpenBLAS found (reference BLAS, Accelerate, MKL) `one_thread` changes
nothing and says so.
"""
from __future__ import annotations

import ctypes
import glob
import os
import threading
from contextlib import contextmanager
from functools import lru_cache
from typing import Callable, Iterator, List, NamedTuple, Optional

# the names OpenBLAS builds give the setter; the getter is the same name with "get"
_SETTERS = ("openblas_set_num_threads64_", "scipy_openblas_set_num_threads64_",
            "openblas_set_num_threads", "scipy_openblas_set_num_threads")


class Blas(NamedTuple):
    """A loaded OpenBLAS's thread-count calls."""
    path: str                           # the shared library they were found in
    set_threads: Callable[[int], None]  # openblas_set_num_threads
    get_threads: Callable[[], int]      # openblas_get_num_threads


class _Limit:
    """The process-wide count of one_thread() blocks open now (in any thread) and the BLAS
    thread count the first one found, to give back when the last one leaves."""
    lock = threading.Lock()
    users = 0
    saved = 1


def _candidates() -> List[str]:
    """Shared libraries that may be the process's OpenBLAS: those mapped into it (Linux), then
    those numpy's wheels ship beside it (numpy.libs, .dylibs, .libs)."""
    paths: List[str] = []
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                p = line.split()[-1]
                if "openblas" in os.path.basename(p).lower() and p not in paths:
                    paths.append(p)
    except OSError:
        pass
    try:
        import numpy
        here = os.path.dirname(numpy.__file__)
        for d in (os.path.join(os.path.dirname(here), "numpy.libs"), os.path.join(here, ".dylibs"),
                  os.path.join(here, ".libs")):
            paths += [p for p in sorted(glob.glob(os.path.join(d, "*openblas*"))) if p not in paths]
    except ImportError:
        pass
    return paths


@lru_cache(maxsize=1)
def find() -> Optional[Blas]:
    """The process's OpenBLAS thread calls, or None where there is none to find."""
    for path in _candidates():
        try:
            lib = ctypes.CDLL(path)        # already loaded by numpy: the same library, not a copy
        except OSError:
            continue
        for name in _SETTERS:
            setter = getattr(lib, name, None)
            getter = getattr(lib, name.replace("_set_", "_get_"), None)
            if setter is not None and getter is not None:
                setter.argtypes, setter.restype = [ctypes.c_int], None
                getter.argtypes, getter.restype = [], ctypes.c_int
                return Blas(path, setter, getter)
    return None


@contextmanager
def one_thread() -> Iterator[bool]:
    """BLAS at one thread inside the block, given back to its old count when the last of any
    concurrent blocks (other threads' engine runs) leaves. Yields whether a BLAS was limited."""
    blas = find()
    if blas is None:
        yield False
        return
    with _Limit.lock:
        if _Limit.users == 0:
            _Limit.saved = blas.get_threads()
            blas.set_threads(1)
        _Limit.users += 1
    try:
        yield True
    finally:
        with _Limit.lock:
            _Limit.users -= 1
            if _Limit.users == 0:
                blas.set_threads(_Limit.saved)
