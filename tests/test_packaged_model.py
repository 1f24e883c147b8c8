"""Behaviour of the packaged model (visemenet_core/models/visemenet_default.*) on the bundled
example examples/hello.wav (flite slt; transcript examples/hello.txt), against a pocketsphinx
forced alignment of its transcript: the lips close on its M/B/P, the mouth rests in its
silences, the numpy engine equals the torch backend in fp32.

The packaged model is retrained from time to time: the limits below are named, with what the
model measured when they were set (main6, when these tests were written for issue 17) and a margin, so a retrained
model that still lip-syncs passes and one that stops closing or resting fails.
"""
import os

import numpy as np
import pytest

from visemenet_core import align, audio, engine, features as F, model_io, mouth_measures as mm, pipeline
from visemenet_core.schema import N_VISEMES, VISEMES

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
WAV = os.path.join(ROOT, "examples", "hello.wav")
TEXT = open(os.path.join(ROOT, "examples", "hello.txt")).read().strip()

# main6 measured: 5 of the 6 aligned M/B/P closed (MBP >= mm.CLOSED within +-30 ms; the P of
# "lip" is missed), 1 of 5 closure runs without a bilabial, shape agreement 0.93. p4b with issue
# 13's joint closure gate (postprocess step 4): 6 of 6 closed, 3 of 9 runs false (the V of "of",
# the K of "recording", the lips closing into the pause after "Hello!"), shape 0.93. g6h (issue
# 13 round 6: the group stage weighted to hear M/B/P, lip closure on real voices 0.924 -> 0.970
# for false closures 0.48 -> 0.61, docs/model.md): 6 of 6, 5 of 11 runs false (those three, the T
# of "I turn", the K-W of "sync. Watch"), shape 0.93
MIN_CLOSURES = 4            # of the 6 bilabials
MAX_FALSE_CLOSURES = 5      # closure runs meeting no M/B/P
MIN_SHAPE = 0.80            # measure_curves shape agreement
# silences (the clip has no pause >= mm.PAUSE_MIN_S, so they are measured here): main6 measured
# max viseme 0.03 in the leading silence (0-0.15 s), 0.11 in the clip's last 80 ms (0.20 at 90 ms), and a
# minimum of 0.08 inside the 0.66-0.89 s pause after "Hello!"
REST = mm.REST_MAX          # 0.2: every viseme below this is rest
END_S = 0.08
# numpy vs torch fp32 on the clip: main6 measured 1.9e-5 at most (group logits)
ENGINE_TOL = 1e-4


@pytest.fixture(scope="module")
def clip():
    assert model_io.available(), "the packaged model is missing (visemenet_core/models/)"
    a = audio.load(WAV)
    phones = align.align(a.samples, TEXT)
    anim = pipeline.animate(WAV, keys=False)
    return a, phones, anim


def test_alignment_has_the_bilabials_and_silences(clip):
    _, phones, _ = clip
    labels = [p.label for p in phones]
    assert sum(lb in ("M", "B", "P") for lb in labels) == 6       # My, name, lip, my, mouth, move
    assert labels[0] == "SIL" and labels[-1] == "SIL"


def test_lips_close_on_m_b_p(clip):
    _, phones, anim = clip
    c = mm.measure_curves(phones, anim.dense)
    assert c.closure_n == 6
    assert c.closure_hit >= MIN_CLOSURES, c.scores()
    assert c.false_closure <= MAX_FALSE_CLOSURES, c.scores()
    assert c.shape_ok / c.shape_n >= MIN_SHAPE, c.scores()


def test_rest_in_silences(clip):
    a, phones, anim = clip
    v = np.asarray(anim.dense)[:, :N_VISEMES].max(axis=1)
    lead = phones[0]
    # the leading silence up to the kit's pause edge (the mouth may anticipate the first phone
    # in the last PAUSE_EDGE_S; the targets start it 80 ms ahead)
    settled = int((lead.end - mm.PAUSE_EDGE_S) * 100)
    assert settled > 0 and np.all(v[:settled] < REST), v[:int(lead.end * 100)]
    assert np.all(v[-int(END_S * 100):] < REST), v[-int(END_S * 100):]
    # the pause after "Hello!": the mouth reaches rest inside it
    pause = next(p for p in phones[1:-1] if p.label == "SIL" and p.end - p.start >= 0.2)
    inside = v[int(np.ceil(pause.start * 100)):int(pause.end * 100)]
    assert inside.min() < REST, inside
    # and while speaking it is not at rest
    speech = [p for p in phones if p.label != "SIL"]
    mid = v[int(speech[0].start * 100):int(speech[-1].end * 100)]
    assert np.mean(mid >= REST) > 0.7
    assert anim.dense[:, VISEMES.index("MBP")].max() >= mm.CLOSED


def test_numpy_equals_torch_fp32_on_the_example(clip):
    from visemenet_core.torch_engine import TorchEngine
    a, _, _ = clip
    m = model_io.load()
    f = F.compute(a.samples)
    n = engine.Engine(m).run(f)
    t = TorchEngine(m, bf16=False).run(f)
    for k in ("groups", "landmarks", "activations", "values", "jali"):
        assert np.abs(getattr(n, k) - getattr(t, k)).max() <= ENGINE_TOL, k
