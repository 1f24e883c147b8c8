"""pocketsphinx forced alignment: against exact TTS timings, on real speech, and its errors."""
from types import SimpleNamespace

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


class _Word(list):
    """One word of a pocketsphinx state alignment as `Aligner._phones` reads it: a name and its
    phones (name, start frame, duration in frames), frames counted from the padded start."""
    def __init__(self, name, phones):
        super().__init__(SimpleNamespace(name=n, start=s, duration=d) for n, s, d in phones)
        self.name = name


def test_phones_pushed_into_the_padding_are_counted():
    """MFA's cold_corpus3: the state pass put "alright"'s first phones in the leading padding, so
    the T left inside stretched over 0.83 s. `_phones` reports such phones with the time they
    lost; the attempt fails when that exceeds LOST_MAX_S."""
    pad = int(round(align.PAD_SECONDS / align.FRAME_SECONDS))    # 30 frames
    words = [_Word("<sil>", [("SIL", 0, 5)]),
             _Word("alright", [("AO", 5, 8), ("L", 13, 6), ("R", 19, 6), ("AY", 25, 5), ("T", pad, 83)]),
             _Word("so", [("S", pad + 83, 10), ("OW", pad + 93, 20)])]
    got = align.Aligner._phones(words, total_s=1.2)
    assert [n for n, _ in got.lost] == ["AO", "L", "R", "AY"]
    lost_s = sum(t for _, t in got.lost)
    assert lost_s == pytest.approx(0.25) and lost_s > align.LOST_MAX_S
    assert got.inside == ["alright", "so"]
    assert [p.label for p in got.phones] == ["T", "S", "OW", "SIL"]
    assert got.phones[0].start == 0.0 and got.phones[0].end == pytest.approx(0.83)


def test_a_clip_cut_inside_its_last_word_still_aligns(aligner):
    """Audio cut inside "ri|ver": one short phone may fall in the padding (under LOST_MAX_S), the
    rest is aligned inside the audio."""
    r = tts.synthesize(tts.Voice("flite", "slt"), TEXT)
    cut = r.phones[-4]                      # "ih" of "river": r | ih v er
    assert (cut.label, r.phones[-5].label) == ("ih", "r")
    x = r.samples[:int(cut.start * 16000)]
    ph = aligner.align(x, TEXT)
    check_contiguous(ph, len(x) / 16000)
    assert [p.word for p in ph if p.word][-1] == "river"


def test_annotation_tags_are_not_words():
    assert align.normalize_words("i think i'm gonna cough here <VOCNOISE> yeah [adif] so") == \
        ["i", "think", "i'm", "gonna", "cough", "here", "yeah", "adif", "so"]
    # a less-than sign is not a tag
    assert align.normalize_words("if x < 5 and y > 3 <laugh> go") == \
        ["if", "x", "five", "and", "y", "three", "go"]


def test_a_result_does_not_depend_on_what_the_decoder_heard_before():
    """pocketsphinx carries its feature state (the live cepstral mean) from each utterance into
    the next; FreshDecoder starts every utterance from a new decoder's state, so a clip aligns and
    is recognised the same first or after another. Without the reset both halves fail: this
    prompt pair's alignment moves (found by searching 40 prompts), and the recognition of a clip
    after a loud, band-limited rendering of a TTS voice (a cepstral mean far from the prompt's)
    changes."""
    from visemenet_core.training.corpus.build import asterisk_prompts
    by_name = {p["name"]: p for p in asterisk_prompts()}
    before, clip = by_name["all-circuits-busy-now"], by_name["conf-noempty"]
    x = audio.load(clip["wav"]).samples
    first = align.Aligner().align(x, clip["text"])
    al = align.Aligner()
    al.align(audio.load(before["wav"]).samples, before["text"])
    assert al.align(x, clip["text"]) == first
    # recognition, and fresh=False (a second pass over the same audio) keeps what it left
    from scipy.signal import butter, sosfilt
    other = tts.synthesize(tts.Voice("flite", "slt"), TEXT).samples
    other = np.clip(8.0 * sosfilt(butter(4, 600, fs=16000, output="sos"), other), -1, 1).astype(np.float32)
    a = audio.load(PROMPT)
    pcm = align.pcm16
    rec = align.FreshDecoder()
    heard_first = rec.decode(pcm(a.samples)).hyp().hypstr
    rec.decode(pcm(other))
    assert rec.decode(pcm(a.samples)).hyp().hypstr == heard_first
    rec.decode(pcm(other))
    assert rec.decode(pcm(a.samples), fresh=False).hyp().hypstr != heard_first
