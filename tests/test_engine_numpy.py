"""The numpy engine (what Blender runs) on the small committed test model
(tests/fixtures/tiny_model.*, made by tests/fixtures/make_test_model.py): no torch needed.
Chunked vs one sequence, the chunk plan typed in, streaming vs offline with the 12-frame lag,
model-file checks, progress and cancel. The audio is the bundled examples/hello.wav."""
import json
import os
import shutil

import threading

import numpy as np
import pytest

from visemenet_core import audio, engine, features as F, model_io
from visemenet_core.engine import Span

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TINY = os.path.join(ROOT, "tests", "fixtures", "tiny_model.json")
HELLO = os.path.join(ROOT, "examples", "hello.wav")
FIELDS = ("groups", "landmarks", "activations", "values", "jali")


@pytest.fixture(scope="module")
def eng():
    return engine.Engine(model_io.load(TINY))


@pytest.fixture(scope="module")
def hello():
    x = audio.load(HELLO).samples
    return x, F.compute(x)


def maxdiff(a, b):
    return max(float(np.abs(getattr(a, k) - getattr(b, k)).max()) for k in FIELDS)


def test_tiny_model_is_small_and_valid():
    m = model_io.load(TINY)
    assert m.config["hidden"] == 12
    assert os.path.getsize(os.path.splitext(TINY)[0] + ".npz") < 300_000


def test_plan_typed_in():
    assert engine.plan(1000, 400, 100, 64) == [[Span(0, 0, 400), Span(300, 400, 800), Span(700, 800, 1000)]]
    # 5 chunks in batches of at most 2: balanced 2 + 2 + 1; the last chunk is short
    p = engine.plan(450, 100, 30, 2)
    assert [[(s.a, s.start, s.b) for s in g] for g in p] == [
        [(0, 0, 100), (70, 100, 200)], [(170, 200, 300), (270, 300, 400)], [(370, 400, 450)]]
    assert engine.plan(0) == []
    # workers: the number of batches is a multiple of min_batches where the chunks allow
    assert [len(g) for g in engine.plan(450, 100, 30, 2, min_batches=2)] == [2, 1, 1, 1]
    assert [len(g) for g in engine.plan(30000, 400, 100, 40, min_batches=2)] == [38, 37]
    assert [len(g) for g in engine.plan(250, 100, 30, 64, min_batches=4)] == [1, 1, 1]


def test_chunked_equals_one_sequence(eng, hello):
    """Every frame of a chunked run (short last chunk, several batches) equals the one-sequence
    run; the warm-up matters: without it the chunk starts differ."""
    _, f = hello
    f = np.concatenate([f, f[::-1], f])             # 1761 frames: 18 chunks of 100, last one 61
    full = eng.run_sequence(f)
    assert all(getattr(full, k).shape[0] == len(f) for k in FIELDS)
    chunked = eng.run(f, chunk=100, warmup=100, batch=4)
    assert maxdiff(chunked, full) <= 1e-5
    default = eng.run(f)                            # CHUNK 400, WARMUP 100, one batch
    assert maxdiff(default, full) <= 1e-5
    cold = eng.run(f, chunk=100, warmup=0, batch=4)
    assert maxdiff(cold, full) > 1e-2                # the test model's state carries over


@pytest.mark.parametrize("block", [24, 37, 128])
def test_window_projection_equals_the_windows_product(block):
    """The DFT-block correlation gives what the 1560-wide windows times the weights give, on the
    packaged model's trained weights and real speech, at the clip's edges (replicated), inside it,
    for one frame and across block boundaries; a block of exactly the window's 24 frames works."""
    m = model_io.load(model_io.default_path())
    e = engine.Engine(m)
    x = m.normalise(F.compute(audio.load(HELLO).samples))      # 587 frames
    bias = e.shared.layers[0][2][0]
    wp = engine._WindowProjection(e.shared.wih0_cat, bias, e.before, e.after, block=block)
    w64 = e.shared.wih0_cat.astype(np.float64)
    for a, b in ((0, len(x)), (0, 1), (5, 6), (len(x) - 1, len(x)), (3, 300), (250, len(x))):
        want = F.context_window_range(x, a, b, e.before, e.after).astype(np.float64) @ w64
        want += bias
        got = wp(x, a, b)
        assert got.shape == want.shape and got.dtype == np.float32
        assert np.abs(got - want).max() <= 2e-6 * np.abs(want).max(), (a, b)
    with pytest.raises(ValueError, match="shorter than the 24-frame window"):
        engine._WindowProjection(e.shared.wih0_cat, bias, e.before, e.after, block=23)


