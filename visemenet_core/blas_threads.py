"""One BLAS thread while the numpy engine's own worker threads run (engine.Engine.run).

The engine runs its batches side by side in threads. A BLAS that also spreads each GEMM over every
core then oversubscribes them: on a 2-core AVX2 EPYC a 300 s clip took 3.5-3.8 s with two workers
and OpenBLAS at 2 threads, 2.6 s with OpenBLAS at 1 (docs/bench.md, round 9). numpy has no call
for this, so the thread-count setter is looked up in each OpenBLAS that the process has loaded:
numpy's wheels bundle one (symbols suffixed `64_`; numpy 2's is prefixed `scipy_`), scipy's wheels
another, Debian's numpy links the system's. With none found (reference BLAS, Accelerate, MKL, an
OpenMP build) `one_thread` changes nothing and says so.
"""
from __future__ import annotations

import ctypes
import glob
import os
import threading
from contextlib import contextmanager
from functools import lru_cache
from typing import Callable, Iterator, List, NamedTuple, Optional, Tuple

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
    saved: Tuple[int, ...] = ()     # per find() library


def _candidates() -> List[str]:
    """Shared libraries that may be an OpenBLAS the process uses: those numpy's wheels ship beside
    it (numpy.libs, .dylibs, .libs), then any mapped into the process with "blas" in its path
    (Linux: Debian's numpy links /usr/lib/.../openblas-pthread/libblas.so.3; scipy's wheels bring
    an OpenBLAS of their own)."""
    paths: List[str] = []
    try:
        import numpy
        here = os.path.dirname(numpy.__file__)
        for d in (os.path.join(os.path.dirname(here), "numpy.libs"), os.path.join(here, ".dylibs"),
                  os.path.join(here, ".libs")):
            paths += sorted(glob.glob(os.path.join(d, "*openblas*")))
    except ImportError:
        pass
    try:
        with open("/proc/self/maps") as f:
            for line in f:
                fields = line.split(maxsplit=5)       # the path (6th field) may hold spaces
                p = fields[5].strip() if len(fields) == 6 else ""
                if "blas" in p.lower() and p.startswith("/") and p not in paths:
                    paths.append(p)
    except OSError:
        pass
    # an OpenBLAS by name before a library that only links one (scipy's _fblas), for find()'s path
    return sorted(paths, key=lambda p: "openblas" not in os.path.basename(p).lower())


def _threads_calls(lib) -> Optional[Tuple[Callable[[int], None], Callable[[], int]]]:
    """lib's (set, get) thread-count calls, or None: not an OpenBLAS, or one built on OpenMP
    (openblas_get_parallel() == 2), whose count is per calling thread and so not ours to set."""
    for name in _SETTERS:
        setter = getattr(lib, name, None)
        getter = getattr(lib, name.replace("_set_", "_get_"), None)
        if setter is None or getter is None:
            continue
        parallel = getattr(lib, name.replace("set_num_threads", "get_parallel"), None)
        if parallel is not None:
            parallel.argtypes, parallel.restype = [], ctypes.c_int
            if parallel() != 1:                   # 0: single-threaded build, 2: OpenMP
                return None
        setter.argtypes, setter.restype = [ctypes.c_int], None
        getter.argtypes, getter.restype = [], ctypes.c_int
        return setter, getter
    return None


@lru_cache(maxsize=1)
def find() -> Tuple[Blas, ...]:
    """Every pthreads OpenBLAS the process has loaded, numpy's first (looked up once; empty where
    there is none: reference BLAS, Accelerate, MKL)."""
    found: List[Blas] = []
    seen = set()
    for path in _candidates():
        try:
            lib = ctypes.CDLL(path)        # already loaded by numpy: the same library, not a copy
        except OSError:
            continue
        calls = _threads_calls(lib)
        # a library that links an OpenBLAS (scipy's cython_blas) resolves to that one's calls
        where = calls and ctypes.cast(calls[0], ctypes.c_void_p).value
        if calls is not None and where not in seen:
            seen.add(where)
            found.append(Blas(path, *calls))
    return tuple(found)


@contextmanager
def one_thread() -> Iterator[bool]:
    """Every OpenBLAS of find() at one thread inside the block, each given back its old count when
    the last of any concurrent blocks (other threads' engine runs) leaves. Yields whether any
    BLAS was limited."""
    libs = find()
    if not libs:
        yield False
        return
    with _Limit.lock:
        if _Limit.users == 0:
            _Limit.saved = tuple(b.get_threads() for b in libs)
            for b in libs:
                b.set_threads(1)
        _Limit.users += 1
    try:
        yield True
    finally:
        with _Limit.lock:
            _Limit.users -= 1
            if _Limit.users == 0:
                for b, n in zip(libs, _Limit.saved):
                    b.set_threads(n)
