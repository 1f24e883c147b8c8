"""corpus/augment.py. Mouth noises in the pauses: they land only in the pauses, at the drawn
level, and the network input shows them (the features change where they are and nowhere else).
Band limits: each source gets only those it lacks, and the low-pass cuts where it says."""
import numpy as np
import pytest

from visemenet_core import features
from visemenet_core.phones import Phone
from visemenet_core.training.corpus import augment as A

RATE = 16000


def _speech_with_pauses():
    """2.0 s: voiced 'speech' 0.3-0.9 s and 1.4-1.8 s, silence (plus a faint floor) elsewhere."""
    rng = np.random.default_rng(0)
    t = np.arange(2 * RATE) / RATE
    x = 1e-4 * rng.standard_normal(len(t))
    for a, b in ((0.3, 0.9), (1.4, 1.8)):
        m = (t >= a) & (t < b)
        x[m] += 0.2 * np.sin(2 * np.pi * 140 * t[m]) + 0.1 * np.sin(2 * np.pi * 700 * t[m])
    phones = [Phone("SIL", 0.0, 0.3, "arpabet"), Phone("AA", 0.3, 0.9, "arpabet"),
              Phone("M", 1.4, 1.5, "arpabet"), Phone("AA", 1.5, 1.8, "arpabet")]
    return x.astype(np.float32), phones


def test_pauses_merge_silence_phones_and_gaps():
    _, phones = _speech_with_pauses()
    # 0-0.3 (a SIL phone), 0.9-1.4 (a gap), 1.8-2.0 is 0.2 s: too short to be a pause
    assert A.pauses(phones, 2.0) == [(0.0, 0.3), (0.9, 1.4)]
    # a clip ending 0.4 s after its last phone ends in a pause
    assert A.pauses(phones, 2.2) == [(0.0, 0.3), (0.9, 1.4), (1.8, 2.2)]


def test_mouth_noises_stay_in_the_pauses_at_the_drawn_level():
    x, phones = _speech_with_pauses()
    spans = A.pauses(phones, 2.0)
    speech = A.active_rms(x)
    for kind in A.MOUTH_NOISES:
        for seed in range(6):
            y = A.add_mouth_noises(x, speech, spans, {"per_pause": 1.0, "seed": seed}, kinds=(kind,))
            d = np.abs(y - x)
            changed = np.flatnonzero(d > 0)
            assert len(changed), kind
            # every changed sample is inside a pause, clear of the speech by the margin
            inside = np.zeros(len(x), bool)
            for a, b in spans:
                inside[int(round((a + A.PAUSE_MARGIN_S) * RATE)):
                       int(round((b - A.PAUSE_MARGIN_S) * RATE)) + 1] = True
            assert inside[changed].all(), (kind, seed, changed[~inside[changed]][:3] / RATE)
            # each noise's RMS over its own samples is in its level range against the speech
            for a, b in spans:
                seg = (y - x)[int(a * RATE):int(b * RATE)]
                nz = np.flatnonzero(seg)
                if len(nz):
                    rms = np.sqrt(np.mean(seg[nz[0]:nz[-1] + 1] ** 2))
                    db = 20 * np.log10(rms / speech)
                    lo_db, hi_db = A.NOISE_LEVEL_DB[kind]
                    assert lo_db - 1.0 <= db <= hi_db + 1.0, (kind, seed, db)
    # none drawn: unchanged
    assert np.array_equal(A.add_mouth_noises(x, speech, spans, {"per_pause": 0.0, "seed": 1}), x)


def test_a_breath_is_heard_by_the_features_only_where_it_is():
    x, phones = _speech_with_pauses()
    a = {"mouth_noises": {"per_pause": 1.0, "seed": 3}}
    y, clean = A.apply(x, a, A.pauses(phones, 2.0))
    assert np.array_equal(clean, x)                 # JA/LI targets come from the speech alone
    fx, fy = features.compute(x), features.compute(y)
    diff = np.abs(fy[:, 0] - fx[:, 0]) > 0.5        # log energy moved by more than 0.5
    frames = np.flatnonzero(diff)
    assert len(frames)
    t = frames * 0.01
    assert all(any(s - 0.03 <= u <= e for s, e in A.pauses(phones, 2.0)) for u in t), t
    # apply without pause spans adds none
    assert np.array_equal(A.apply(x, a)[0], x)


def test_draw_records_mouth_noises_on_some_utterances():
    drawn = [A.draw(np.random.default_rng(s)) for s in range(200)]
    share = np.mean(["mouth_noises" in a for a in drawn])
    assert abs(share - A.P_MOUTH_NOISES) < 0.1


