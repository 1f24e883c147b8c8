"""The real pause-noise bank (training/corpus/pause_bank.py) and its use in the corpus builder:
a training speaker's pause with a breath in it becomes a clip at its own level; a pause of bare
room tone, a pause that holds speech and every dev-speaker pause do not; the clips go into TTS
pauses only, and only in the TTS training split; a corpus resumes only with its own bank."""
import json
import os

import numpy as np
import pytest
import soundfile as sf

from visemenet_core.audio import load
from visemenet_core.training.corpus import augment, build as B, pause_bank as PB

HELLO = os.path.join(os.path.dirname(__file__), "..", "examples", "hello.wav")
RATE = 16000


def _utterance(path, rng, pause_fill):
    """hello.wav, a 0.6 s pause filled by pause_fill(n) (against speech at unit RMS), hello.wav
    again; written to path. Returns the label line's phones: the speech as one phone each."""
    s = load(HELLO).samples.astype(np.float64)
    s = s / augment.active_rms(s.astype(np.float32))          # speech at unit RMS
    n = int(0.6 * RATE)
    floor = rng.standard_normal(n) * 10 ** (-60 / 20)
    x = np.concatenate([s, floor + pause_fill(n), s]) * 0.1
    sf.write(path, x.astype(np.float32), RATE)
    a, b = len(s) / RATE, (len(s) + n) / RATE
    return [["AH", 0.0, a], ["SIL", a, b], ["AH", b, b + len(s) / RATE]]


