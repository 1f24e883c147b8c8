"""The espeak_dtw label route (corpus/dtw_align.py) and the Debian label lines (realspeech.py).

No network and no ffmpeg: audio comes from the repo's espeak-ng rendering and the English asterisk
prompts the realspeech tests use (a real voice with known text, pocketsphinx aligns it)."""
import json
import os

import numpy as np
import pytest
import soundfile as sf

from visemenet_core import features, mouth_measures as mm
from visemenet_core.align import Aligner
from visemenet_core.audio import load
from visemenet_core.phones import Phone
from visemenet_core.procedural import animator
from visemenet_core.schema import GROUP_IPA, VISEMES, phone_to_groups
from visemenet_core.training import stop_closures
from visemenet_core.training.corpus import build as B, dtw_align as D, realspeech as R
from visemenet_core.training.tts import scale_phones, sox_tempo_pitch

TEXT = "Please enter your password, followed by the pound key."
# self-stretch: espeak against its own rendering slowed by sox tempo 0.8 (timings x 1.25).
# Measured 2026-12-15: median 9 ms, 90th percentile 13 ms, largest 16 ms (10 ms frames). Tolerances:
STRETCH_MEDIAN_S, STRETCH_P90_S = 0.015, 0.03
PROMPTS = ("agent-pass", "cannot-complete-as-dialed", "check-number-dial-again", "auth-incorrect")
# route vs pocketsphinx on these four real prompts (one professional US female voice), measured
# 2026-12-15: shape 0.957, lip closure 15 of 15, median boundary error 30 ms; on 74 utterances of
# 31 real speakers shape 0.888, 22.5 ms (docs/corpus.md). Floors:
ROUTE_SHAPE_FLOOR = 0.85
ROUTE_CLOSURE_FLOOR = 0.8
ROUTE_BOUNDARY_MEDIAN_S = 0.05
# IPA segments whose ARPAbet phone is deliberately of another group (module docstring)
GROUP_EXCEPTIONS = {"ɤ", "ɯ", "y", "ʏ", "ɚ"}


# --- the warp itself -------------------------------------------------------------------------
def test_dtw_path_recovers_a_known_warp():
    rng = np.random.default_rng(0)
    a = np.cumsum(rng.standard_normal((150, 6)), axis=0)           # smooth, distinct rows
    # b: a played non-uniformly (slow, fast, slow), each row of b is a row of a plus noise
    src = np.concatenate([np.repeat(np.arange(0, 50), 2), np.arange(50, 100, 2), np.arange(100, 150)])
    b = a[src] + 0.05 * rng.standard_normal((len(src), 6))
    path, cost = D.dtw_path(b, a)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (len(b) - 1, len(a) - 1)
    steps = np.diff(path, axis=0)
    assert ((steps >= 0) & (steps <= 1)).all() and (steps.sum(axis=1) >= 1).all()
    # every row of b is matched to (a row next to) its source row
    got = np.zeros(len(b))
    for i, j in path:
        got[i] = j
    assert np.mean(np.abs(got - src) <= 1) >= 0.95
    # and a wrong reference costs more
    _, cost_wrong = D.dtw_path(b, a[::-1])
    assert cost_wrong > 3 * cost


def test_band_keeps_a_path():
    lo, hi = D.band_limits(300, 90, band=5)
    assert lo[0] == 0 and hi[-1] == 90 and (lo[1:] <= hi[:-1]).all()
    with pytest.raises(D.DtwError, match="empty"):
        D.dtw_path(np.zeros((0, 3)), np.zeros((4, 3)))


def test_self_stretched_recovers_boundaries():
    y, phones = D.render(TEXT, "en")
    z = sox_tempo_pitch(y, 16000, 0.8)
    # the truth as the route states it: espeak's times stretched, each stop from its closure
    truth = stop_closures.snap_phones(scale_phones(phones, len(z) / len(y), len(z) / 16000), z, 16000)
    al = D.align_to_reference(z, y, phones)
    err = D.boundary_errors(al.phones, D.to_arpabet(truth))
    n_true = sum(1 for p in D.to_arpabet(truth) if p.label != "SIL")
    assert len(err) >= 0.9 * n_true
    assert np.median(err) <= STRETCH_MEDIAN_S and np.percentile(err, 90) <= STRETCH_P90_S, err
    # the unwarped reference times would be far off: the test can fail
    err0 = D.boundary_errors(D.to_arpabet(phones), D.to_arpabet(truth))
    assert np.median(err0) > 3 * STRETCH_MEDIAN_S


