"""A stop's closure belongs to the stop (training/stop_closures.py), on made audio and on espeak-ng."""
import numpy as np
import pytest

from visemenet_core import align
from visemenet_core.audio import resample
from visemenet_core.training import stop_closures as S
from visemenet_core.training.tts import espeak

# espeak's stops against pocketsphinx's alignment of the same renderings, measured 2026-12-23
# (en-us, 6 sentences, 55 stops): the library's events start them a median 45 ms late (festival
# and flite: -9 to +8 ms). On these 3 sentences |onset error| has median 39 ms as the library
# gives them, 20 ms moved onto their closures. Floor:
ESPEAK_STOP_MEDIAN_S = 0.03
SENTENCES = ("Put the paper back in the top drawer.", "Bob kept a pet dog and a tabby cat.",
             "We ought to be able to keep the deadline.")


def _vowel_gap_vowel(gap_s: float, at_s: float = 0.4, total_s: float = 1.0) -> np.ndarray:
    """16 kHz: a harmonic vowel-like sound with a silent gap [at_s, at_s + gap_s) (a closure),
    then a 10 ms noise burst (the release)."""
    rng = np.random.default_rng(0)
    t = np.arange(int(total_s * 16000)) / 16000
    x = sum(np.sin(2 * np.pi * 120 * h * t) / h for h in range(1, 20)).astype(np.float32) * 0.1
    a, e = int(at_s * 16000), int((at_s + gap_s) * 16000)
    x[a:e] = 0.0
    x[e:e + 160] = rng.standard_normal(160).astype(np.float32) * 0.2
    return x


def test_stop_takes_the_closure_silence_before_it():
    # the closure 0.40-0.47 was given to "a" and the p starts 10 ms before its end
    x = _vowel_gap_vowel(0.07)
    labels = ["sil", "a", "p", "a", "sil"]
    b = np.array([0.0, 0.05, 0.46, 0.49, 0.95, 1.0])
    c0 = S.frame_energy(x)
    nb = S.snap(labels, b, c0)
    assert nb[2] == pytest.approx(0.40, abs=0.015)                     # starts with its closure ...
    assert nb[3] == pytest.approx(0.47 + S.BURST_S, abs=0.015)         # ... ends after the release
    assert np.all(np.diff(nb) >= S.MIN_PHONE_S - 1e-9)
    # no dip near it (a stop the speaker lenited): its span stays
    nb2 = S.snap(labels, b, S.frame_energy(_vowel_gap_vowel(0.0)))
    assert np.array_equal(nb2, b)
    # a dip 0.2 s before the stop's span is not its closure
    far = np.array([0.0, 0.05, 0.67, 0.70, 0.95, 1.0])
    nb3 = S.snap(labels, far, c0)
    assert np.array_equal(nb3, far)
    # the end of a long quiet stretch (an unmarked pause) is a slope, not a closure's dip
    nb4 = S.snap(labels, b, S.frame_energy(_vowel_gap_vowel(0.37, at_s=0.10)))
    assert np.array_equal(nb4, b)
    # nor is a vowel's dip, and a stop beside a pause stays (its closure is the pause's)
    assert np.array_equal(S.snap(["sil", "a", "o", "a", "sil"], b, c0), b)
    assert np.array_equal(S.snap(["sil", "a", "sil", "p", "a"], b, c0), b)


def test_stop_labels():
    assert all(S.is_stop(s) for s in ("p", "b", "tʲ", "kː", "pʰ", "tʃ", "dʒ", "ɟ"))
    assert not any(S.is_stop(s) for s in ("ɾ", "ʔ", "ts", "m", "a", "sil", "aɪ", "_"))


def _stop_onset_errors(phones, gold):
    arp = {"p": "P", "b": "B", "t": "T", "d": "D", "k": "K", "g": "G"}
    ours = [(arp[p.label], p.start) for p in phones if p.label in arp]
    err = []
    for g in gold:
        near = [t for lab, t in ours if lab == g.label and abs(t - g.start) < 0.15]
        if near:
            err.append(min(abs(t - g.start) for t in near))
    return np.array(err)


def test_espeak_stops_start_where_a_forced_aligner_starts_them():
    err = []
    for text in SENTENCES:
        y, sr, phones = espeak.synthesize(text, "en-us")
        x = resample(y, sr, 16000)
        err.append(_stop_onset_errors(phones, align.align(x, text)))
    err = np.concatenate(err)
    assert len(err) >= 20
    assert np.median(err) <= ESPEAK_STOP_MEDIAN_S, np.round(err, 3)
