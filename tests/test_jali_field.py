"""JA/LI from audio: louder delivery opens the jaw more; a quiet, mumbled rendering gives less of both."""
import numpy as np
from scipy.signal import butter, sosfiltfilt

from visemenet_core.procedural import animator
from visemenet_core.schema import CHANNEL_INDEX as C


def _field(r, x):
    a = animator.animate(r.phones, x)
    speech = a.phoneme_groups != 20
    return a.dense[speech, C["JA"]].mean(), a.dense[speech, C["LI"]].mean()


def test_louder_gives_higher_ja(flite_sentence):
    r = flite_sentence
    x = r.samples / np.abs(r.samples).max() * 0.25
    ja, li = _field(r, x)
    ja_loud, _ = _field(r, x * 3.5)                     # +11 dB, still below full scale
    assert ja_loud > ja + 0.1


def test_quiet_mumbled_gives_lower_ja_and_li(flite_sentence):
    r = flite_sentence
    x = r.samples / np.abs(r.samples).max() * 0.5
    sos = butter(4, 1200, "low", fs=16000, output="sos")
    mumbled = (0.15 * sosfiltfilt(sos, x)).astype(np.float32)    # -16 dB and no high band
    ja, li = _field(r, x)
    ja_m, li_m = _field(r, mumbled)
    assert ja_m < ja - 0.1 and li_m < li - 0.1
    assert 0.0 <= min(ja_m, li_m) and max(ja, li) <= 1.0


def test_field_is_smooth_and_rests_in_silence(flite_sentence):
    r = flite_sentence
    a = animator.animate(r.phones, r.samples)
    jl = a.dense[:, [C["JA"], C["LI"]]]
    assert np.abs(np.diff(jl, axis=0)).max() < 0.12          # no jumps per 10 ms frame
    assert np.all(jl[:3] < 0.05) and np.all(jl[-3:] < 0.05)   # at rest before and after speech