def test_a_closed_cough_has_no_energy_where_an_open_mouth_resonates():
    """The closed-mouth cough is what the dev set's failing cough sounds like: energy under 500 Hz
    only. The open cough (and a breath) carry most of theirs above 500 Hz, through the formants."""
    def share_under_500(kind, seed):
        y = A.mouth_noise(kind, 8000, np.random.default_rng(seed)).astype(np.float64)
        p = np.abs(np.fft.rfft(y)) ** 2
        return p[np.fft.rfftfreq(len(y), 1 / RATE) < 500].sum() / p.sum()
    for seed in range(8):
        assert share_under_500("closed_cough", seed) > 0.98, seed
        assert share_under_500("cough", seed) < 0.6, seed
        assert share_under_500("breath", seed) < 0.6, seed


def test_each_source_gets_only_the_band_limits_it_lacks():
    """TTS may get the telephone band; the asterisk prompts (already telephone band) get no band
    limit; wideband real recordings get the telephone band or a low-pass, never both. The TTS
    draws are those of builds before the low-pass existed (it is drawn last, wideband only)."""
    def drawn(source):
        return [A.draw(np.random.default_rng(s), source) for s in range(400)]
    tts, phone, wide = drawn("tts"), drawn("telephone"), drawn("wideband")
    assert not any("lowpass" in a for a in tts + phone)
    assert not any("telephone" in a for a in phone)
    assert abs(np.mean(["telephone" in a for a in tts]) - A.P_PHONE) < 0.06
    assert abs(np.mean(["telephone" in a for a in wide]) - A.P_PHONE) < 0.06
    low = [a["lowpass"]["hz"] for a in wide if "lowpass" in a]
    assert abs(len(low) / len(wide) - A.P_LOWPASS * (1 - A.P_PHONE)) < 0.07
    assert all(A.LOWPASS_HZ[0] <= hz <= A.LOWPASS_HZ[1] for hz in low)
    assert not any("lowpass" in a and "telephone" in a for a in wide)
    assert [{k: v for k, v in a.items() if k != "lowpass"} for a in wide] == tts
    with pytest.raises(ValueError, match="wideband"):
        A.draw(np.random.default_rng(0), "real")


def test_a_degraded_draw_is_always_noisy_or_band_limited_and_apply_degrades_it():
    draws = [A.draw_degraded(np.random.default_rng(s)) for s in range(400)]
    assert all({"noise", "telephone"} & set(a) for a in draws)
    assert not any({"tempo", "pitch_cents", "reverb", "mouth_noises", "lowpass"} & set(a) for a in draws)
    assert abs(np.mean(["telephone" in a for a in draws]) - A.P_DEGRADED_PHONE) < 0.07
    both = [a for a in draws if "telephone" in a]
    assert abs(np.mean(["noise" in a for a in both]) - A.P_DEGRADED_BOTH) < 0.1
    snr = [a["noise"]["snr_db"] for a in draws if "noise" in a]
    assert min(snr) >= A.DEGRADED_SNR_DB[0] and max(snr) <= A.DEGRADED_SNR_DB[1]
    assert {a["noise"]["kind"] for a in draws if "noise" in a} == set(A.DEGRADED_KINDS)
    # a noisy draw adds noise at about its SNR (the clean level set by its gain)
    x = (0.1 * np.sin(2 * np.pi * 220 * np.arange(RATE) / RATE)).astype(np.float32)
    a = next(d for d in draws if "noise" in d and "telephone" not in d)
    y, clean = A.apply(x, a)
    measured = 10 * np.log10(np.mean(clean.astype(np.float64) ** 2) / np.mean((y - clean) ** 2.0))
    assert abs(measured - a["noise"]["snr_db"]) < 1.5, (measured, a)


def test_the_lowpass_cuts_above_its_cutoff_and_keeps_the_speech_band_and_timing():
    rng = np.random.default_rng(5)
    x = (0.1 * rng.standard_normal(RATE)).astype(np.float32)
    x[8000] += 0.9                                   # a click: zero phase keeps it in place
    y, _ = A.apply(x, {"lowpass": {"hz": 4000.0}})
    assert y.shape == x.shape
    f = np.fft.rfftfreq(len(x), 1 / RATE)
    px, py = np.abs(np.fft.rfft(x)) ** 2, np.abs(np.fft.rfft(y)) ** 2

    def db(lo, hi):
        m = (f >= lo) & (f < hi)
        return 10 * np.log10(py[m].sum() / px[m].sum())
    assert db(100, 3000) > -0.5
    assert db(5000, 8000) < -35
    assert int(np.argmax(np.abs(y))) == 8000
    # the features see it: the mel bands over 4.7 kHz fall, those of 0.6-3 kHz stay (the lowest
    # bands move too: the rectangular window leaks the cut white noise's top into them)
    d = features.compute(x) - features.compute(y)
    logmel = d[:, features.N_CEP:features.N_CEP + features.N_FILT]
    assert np.median(logmel[:, 21:]) > 5.0
    assert np.all(np.abs(np.median(logmel[:, 6:18], axis=0)) < 0.05)