def test_outputs_subset(eng, hello):
    _, f = hello
    sub = eng.run(f, outputs=("activations", "values"))
    assert sub.groups is None and sub.landmarks is None and sub.jali is None
    full = eng.run(f)
    assert np.array_equal(sub.values, full.values) and np.array_equal(sub.activations, full.activations)
    assert np.all((full.activations > 0) & (full.activations < 1))


def test_streaming_equals_offline_with_12_frame_lag(eng, hello):
    x, feats = hello
    offline = eng.run_sequence(feats)
    st = eng.streamer()
    rows = []
    for i in range(0, len(x) - 160, 160):           # 10 ms pushes
        rows += st.push(x[i:i + 160])
        n = i + 160
        available = 0 if n < 400 else 1 + (n - 400) // 160
        # frame t comes out as soon as frame t+11's features exist: the paper's 120 ms lag
        assert len(rows) == max(0, available - 11)
    rows += st.push(x[i + 160:])
    rows += st.flush()
    assert len(rows) == len(feats)
    for k in FIELDS:
        got = np.stack([getattr(r, k) for r in rows])
        assert np.abs(got - getattr(offline, k)).max() <= 1e-4, k


def test_streaming_in_odd_blocks(eng, hello):
    """Blocks of 1, 37 and 1000 samples: pre-emphasis and framing carry across pushes."""
    x, feats = hello
    offline = eng.run_sequence(feats)
    st = eng.streamer()
    rows, i, sizes = [], 0, [1, 37, 1000]
    while i < len(x):
        n = sizes[len(rows) % 3]
        rows += st.push(x[i:i + n])
        i += n
    rows += st.flush()
    assert len(rows) == len(feats)
    got = np.stack([r.values for r in rows])
    assert np.abs(got - offline.values).max() <= 1e-4


def test_corrupt_or_wrong_model_is_refused(tmp_path):
    d = tmp_path / "copy"
    d.mkdir()
    js, npz = d / "m.json", d / "tiny_model.npz"
    shutil.copy(TINY, js)
    shutil.copy(os.path.splitext(TINY)[0] + ".npz", npz)
    model_io.load(str(js))
    data = bytearray(npz.read_bytes())
    data[len(data) // 2] ^= 0xFF
    npz.write_bytes(bytes(data))
    with pytest.raises(model_io.ModelError, match="checksum mismatch"):
        model_io.load(str(js))
    doc = json.loads(js.read_text())
    doc["schema"] = "visemenet.model/99"
    js.write_text(json.dumps(doc))
    with pytest.raises(model_io.ModelError, match="schema"):
        model_io.load(str(js))
    js.write_text("{")
    with pytest.raises(model_io.ModelError, match="corrupt"):
        model_io.load(str(js))
    with pytest.raises(model_io.ModelError, match="no trained model"):
        model_io.load(str(tmp_path / "missing.json"))


def test_progress_is_steady_and_cancel_is_prompt_both_on_the_calling_thread(eng, hello):
    """The batches run in worker threads; progress and cancel are the caller's (the add-on's
    background mode calls bpy in them), at each batch done or every POLL_S. 18 chunks in
    batches of one on two workers: a poll per batch, whatever the machine's speed."""
    _, feats = hello
    long = np.concatenate([feats] * 12)
    assert len(engine.plan(len(long), batch=1)) == 18
    caller = threading.get_ident()
    seen, threads = [], set()

    def progress(f):
        seen.append(f)
        threads.add(threading.get_ident())
    full = eng.run(long, progress=progress, batch=2, workers=2)
    assert seen[-1] == 1.0 and all(a <= b for a, b in zip(seen, seen[1:]))
    assert len(set(seen)) >= 6                           # it moves while the run lasts
    assert threads == {caller}
    calls, seen = [], []

    def cancel():
        calls.append(threading.get_ident())
        return True
    with pytest.raises(InterruptedError):
        eng.run(long, cancel=cancel, progress=seen.append, batch=2, workers=2)
    assert calls == [caller]                             # stopped at the first check
    assert len(seen) == 1 and seen[0] < 0.5              # after the first batch or two, of 18
    # threads or not, the same numbers (to float rounding: the batches' row counts differ)
    one = eng.run(long, batch=2, workers=1)
    for k in ("activations", "values", "jali", "groups"):
        assert np.abs(getattr(one, k) - getattr(full, k)).max() < 1e-5, k