# --- phone labels ----------------------------------------------------------------------------
def test_every_ipa_segment_has_an_arpabet_phone_of_its_group():
    for group, segs in GROUP_IPA.items():
        for s in segs:
            arpa = D.ipa_to_arpabet(s)
            assert arpa and all(a in mm.PHONE_MOUTHS for a in arpa), (s, arpa)
            if s in GROUP_EXCEPTIONS or len(arpa) != 1:
                continue
            got = VISEMES[phone_to_groups(arpa[0], "arpabet")[0]]
            assert got == group, (s, arpa, got, group)
    assert D.ipa_to_arpabet("aɪ") == ("AY",) and D.ipa_to_arpabet("ɑɹ") == ("AA", "R")
    assert D.ipa_to_arpabet("tʲ") == ("T",) and D.ipa_to_arpabet("ɑ̃") == ("AA",)
    assert D.ipa_to_arpabet("sil") == ()
    split = D.to_arpabet([Phone("sil", 0, 0.1), Phone("ɑɹ", 0.1, 0.3), Phone("sil", 0.3, 0.4)])
    assert [(p.label, round(p.start, 3), round(p.end, 3)) for p in split] == \
        [("SIL", 0, 0.1), ("AA", 0.1, 0.2), ("R", 0.2, 0.3), ("SIL", 0.3, 0.4)]


def test_pause_the_text_does_not_mark_is_added():
    labels = ["sil", "a", "n", "o", "sil"]
    b = np.array([0.0, 0.1, 0.5, 0.9, 1.3, 1.4])
    # the speaker paused 0.55-0.85 inside what the warp gave to "n"/"o"
    lab, nb = D.add_pauses(labels, b, [(0.55, 0.85)], 1.4)
    assert lab == ["sil", "a", "n", "sil", "o", "sil"]
    assert nb[3] == pytest.approx(0.55) and nb[4] == pytest.approx(0.85)
    # not inside a stop's closure (a long silent geminate belongs to its consonant)
    lab2, _ = D.add_pauses(["sil", "a", "p", "a", "sil"], b, [(0.55, 0.85)], 1.4)
    assert lab2 == ["sil", "a", "p", "a", "sil"]


# --- the route on real speech with known text ------------------------------------------------
@pytest.fixture(scope="module")
def prompts():
    by_name = {p["name"]: p for p in B.asterisk_prompts()}
    return [by_name[n] for n in PROMPTS]


@pytest.mark.parametrize("reference", D.REFERENCES)
def test_route_agrees_with_forced_alignment(prompts, reference):
    aligner = Aligner()
    total, blank, errs = mm.MouthCounts(), mm.MouthCounts(), []
    for p in prompts:
        x = load(p["wav"]).samples
        T = features.n_frames(len(x))
        gold = aligner.align(x, p["text"])
        al = D.align(x, p["text"], "en", reference=reference)
        assert al.phones[0].start == 0 and al.phones[-1].end == pytest.approx(len(x) / 16000)
        assert all(a.end == pytest.approx(b.start) for a, b in zip(al.phones, al.phones[1:]))
        assert all(q.end - q.start >= D.MIN_PHONE_S - 1e-9 for q in al.phones)
        total.add(mm.measure_curves(gold, animator.animate(al.phones, x, 16000, n_frames=T).dense))
        blank.add(mm.measure_curves(gold, np.zeros((T, 31))))
        errs.append(D.boundary_errors(al.phones, gold))
    s = total.scores()
    assert s["shape"] >= ROUTE_SHAPE_FLOOR and s["closure"] >= ROUTE_CLOSURE_FLOOR, s
    assert np.median(np.concatenate(errs)) <= ROUTE_BOUNDARY_MEDIAN_S
    assert blank.scores()["shape"] < 0.3          # the measure is not trivially satisfied


def test_the_italian_festival_reference_speaks_ipa_phones_the_route_maps():
    y, phones = D.render_festival("tutti in piedi", "lp_diphone")
    labels = [p.label for p in phones if p.label != "sil"]
    assert labels[:5] == ["t", "u", "t", "t", "i"]          # the geminate: two phones
    assert all(D.ipa_to_arpabet(lab) for lab in labels)
    assert phones[0].start == 0 and phones[-1].end == pytest.approx(len(y) / 16000)


def test_a_reference_without_the_language_or_unknown_fails_naming_what_to_do(prompts):
    x = load(prompts[0]["wav"]).samples
    with pytest.raises(D.DtwError, match="FESTIVAL_VOICES"):
        D.align(x, "bonjour", "fr", reference="festival")
    with pytest.raises(D.DtwError, match="known: espeak, festival"):
        D.align(x, "hello", "en", reference="flite")


# --- the label line schema (Debian voices) ---------------------------------------------------
LINE_KEYS = {"file", "path", "speaker", "language", "duration", "split", "route", "text", "phones",
             "gold_phones", "error"}


