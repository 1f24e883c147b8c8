"""TTS wrappers: real synthesis with every engine; phone times must line up with the audio."""
import numpy as np
import pytest

from visemenet_core.training import tts
from visemenet_core.schema import SILENCE_GROUP, VISEME_INDEX, phone_to_groups

TEXT = "Bin blue at f two now, please. The ship sailed away."
VOICES = [tts.Voice("festival", "kal_diphone"), tts.Voice("festival", "cmu_us_slt_arctic_hts"),
          tts.Voice("flite", "slt"), tts.Voice("flite", "kal"), tts.Voice("espeak", "en-us", "f3"),
          tts.Voice("espeak", "de", "", "de"), tts.Voice("festival", "pc_diphone", "", "it")]
OTHER_TEXT = {"de": "Das Schiff segelte weit weg, bitte sehr.",
              "it": "La nave è partita presto, e tutti erano contenti."}


def frame_rms(x, t0, t1, rate=16000):
    seg = x[int(t0 * rate):int(t1 * rate)]
    return float(np.sqrt(np.mean(seg.astype(np.float64) ** 2))) if len(seg) else 0.0


def energy_check(r):
    """Vowels/voiced phones must be much louder than the silences the engine reports."""
    voiced, silent = [], []
    for p in r.phones:
        g = phone_to_groups(p.label, p.phone_set)
        if p.duration < 0.03:
            continue
        # skip 20 ms at each edge: boundary smearing of the window
        e = frame_rms(r.samples, p.start + 0.02, p.end - 0.02) if p.duration > 0.06 else \
            frame_rms(r.samples, p.start, p.end)
        if g == (SILENCE_GROUP,):
            silent.append(e)
        elif g[0] < 10:            # vowel groups come first in schema.VISEMES
            voiced.append(e)
    assert voiced, "no vowels found"
    return np.median(voiced), (np.median(silent) if silent else 0.0)


@pytest.mark.parametrize("voice", VOICES, ids=lambda v: v.name)
def test_synthesis_timings_match_audio(voice):
    text = TEXT if voice.language == "en" else OTHER_TEXT[voice.language]
    r = tts.synthesize(voice, text)
    assert r.samples.dtype == np.float32 and r.samples.ndim == 1
    assert 1.0 < r.duration < 8.0
    # phones are contiguous, inside the audio, and cover it
    assert r.phones[0].start == pytest.approx(0.0, abs=1e-6)
    assert r.phones[-1].end == pytest.approx(r.duration, abs=0.011)
    for a, b in zip(r.phones, r.phones[1:]):
        assert b.start == pytest.approx(a.end, abs=1e-6)
        assert a.end > a.start
    for p in r.phones:
        phone_to_groups(p.label, p.phone_set)   # every phone maps
    v, s = energy_check(r)
    assert v > 10 * max(s, 1e-6), f"vowel RMS {v:.4f} vs silence RMS {s:.4f}"


def test_rate_control_changes_duration_all_engines():
    for voice in (VOICES[0], VOICES[1], VOICES[2], VOICES[4]):
        slow = tts.synthesize(voice, TEXT, rate_factor=0.8)
        fast = tts.synthesize(voice, TEXT, rate_factor=1.3)
        ratio = slow.duration / fast.duration
        assert 1.25 < ratio < 1.9, (voice.name, ratio)
        # the phone timings scale with the audio
        assert fast.phones[-1].end == pytest.approx(fast.duration, abs=0.011)


@pytest.mark.parametrize("name", ["lp_diphone", "pc_diphone"])
def test_italian_festival_voices_speak_their_text_in_ipa(name):
    """The Italian diphone voices: IPA phones of the sentence's own sounds (the geminate of
    "tutti" as two t's, rounded vowels as rounded groups), and Duration_Stretch works."""
    voice = tts.Voice("festival", name, "", "it")
    slow = tts.synthesize(voice, "Tutti gli uomini buoni.", rate_factor=0.8)
    fast = tts.synthesize(voice, "Tutti gli uomini buoni.", rate_factor=1.3)
    assert 1.25 < slow.duration / fast.duration < 1.9
    labels = [p.label for p in slow.phones if phone_to_groups(p.label, p.phone_set) != (SILENCE_GROUP,)]
    assert {p.phone_set for p in slow.phones} == {"ipa"}
    assert labels[:4] == ["t", "u", "t", "t"], labels
    assert "ʎ" in labels and "w" in labels, labels
    rounded = {VISEME_INDEX["U"], VISEME_INDEX["Oh"]}
    assert sum(phone_to_groups(x, "ipa")[0] in rounded for x in labels) == 3, labels   # u, o, ɔ


