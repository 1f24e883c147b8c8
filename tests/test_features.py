"""The 65 features match python_speech_features; frame timing and the 24-frame window."""
import numpy as np
import pytest
import python_speech_features as psf     # a test dependency (pip install -e ".[test]"): never skipped

from visemenet_core import features as F


def _psf(x):
    """The reference on the same signal the core analyses: the samples plus its fixed dither."""
    x = F.dither(x).astype(np.float64)
    return np.hstack([psf.mfcc(x, 16000), psf.logfbank(x, 16000), psf.ssc(x, 16000)])


def _reldiff(a, b):
    return np.max(np.abs(a - b) / np.maximum(np.abs(b), 1.0))


def test_parity_with_python_speech_features_on_speech(flite_sentence):
    x = flite_sentence.samples
    f = F.compute(x)
    ref = _psf(x)
    assert f.shape == ref.shape == (F.n_frames(len(x)), 65) and f.dtype == np.float32
    assert _reldiff(f, ref) <= 1e-4


def test_parity_on_noise_with_digital_silence():
    rng = np.random.default_rng(1)
    x = (0.1 * rng.standard_normal(16000 * 3)).astype(np.float32)
    x[4000:9000] = 0.0           # TTS pauses are digital zero: the eps paths of the reference
    assert _reldiff(F.compute(x), _psf(x)) <= 1e-4


def test_digital_silence_stays_in_the_trained_range():
    """Exact zeros (a muted channel, padding) carry the -86 dBFS dither: log energy about -14, near
    the quietest training frames (-12.5), not log(eps) = -36; the same positions always get the
    same dither, so a stream and the offline run agree."""
    f = F.compute(np.zeros(16000, np.float32))
    assert -16 < np.median(f[:, 0]) < -12
    x = np.random.default_rng(2).standard_normal(1000).astype(np.float32)
    assert np.array_equal(F.dither(x[300:], 300), F.dither(x)[300:])


# worked by hand: 25 ms windows (400 samples) every 10 ms (160), the last window zero-padded
# (python_speech_features' framing): 1 frame up to 400 samples, then one more per started 160
@pytest.mark.parametrize("n,frames", [(400, 1), (401, 2), (560, 2), (561, 3), (720, 3), (721, 4),
                                      (16000, 99), (16080, 99), (16081, 100)])
def test_frame_count(n, frames):
    assert F.n_frames(n) == frames
    assert F.compute(np.zeros(n, np.float32)).shape[0] == frames


def test_frame_t_covers_samples_160t_to_160t_plus_400():
    """A click at sample k raises the energy (c0) exactly of the frames whose span contains k
    (pre-emphasis spreads it to k+1 too)."""
    k = 5000
    x = np.zeros(16000, np.float32)
    x[k] = 1.0
    c0 = F.compute(x)[:, 0]
    hit = np.flatnonzero(c0 > -8.0)          # the dither alone: about -14
    expect = [t for t in range(F.n_frames(16000))
              if F.frame_span(t)[0] <= k + 1 and k < F.frame_span(t)[1]]
    assert list(hit) == expect
    assert F.frame_span(hit[0]) == (160 * hit[0], 160 * hit[0] + 400)


def test_context_window_order_and_edges():
    T = 30
    feat = np.arange(T, dtype=np.float32)[:, None] * np.ones((1, 65), np.float32)
    w = F.context_window(feat)
    assert w.shape == (T, 1560)
    blocks = w.reshape(T, 24, 65)[:, :, 0]
    assert list(blocks[15]) == list(range(3, 27))            # t-12 .. t+11
    assert list(blocks[0][:13]) == [0] * 13                   # start edge replicated
    assert list(blocks[T - 1][12:]) == [T - 1] * 12           # end edge replicated


def test_rejects_wrong_rate():
    with pytest.raises(ValueError, match="16000 Hz"):
        F.compute(np.zeros(1000, np.float32), rate=44100)


def test_compute_can_be_cancelled_between_blocks():
    """A cancel callback is asked between blocks (an hour of features takes seconds): True stops
    the computation with InterruptedError; False changes nothing."""
    x = np.random.default_rng(3).standard_normal(16000 * 20).astype(np.float32) * 0.1
    calls = []

    def stop_after_two():
        calls.append(1)
        return len(calls) > 2
    with pytest.raises(InterruptedError):
        F.compute(x, cancel=stop_after_two)
    assert len(calls) == 3
    assert np.array_equal(F.compute(x, cancel=lambda: False), F.compute(x))