def test_debian_label_lines(prompts, tmp_path):
    # a stand-in "Debian voice": the decoded audio is already there, so no ffmpeg is needed
    voice = R.DebianVoice("en", "test-package", "en_test", "test-en-f", "CC BY-SA 3.0", "test")
    out = str(tmp_path / "deb")
    lines = []
    for p in prompts[:2]:
        wav = os.path.join(out, "audio", "en", p["name"] + ".wav")
        os.makedirs(os.path.dirname(wav), exist_ok=True)
        sf.write(wav, load(p["wav"]).samples, 16000, subtype="PCM_16")
        lines.append(R.label_debian_one(voice, {"name": p["name"], "audio": "/nonexistent.g722",
                                                "text": p["text"]}, out, dev_speaker="test-en-f"))
    short = os.path.join(out, "audio", "en", "short.wav")
    sf.write(short, np.zeros(4800, np.float32), 16000, subtype="PCM_16")
    lines.append(R.label_debian_one(voice, {"name": "short", "audio": "/x.g722", "text": "yes"}, out,
                                    dev_speaker="test-en-f"))
    R.apply_cost_rule(lines)
    for ln in lines:
        assert LINE_KEYS <= set(ln) and json.loads(json.dumps(ln)) == ln
        assert ln["route"] == "espeak_dtw" and ln["licence"] == "CC BY-SA 3.0"
        assert ln["speaker"] == "test-en-f" and ln["language"] == "en"
    good, bad = lines[:2], lines[2]
    for ln in good:
        assert ln["split"] == "realspeech_dev" and not ln["error"] and ln["gold_phones"] == []
        assert ln["phones"] == ln["dtw_phones"] and ln["dtw_cost"] > 0
        ph = R.phones_of(ln["phones"])
        assert ph[-1].end == pytest.approx(ln["duration"], abs=0.01)
        assert {mm.phone_key(q.label) for q in ph} - {""} <= set(mm.PHONE_MOUTHS)
    assert bad["phones"] == [] and "shorter than" in bad["error"] and bad["split"] == "realspeech_dev"
    # the cost rule: an outlier is kept out, and the rule is idempotent
    many = [dict(good[0], file=f"f{k}", dtw_cost=3.0 + 0.01 * k) for k in range(20)]
    many.append(dict(good[0], file="odd", dtw_cost=6.0))
    R.apply_cost_rule(many)
    assert [ln["file"] for ln in many if not ln["phones"]] == ["odd"]
    assert R.apply_cost_rule(many) == many
    # a Debian dev line is a dev utterance of the corpus (its route is the language's only one)
    R._write_lines(os.path.join(out, "labels.jsonl"), lines)
    plan = B.make_plan(0, 0.0, real_labels=[out])
    dev = [u for sh in plan["shards"] if sh["split"] == "realspeech_dev" for u in sh["utts"]]
    assert len(dev) == 2 and {u["text_source"] for u in dev} == {"espeak_dtw"}
    # bench/real_dev.py scores an espeak_dtw line against its own phones (no gold exists) and
    # leaves the recognised cell empty; a gold line of another folder scores beside it
    from bench import real_dev
    assert real_dev.truth_rows(good[0]) == good[0]["phones"] and real_dev.truth_rows(bad) == []
    per = real_dev.score(good, ["transcript", "recognised"]).per
    assert per["transcript"]["test-en-f"].shape_n > 0 and "test-en-f" not in per["recognised"]
    assert "| test-en-f |" in real_dev.table(per) and " - |" in real_dev.table(per)
    # one speaker in both splits across two label folders is refused
    other = str(tmp_path / "other")
    os.makedirs(other)
    R._write_lines(os.path.join(other, "labels.jsonl"), [dict(good[0], split="realspeech_train")])
    with pytest.raises(B.CorpusError, match="both realspeech splits"):
        B.make_plan(0, 0.0, real_labels=[out, other])


def test_a_voice_on_another_voices_texts_keeps_only_the_prompts_whose_text_fits(prompts, tmp_path):
    """check_text (round 31: the second Italian voice speaks its own translations of the prompts
    whose texts are the first's): each real prompt labelled with its own text is kept, and the
    same audio labelled with another prompt's text is kept out, by the network's agreement with
    the labels (realspeech.text_fit / text_fits)."""
    voice = R.DebianVoice("en", "test-package", "en_test", "test-en-g", "CC BY-SA 3.0", "test",
                          audio="wav", check_text=True)
    out = str(tmp_path / "deb")
    own = R.with_other_texts([{"name": p["name"], "audio": p["wav"], "text": p["text"]} for p in prompts])
    assert all(q["other_text"] != q["text"] and q["other_text"] in [p["text"] for p in prompts] for q in own)
    swapped = [dict(q, name=q["name"] + "-swapped", text=q["other_text"], other_text=q["text"]) for q in own]
    lines = [R.label_debian_one(voice, q, out, dev_speaker="none") for q in own + swapped]
    R.apply_cost_rule(lines)
    for ln, q in zip(lines, own + swapped):
        assert ln["path"] == os.path.abspath(q["audio"]) and not os.path.exists(os.path.join(out, "audio"))
        assert set(ln["text_fit"]) == set(R.TextFit._fields) and ln["split"] == "realspeech_train"
    kept = [ln["file"] for ln in lines if ln["phones"]]
    assert kept == [f"en_test/{q['name']}" for q in own]
    for ln in lines[len(own):]:
        assert ln["phones"] == [] and "does not fit" in ln["error"] and ln["dtw_phones"]
        assert ln["text_fit"]["agreement"] < ln["text_fit"]["other_agreement"]


