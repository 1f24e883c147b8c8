"""blas_threads: every OpenBLAS held at one thread and its count given back, also when runs in two
threads overlap; numpy's own found first, scipy's beside it; the engine's run holds them."""
import os
import threading

import numpy as np
import pytest
import scipy.fft  # noqa: F401  (loads scipy's OpenBLAS, mapped before numpy's: find() must not care)

from visemenet_core import audio, blas_threads, engine, features as F, model_io


def _numpy_blas() -> str:
    cfg = getattr(np.__config__, "CONFIG", None)
    return cfg["Build Dependencies"]["blas"]["name"] if cfg else ""


@pytest.fixture
def libs():
    found = blas_threads.find()
    if "openblas" in _numpy_blas():
        assert found, "numpy links OpenBLAS but its thread calls were not found"
        numpy_dir = os.path.dirname(os.path.dirname(np.__file__))
        if os.path.isdir(os.path.join(numpy_dir, "numpy.libs")):   # a wheel: its own copy, first
            assert found[0].path.startswith(os.path.join(numpy_dir, "numpy.libs")), found[0].path
    if not found:
        pytest.skip(f"numpy's BLAS ({_numpy_blas() or 'unknown'}) has no thread count to set")
    before = [b.get_threads() for b in found]
    for b in found:
        b.set_threads(2)
    yield found
    for b, n in zip(found, before):
        b.set_threads(n)


def test_one_thread_inside_and_the_old_count_after(libs):
    with blas_threads.one_thread() as limited:
        assert limited and [b.get_threads() for b in libs] == [1] * len(libs)
    assert [b.get_threads() for b in libs] == [2] * len(libs)


def test_overlapping_blocks_give_the_count_back_when_the_last_one_leaves(libs):
    entered, leave_a = threading.Event(), threading.Event()
    seen = {}

    def a():
        with blas_threads.one_thread():
            entered.set()
            leave_a.wait(10)
        seen["after a"] = libs[0].get_threads()

    t = threading.Thread(target=a)
    t.start()
    entered.wait(10)
    with blas_threads.one_thread():
        leave_a.set()
        t.join(10)
        seen["b inside, a gone"] = libs[0].get_threads()
    assert seen == {"after a": 1, "b inside, a gone": 1}    # a left first: b still needs one thread
    assert libs[0].get_threads() == 2


def test_the_engine_holds_blas_at_one_thread_while_its_workers_run(libs):
    hello = os.path.join(os.path.dirname(__file__), "..", "examples", "hello.wav")
    feats = np.concatenate([F.compute(audio.load(hello).samples)] * 6)
    eng = engine.Engine(model_io.load())
    for workers in (2, 1):      # one worker too: one rule
        during = []
        eng.run(feats, batch=2, workers=workers, progress=lambda f: during.append(libs[0].get_threads()))
        assert during and set(during[:-1]) == {1}, workers
        assert libs[0].get_threads() == 2