def test_an_italian_phone_without_ipa_is_refused_naming_the_table():
    from visemenet_core.training.tts import festival
    assert festival.italian_ipa("O1") == "ɔ" and festival.italian_ipa("#") == "pau"
    with pytest.raises(festival.FestivalError, match="ITALIAN_IPA"):
        festival.italian_ipa("x")


def test_pitch_control_moves_f0():
    def f0(r):
        from visemenet_core.procedural.jali_field import frame_levels
        _, _, f = frame_levels(r.samples)
        return np.median(f[f > 0])
    for voice in (VOICES[2], tts.Voice("flite", "kal16"), VOICES[4]):
        lo, hi = tts.synthesize(voice, TEXT, pitch_semitones=-3), tts.synthesize(voice, TEXT, pitch_semitones=3)
        assert f0(hi) > f0(lo) * 1.15, voice.name
        # pitch changes keep the timings (sox pitch / engine f0 do not stretch time)
        assert abs(hi.duration - lo.duration) < 0.05 * lo.duration


def test_espeak_drops_language_switch_and_repairs_missing_ipa():
    r = tts.synthesize(tts.Voice("espeak", "de", "", "de"), "Frankfurt ist schön. Hello computer world.")
    labels = [p.label for p in r.phones]
    assert not any(l.startswith("(") for l in labels)
    assert "??" not in labels
    for p in r.phones:
        phone_to_groups(p.label, "ipa")


def test_russian_yery_and_portuguese_final_e_are_unrounded_and_german_u_umlaut_stays_rounded():
    # espeak-ng names Russian ы and Brazilian Portuguese unstressed e "y" (IPA for the rounded
    # vowel of "über"): they must label an unrounded Ih mouth, in the TTS route (groups) and in
    # the DTW route (ARPAbet), while German ü keeps its rounded Eu
    from visemenet_core.schema import VISEME_INDEX
    from visemenet_core.training.corpus import dtw_align
    ru = [p.label for p in tts.synthesize(tts.Voice("espeak", "ru", "", "ru"), "Ты мы были.").phones]
    assert ru.count("ɨ") == 3 and "y" not in ru
    assert set(phone_to_groups("ɨ", "ipa")) == {VISEME_INDEX["Ih"]}
    assert dtw_align.ipa_to_arpabet("ɨ") == ("IH",)
    pt = [p.label for p in tts.synthesize(tts.Voice("espeak", "pt-br", "", "pt"), "o que se acontece").phones]
    assert pt.count("ɪ") == 2 and "y" not in pt      # que, acontece
    de = [p.label for p in tts.synthesize(tts.Voice("espeak", "de", "", "de"), "über Tür").phones]
    assert de.count("yː") == 2
    assert set(phone_to_groups("yː", "ipa")) == {VISEME_INDEX["Eu"]}


def test_bad_input_errors_name_the_problem():
    with pytest.raises(tts.TTSError, match="unknown voice"):
        tts.synthesize(tts.Voice("espeak", "xx-nonexistent"), "hello")
    with pytest.raises(tts.TTSError, match="flite voice"):
        tts.synthesize(tts.Voice("flite", "nobody"), "hello")
    with pytest.raises(tts.TTSError, match="unknown engine"):
        tts.synthesize(tts.Voice("mbrola", "x"), "hello")
    with pytest.raises(tts.TTSError, match="empty"):
        tts.synthesize(tts.Voice("espeak", "en-us"), "   ")


def test_espeak_pauses_are_silent_and_no_phone_is_lost():
    # espeak-ng reports ~40 ms pause phonemes at word joins where the audio goes on ("is the"),
    # and gives /l/ before a fricative the next phone's time ("bells"): both are repaired
    r = tts.synthesize(tts.Voice("espeak", "en-us"), "This is the Indian theory of existence. "
                       "The church bells rang, and then stopped.")
    labels = [p.label for p in r.phones]
    i = labels.index("ɛ", labels.index("b"))
    assert labels[i + 1] == "l"
    x = r.samples.astype(np.float64)
    speech = np.mean(x[np.abs(x) > 0.01] ** 2)
    inner = [p for p in r.phones[1:-1] if p.label == "sil"]
    assert inner, "the comma pause is gone"
    for p in inner:
        seg = x[int(p.start * 16000):int(p.end * 16000)]
        assert 10 * np.log10(np.mean(seg ** 2) / speech) < -25, (p.start, p.end)