@pytest.fixture(scope="module")
def labels(tmp_path_factory):
    d = tmp_path_factory.mktemp("bank")
    rng = np.random.default_rng(0)
    def breath(n):                       # a 0.25 s breath in the middle of the pause
        y, k = np.zeros(n), int(0.25 * RATE)
        y[(n - k) // 2:(n + k) // 2] = augment.mouth_noise("breath", k, rng) * 10 ** (-25 / 20)
        return y
    tone = lambda n: rng.standard_normal(n) * 10 ** (-45 / 20)       # steady: no event
    speech = lambda n: np.resize(load(HELLO).samples / augment.active_rms(load(HELLO).samples), n)
    rows = [("train_breath", "realspeech_train", "transcript", breath),
            ("train_tone", "realspeech_train", "transcript", tone),
            ("train_speech", "realspeech_train", "recognised", speech),
            ("dev_breath", "realspeech_dev", "transcript", breath),
            ("train_breath_dtw", "realspeech_train", "espeak_dtw", breath)]
    with open(d / "labels.jsonl", "w", encoding="utf-8") as f:
        for name, split, route, fill in rows:
            wav = str(d / f"{name}.wav")
            phones = _utterance(wav, rng, fill)
            f.write(json.dumps({"file": f"{name}.wav", "path": wav, "speaker": name, "split": split,
                                "route": route, "phones": phones}) + "\n")
    return str(d)


def test_the_bank_keeps_a_training_speakers_breath_at_its_own_level_and_nothing_else(labels):
    clips = PB.bank(labels)
    assert [c.source.split()[0] for c in clips] == ["train_breath.wav"]
    c = clips[0]
    # the pause less TRIM_S at each end
    assert len(c.samples) == pytest.approx((0.6 - 2 * PB.TRIM_S) * RATE, abs=0.02 * RATE)
    # scaled to its speech at unit RMS: the breath was put in at -25 dB against it, over 0.25 s
    # of the clip's 0.44 s
    rms_db = 10 * np.log10(np.mean(c.samples.astype(np.float64) ** 2) * 0.44 / 0.25)
    assert -27 < rms_db < -23, rms_db
    # its event (the breath) is where the clip says
    k = PB.FRAME
    assert abs(c.peak - len(c.samples) / 2) < 0.125 * RATE + k


def test_a_folder_with_no_noisy_training_pause_is_refused(tmp_path):
    (tmp_path / "labels.jsonl").write_text("")
    with pytest.raises(ValueError, match="no pause with a sound in it"):
        PB.bank(str(tmp_path))


def test_real_clips_go_into_the_pauses_only_at_their_own_level(labels):
    rng = np.random.default_rng(1)
    y = rng.standard_normal(3 * RATE) * 0.1
    spans = [(1.0, 1.8)]
    m = {"per_pause": 1.0, "seed": 5}
    real = augment.add_mouth_noises(y, 0.1, spans, dict(m, bank=labels, real_share=1.0))
    d = np.abs(real - y)
    inside = np.zeros(len(y), bool)
    inside[int((1.0 + augment.PAUSE_MARGIN_S) * RATE):int((1.8 - augment.PAUSE_MARGIN_S) * RATE)] = True
    assert d[~inside].max() == 0 and d[inside].max() > 0
    # the clip itself, at the speech's level (+- the jitter)
    clip = PB.bank(labels)[0].samples
    added = (real - y)[inside]
    added = added[np.abs(added) > 0]
    ratio_db = 10 * np.log10(np.mean(added ** 2) / np.mean(clip.astype(np.float64) ** 2) / 0.1 ** 2)
    assert abs(ratio_db) <= augment.REAL_JITTER_DB + 1.0, ratio_db
    # the same draw, the same audio
    assert np.array_equal(real, augment.add_mouth_noises(y, 0.1, spans, dict(m, bank=labels, real_share=1.0)))
    # faded in and out: no step in the room tone at the cut
    nz = np.flatnonzero(np.abs(real - y) > 0)
    assert abs(real - y)[nz[0]] < 0.2 * np.abs(real - y).max()
    assert abs(real - y)[nz[-1]] < 0.2 * np.abs(real - y).max()


def test_a_cut_shorter_than_the_clip_keeps_its_event(labels, monkeypatch):
    monkeypatch.setattr(augment, "REAL_JITTER_DB", 0.0)     # the clip's own level exactly
    c = PB.bank(labels)[0]
    loudest = PB._frame_db(c.samples).max()
    for seed in range(8):
        y = np.zeros(2 * RATE)
        # a room of 0.1 s against the 0.44 s clip, whose first and last 0.1 s are room tone
        got = augment.add_mouth_noises(y, 1.0, [(0.5, 0.6 + 2 * augment.PAUSE_MARGIN_S)],
                                       {"per_pause": 1.0, "seed": seed, "bank": labels,
                                        "real_share": 1.0})
        assert PB._frame_db(got).max() > loudest - 6, seed     # the breath, not the quiet edges


def test_the_plan_puts_the_bank_in_the_tts_training_split_only(labels):
    plain = B.make_plan(0, 0.0, tiny=True)
    banked = B.make_plan(0, 0.0, tiny=True, pause_bank=labels)
    assert banked["pause_bank"]["dir"] == os.path.normpath(labels)
    assert banked["pause_bank"]["clips"] == 1
    assert len(plain["shards"]) == len(banked["shards"])
    noisy = {}
    for sp, sb in zip(plain["shards"], banked["shards"]):
        assert len(sp["utts"]) == len(sb["utts"])
        for up, ub in zip(sp["utts"], sb["utts"]):
            m = ub["augmentation"].get("mouth_noises")
            if m is None:
                assert ub == up
                continue
            noisy[sb["split"]] = noisy.get(sb["split"], 0) + 1
            assert ("bank" in m) == (sb["split"] == "train"), sb["split"]
            extra = {"bank": os.path.normpath(labels), "real_share": augment.P_REAL_NOISE}
            assert m == dict(up["augmentation"]["mouth_noises"], **(extra if "bank" in m else {}))
    # the tiny plan has noisy utterances in the training split and in others, which stay plain
    assert noisy.get("train") and set(noisy) - {"train"}, noisy


def test_a_corpus_resumes_only_with_the_bank_it_started_with(labels, tmp_path):
    out = str(tmp_path / "c")
    os.makedirs(out)
    plan = B.make_plan(0, 0.0, tiny=True, pause_bank=labels)
    with open(os.path.join(out, "plan.json"), "w") as f:
        json.dump(plan, f)
    with pytest.raises(B.CorpusError, match="resume it with the same --pause-bank"):
        B.build(out, 0.0, seed=0, tiny=True, workers=1, log=lambda m: None)
