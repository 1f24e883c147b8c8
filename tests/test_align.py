"""pocketsphinx forced alignment: against exact TTS timings, on real speech, and its errors."""
import numpy as np
import pytest

from visemenet_core import align, audio
from visemenet_core.training import tts
from visemenet_core.schema import SILENCE_GROUP, phone_to_groups

TEXT = "The quick brown fox jumps over the lazy dog near the zorbulating river."
PROMPT = "/usr/share/asterisk/sounds/en/agent-alreadyon.wav"
PROMPT_TEXT = "That agent is already logged on.  Please enter your agent number followed by the pound key."


@pytest.fixture(scope="module")
def aligner():
    return align.Aligner()


def check_contiguous(phones, total):
    assert phones[0].start == pytest.approx(0.0, abs=1e-6)
    assert phones[-1].end == pytest.approx(total, abs=1e-6)
    for a, b in zip(phones, phones[1:]):
        assert b.start == pytest.approx(a.end, abs=1e-6) and a.end > a.start
    for p in phones:
        assert p.phone_set == "arpabet"
        phone_to_groups(p.label, "arpabet")


def test_boundaries_match_exact_tts_timings(aligner):
    r = tts.synthesize(tts.Voice("flite", "slt"), TEXT)
    ph = aligner.align(r.samples, TEXT)
    check_contiguous(ph, r.duration)
    ref = np.array([p.end for p in r.phones[:-1]])
    got = [p.end for p in ph[:-1]]
    err = np.array([np.min(np.abs(ref - t)) for t in got])
    assert np.median(err) < 0.02, np.median(err)
    assert np.mean(err < 0.05) > 0.9
    # the out-of-vocabulary word got festival's pronunciation and is aligned as one word
    words = [p.word for p in ph if p.word]
    assert "zorbulating" in words
    assert [w for i, w in enumerate(words) if i == 0 or words[i - 1] != w] == \
        align.normalize_words(TEXT)
    # speech onset within 50 ms of the engine's own
    onset = next(p.start for p in r.phones if p.label != "pau")
    assert abs(next(p.start for p in ph if p.label != "SIL") - onset) < 0.05


def test_real_prompt_alignment_energy(aligner):
    a = audio.load(PROMPT)
    ph = aligner.align(a.samples, PROMPT_TEXT)
    check_contiguous(ph, a.duration)
    x = a.samples

    def rms(p):
        seg = x[int(p.start * 16000):int(p.end * 16000)]
        return float(np.sqrt(np.mean(seg.astype(np.float64) ** 2)))
    vowels = [rms(p) for p in ph if phone_to_groups(p.label, "arpabet")[0] < 10 and p.duration > 0.04]
    sil = [rms(p) for p in ph if p.label == "SIL" and p.duration > 0.08]
    assert vowels and sil
    assert np.median(vowels) > 8 * np.median(sil)


def test_numbers_and_punctuation_are_normalised():
    assert align.normalize_words("Press 1, then 28.8 & 500!") == \
        ["press", "one", "then", "twenty", "eight", "point", "eight", "and", "five", "hundred"]
    pr = align.festival_pronunciations(["zorbulating"])
    assert pr["zorbulating"].split()[0] == "Z"


def test_failures_raise_alignment_error(aligner):
    r = tts.synthesize(tts.Voice("flite", "slt"), TEXT)
    with pytest.raises(align.AlignmentError, match="no words"):
        aligner.align(r.samples, " ... !! ")
    with pytest.raises(align.AlignmentError, match="16000 Hz"):
        aligner.align(r.samples, TEXT, rate=22050)
    with pytest.raises(align.AlignmentError, match="could not align"):
        # transcript far longer than the speech: no full path, never a partial alignment
        aligner.align(r.samples, TEXT + " and then it went home to sleep for a very long time "
                      "in the big old house on the top of the hill")
    with pytest.raises(align.AlignmentError, match="could not align"):
        aligner.align(np.zeros(32000, np.float32), "hello world")
    with pytest.raises(align.AlignmentError, match="NaN"):
        aligner.align(np.full(16000, np.nan, np.float32), "hello")


def test_possessive_of_unknown_word(aligner):
    # festival's lexicon has no possessives: "waldo's" is built from "waldo" + Z
    text = "Waldo's premier provider of perfect products."
    r = tts.synthesize(tts.Voice("festival", "kal_diphone"), text)
    ph = aligner.align(r.samples, text)
    w = [p for p in ph if p.word == "waldo's"]
    assert w and w[-1].label == "Z"


def test_phones_pushed_into_the_padding_fail_the_attempt(aligner):
    """Audio cut inside the last word ("ri|ver"): the state pass puts the missing phones in the
    padding after the audio. Returning the rest would stretch the phones left inside over speech
    they are not (a 2.2 s TH for "thanks" in a real recording); the attempt fails instead."""
    r = tts.synthesize(tts.Voice("flite", "slt"), TEXT)
    cut = r.phones[-4]                      # "ih" of "river": r | ih v er
    assert (cut.label, r.phones[-5].label) == ("ih", "r")
    with pytest.raises(align.AlignmentError, match="fell in the padding"):
        aligner.align(r.samples[:int(cut.start * 16000)], TEXT)


def test_annotation_tags_are_not_words():
    assert align.normalize_words("i think i'm gonna cough here <VOCNOISE> yeah [adif] so") == \
        ["i", "think", "i'm", "gonna", "cough", "here", "yeah", "adif", "so"]
