"""blas_threads: BLAS held at one thread and the count given back, also when runs in two threads
overlap; the engine's run holds it while it runs."""
import threading

import numpy as np
import pytest

from visemenet_core import blas_threads, engine, features as F, model_io


def _numpy_blas() -> str:
    cfg = getattr(np.__config__, "CONFIG", None)
    return cfg["Build Dependencies"]["blas"]["name"] if cfg else ""


@pytest.fixture
def blas():
    found = blas_threads.find()
    if "openblas" in _numpy_blas():
        assert found is not None, "numpy links OpenBLAS but its thread calls were not found"
    if found is None:
        pytest.skip(f"numpy's BLAS ({_numpy_blas() or 'unknown'}) has no thread count to set")
    found.set_threads(2)
    yield found
    found.set_threads(2)


def test_one_thread_inside_and_the_old_count_after(blas):
    with blas_threads.one_thread() as limited:
        assert limited and blas.get_threads() == 1
    assert blas.get_threads() == 2


def test_overlapping_blocks_give_the_count_back_when_the_last_one_leaves(blas):
    entered, leave_a = threading.Event(), threading.Event()
    seen = {}

    def a():
        with blas_threads.one_thread():
            entered.set()
            leave_a.wait(10)
        seen["after a"] = blas.get_threads()

    t = threading.Thread(target=a)
    t.start()
    entered.wait(10)
    with blas_threads.one_thread():
        leave_a.set()
        t.join(10)
        seen["b inside, a gone"] = blas.get_threads()
    assert seen == {"after a": 1, "b inside, a gone": 1}    # a left first: b still needs one thread
    assert blas.get_threads() == 2


def test_the_engine_holds_blas_at_one_thread_while_its_workers_run(blas):
    from visemenet_core import audio
    import os
    hello = os.path.join(os.path.dirname(__file__), "..", "examples", "hello.wav")
    a = audio.load(hello)
    feats = np.concatenate([F.compute(a.samples)] * 6)
    eng = engine.Engine(model_io.load())
    for workers in (2, 1):      # one worker too: a threaded BLAS stalls on a busy machine
        during = []
        eng.run(feats, batch=2, workers=workers, progress=lambda f: during.append(blas.get_threads()))
        assert during and set(during[:-1]) == {1}, workers
        assert blas.get_threads() == 2