def test_labelling_some_voices_keeps_the_folders_other_voices(prompts, tmp_path, monkeypatch):
    """label-real --debian --voice (round 31): the lines of the voices labelled that the code no
    longer lists are dropped, the folder's other voices' lines are kept as they are."""
    voice = R.DebianVoice("en", "test-package", "en_test", "test-en-v", "CC BY-SA 3.0", "test",
                          audio="wav")
    listed = [{"name": p["name"], "audio": p["wav"], "text": p["text"]} for p in prompts[:1]]
    monkeypatch.setattr(R, "debian_prompts", lambda v: listed if v == voice else [])
    out = str(tmp_path / "deb")
    os.makedirs(out)
    other = {"file": "xx_XX_f_None/p1", "path": "/nonexistent.wav", "speaker": "test-xx", "split":
             "realspeech_train", "route": "espeak_dtw", "phones": [["a", 0.0, 0.1]], "error": ""}
    stale = dict(other, file="en_test/no-longer-listed", speaker="test-en-v")
    R._write_lines(os.path.join(out, "labels.jsonl"), [other, stale])
    lines = R.label_debian(out, voices=(voice,), log=lambda m: None, dev_speaker="none")
    assert lines[0] == other and [ln["file"] for ln in lines[1:]] == [f"en_test/{prompts[0]['name']}"]
    assert lines[1]["phones"] and lines[1]["path"] == os.path.abspath(prompts[0]["wav"])


def test_an_8khz_recording_is_not_band_limited_again(prompts, tmp_path):
    """build: a realspeech_train line whose file is 8 kHz (the second Italian voice) draws its
    augmentation as telephone speech (no telephone band, no low-pass), a 16 kHz one as wideband."""
    from visemenet_core.audio import resample
    out = str(tmp_path / "deb")
    os.makedirs(out)
    x = load(prompts[0]["wav"]).samples
    lines = []
    for rate in (8000, 16000):
        wav = os.path.join(out, f"p{rate}.wav")
        sf.write(wav, resample(x, 16000, rate) if rate != 16000 else x, rate, subtype="PCM_16")
        lines.append({"file": f"test/p{rate}", "path": wav, "speaker": f"test-{rate}", "language": "en",
                      "duration": len(x) / 16000, "split": "realspeech_train", "route": "espeak_dtw",
                      "text": "x", "phones": [["AA", 0.0, len(x) / 16000]], "gold_phones": [], "error": ""})
    R._write_lines(os.path.join(out, "labels.jsonl"), lines)
    assert [R.augmentation_source(ln) for ln in lines] == ["telephone", "wideband"]
    band = {8000: 0, 16000: 0}
    for seed in range(40):
        plan = B.make_plan(seed, 0.0, real_labels=[out])
        for u in (u for sh in plan["shards"] for u in sh["utts"] if u["augmentation"]):
            band[8000 if u["voice"] == "test-8000" else 16000] += bool(
                {"telephone", "lowpass"} & set(u["augmentation"]))
    assert band[8000] == 0 and band[16000] > 0


def test_a_missing_debian_voice_names_both_packages_to_install():
    voice = R.DebianVoice("xx", "asterisk-core-sounds-xx-g722", "xx_XX_f_None", "test-xx", "CC BY 3.0", "")
    with pytest.raises(FileNotFoundError) as ex:
        R.debian_prompts(voice)
    msg = str(ex.value)
    assert "apt-get install asterisk-core-sounds-xx-g722 asterisk-core-sounds-xx ffmpeg" in msg


def test_the_debian_registry_has_its_held_out_voice_and_a_g722_package_per_language():
    speakers = [v.speaker for v in R.DEBIAN_VOICES]
    assert R.DEBIAN_DEV_SPEAKER in speakers and len(set(speakers)) == len(speakers)
    assert {v.language for v in R.DEBIAN_VOICES} >= {"fr", "it", "ru", "es"}
    for v in R.DEBIAN_VOICES:
        assert v.licence.startswith("CC BY") and v.audio in ("g722", "wav")
        if v.audio == "g722":
            assert v.package == f"asterisk-core-sounds-{v.language}-g722"
        # a voice that checks its prompts' texts names the language whose texts it speaks
        assert v.texts or not v.check_text
