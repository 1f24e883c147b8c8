"""Real-speech labels (corpus/realspeech.py): both routes on real recordings with known text (the
Debian asterisk prompts, one real voice), the speaker split, resuming, and the corpus splits."""
import csv
import json
import os

import numpy as np
import pytest

from visemenet_core import features, mouth_measures as mm
from visemenet_core.procedural import animator
from visemenet_core.audio import load
from visemenet_core.training.corpus import build as B, dataset, realspeech as R

PROMPTS = ("agent-pass", "cannot-complete-as-dialed", "check-number-dial-again", "auth-incorrect")
# floor for the recognised route: measured 2026-12-14 on these four prompts, shape 0.967 and
# lip closure 0.80 (12 of 15) against the transcript alignment (recognition word errors cost little
# of the mouth shape: wrong words of a similar sound)
RECOGNISED_SHAPE_FLOOR = 0.75


def _manifest(tmp, speakers):
    by_name = {p["name"]: p for p in B.asterisk_prompts()}
    root = tmp / "rs"
    root.mkdir()
    with open(root / "manifest.tsv", "w", newline="", encoding="utf-8") as f:
        w = csv.writer(f, delimiter="\t")
        w.writerow(["file", "speaker_id", "language", "duration_s", "transcript"])
        for name, spk in zip(PROMPTS, speakers):
            p = by_name[name]
            w.writerow([p["wav"], spk, "en", f"{load(p['wav']).duration:.3f}", p["text"]])
    return str(root)


@pytest.fixture(scope="module")
def labelled(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("realspeech")
    root = _manifest(tmp, ["dev-a", "train-b", "train-b", "train-c"])
    out = str(tmp / "labels")
    lines = R.label_all(out, workers=1, root=root, log=lambda m: None, dev_speakers={"dev-a"})
    return root, out, lines


def test_every_prompt_gets_gold_labels_and_a_route(labelled):
    _, _, lines = labelled
    assert len(lines) == len(PROMPTS)
    for ln in lines:
        assert ln["route"] == "transcript" and ln["phones"] == ln["gold_phones"], ln["error"]
        labels = {p[0] for p in ln["phones"]}
        assert labels - {"SIL"} and all(p[1] < p[2] for p in ln["phones"])
        assert ln["phones"][-1][2] == pytest.approx(ln["duration"], abs=0.02)
    assert {ln["split"] for ln in lines} == {"realspeech_dev", "realspeech_train"}
    assert [ln["speaker"] for ln in lines if ln["split"] == "realspeech_dev"] == ["dev-a"]


def test_recognised_route_agrees_with_the_alignment(labelled):
    # the untranscribed route run where the truth is known: its animator curves scored against
    # the transcript's alignment with the kit's shape measure
    _, _, lines = labelled
    total = mm.MouthCounts()
    for ln in lines:
        assert ln["recognised_text"], ln["file"]
        x = load(ln["path"]).samples
        T = features.n_frames(len(x))
        rec = animator.animate(R.phones_of(ln["recognised_phones"]), x, 16000, n_frames=T)
        total.add(mm.measure_curves(R.phones_of(ln["gold_phones"]), rec.dense))
    s = total.scores()
    assert s["shape"] >= RECOGNISED_SHAPE_FLOOR, s
    # and it is not trivially right: silence-only labels score far lower
    x = load(lines[0]["path"]).samples
    blank = np.zeros((features.n_frames(len(x)), 31))
    assert mm.measure_curves(R.phones_of(lines[0]["gold_phones"]), blank).scores()["shape"] < 0.3


def test_labelling_resumes(labelled):
    root, out, lines = labelled
    again = R.label_all(out, workers=1, root=root, log=lambda m: None, dev_speakers={"dev-a"})
    assert again == lines


def test_realspeech_corpus_splits(labelled, tmp_path):
    _, out, _ = labelled
    corpus = str(tmp_path / "c")
    s = B.build(corpus, 0.0, seed=3, workers=1, log=lambda m: None, real_labels=out)
    assert s["complete"] and s["failures"] == 0
    ls = dataset.read_manifest(corpus)
    assert {ln["split"] for ln in ls} == {"realspeech_dev", "realspeech_train"}
    dev = [ln for ln in ls if ln["split"] == "realspeech_dev"]
    train = [ln for ln in ls if ln["split"] == "realspeech_train"]
    assert len(dev) == 1 and not dev[0]["augmentation"]
    assert len(train) == 2 * 3 and sum(1 for ln in train if ln["augmentation"]) == 3
    assert {ln["voice"] for ln in dev}.isdisjoint({ln["voice"] for ln in train})
    for u in dataset.iter_split(corpus, "realspeech_dev"):
        assert u.feats.shape[0] == u.rig.shape[0] and u.rig.max() > 0.5
    with pytest.raises(B.CorpusError, match="--hours must be positive"):
        B.make_plan(0, 0.0)


def test_degraded_copies_join_the_training_split_only(labelled, tmp_path):
    """--degraded-copies N: each real training utterance N more times, every copy noisy or band-
    limited and nothing else; the other copies and the dev split are those of a build without
    the option."""
    _, out, _ = labelled
    def utts(plan, split):       # the ids and indices number the whole plan, so they move
        return [{k: v for k, v in u.items() if k not in ("id", "index")}
                for sh in plan["shards"] if sh["split"] == split for u in sh["utts"]]
    plain, more = B.make_plan(3, 0.0, real_labels=out), B.make_plan(3, 0.0, real_labels=out, degraded_copies=2)
    assert plain == B.make_plan(3, 0.0, real_labels=out, degraded_copies=0)
    assert utts(more, "realspeech_dev") == utts(plain, "realspeech_dev")
    train, before = utts(more, "realspeech_train"), utts(plain, "realspeech_train")
    assert len(train) == 2 * len(before) == 3 * 4
    added = [u for u in train if u not in before]
    assert len(added) == 3 * 2 and all(u in train for u in before)
    for u in added:
        a = u["augmentation"]
        assert {"noise", "telephone"} & set(a)
        assert not {"tempo", "pitch_cents", "reverb", "mouth_noises", "lowpass"} & set(a)
    # bad counts and a resume with another count are one line each, before anything is written
    with pytest.raises(B.CorpusError, match="give 0 or more"):
        B.make_plan(3, 0.0, real_labels=out, degraded_copies=-1)
    with pytest.raises(B.CorpusError, match="add --real-labels"):
        B.make_plan(3, 1.0, degraded_copies=1)
    corpus = str(tmp_path / "c")
    B.build(corpus, 0.0, seed=3, workers=1, log=lambda m: None, real_labels=out, max_shards=0)
    with pytest.raises(B.CorpusError, match="--degraded-copies 0: resume it with the same count"):
        B.build(corpus, 0.0, seed=3, workers=1, log=lambda m: None, real_labels=out, degraded_copies=1)


def test_score_reports_the_kit_measures_on_the_dev_split(labelled, tmp_path, capsys):
    """`visemenet score --real-labels DIR` adds the kit's three measures of the packaged model on
    the folder's realspeech_dev utterances (here the one dev prompt), per speaker and pooled, as
    kit_scores computes them through the shipped pipeline."""
    from visemenet_core.cli import main
    from visemenet_core.training.cli import kit_scores
    _, out, _ = labelled
    corpus = tmp_path / "c"
    assert B.build(str(corpus), 0.0, seed=3, workers=1, log=lambda m: None, real_labels=out)["complete"]
    js = tmp_path / "s.json"
    assert main(["score", "--corpus", str(corpus), "--splits", "realspeech_dev", "--real-labels", out,
                 "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert "real-speech dev set, kit measures" in text and "dev-a: shape" in text
    kit = json.load(open(js))["realspeech_kit"]
    assert set(kit) == {"dev-a", "all", "all gold", "all silver"}
    assert kit["all silver"]["frames"] == 0          # every fixture line has gold truth
    direct = kit_scores(None, [out])
    assert kit["all"]["shape"] == pytest.approx(direct["all"]["shape"])
    assert 0.3 < kit["all"]["shape"] <= 1.0 and kit["all"]["frames"] > 100


def test_install_on_real_speech_ranks_by_the_dev_set(labelled, tmp_path):
    """`score --install --real-labels`: the packaged model (lips close, shapes follow the speech)
    replaces a never-on model (always at rest) and a never-on model does not replace it; the TTS
    voices guard the comparison (beats_on_real refuses a real-speech gain that costs more than
    TTS_F1_SLACK of held-out TTS F1)."""
    from test_corpus import _constant_model
    from visemenet_core import model_io
    from visemenet_core.training import cli as train_cli
    _, out, _ = labelled
    corpus = str(tmp_path / "c")
    assert B.build(corpus, 0.0, seed=3, workers=1, tiny=True, log=lambda m: None,
                   real_labels=out)["complete"]
    never = _constant_model(str(tmp_path / "never.json"), on=False)
    packaged = str(tmp_path / "packaged.json")
    assert train_cli.install_if_better(model_io.default_path(), corpus, packaged)   # a copy
    dst = str(tmp_path / "pkg" / "visemenet_default.json")
    os.makedirs(os.path.dirname(dst))
    assert train_cli.install_if_better(never, corpus, dst, real_labels=[out])       # nothing there
    assert train_cli.install_if_better(packaged, corpus, dst, real_labels=[out])
    assert model_io.load(dst).meta.get("name") != "never-on"
    assert not train_cli.install_if_better(never, corpus, dst, real_labels=[out])
    # the guard, on the two models' own measured scores
    kit_p, kit_n = train_cli.kit_scores(packaged, [out]), train_cli.kit_scores(never, [out])
    tts_p = train_cli.score_model(packaged, corpus, ("test_voices",))["test_voices"]
    assert train_cli.beats_on_real(kit_p, kit_n, tts_p, tts_p).better
    assert not train_cli.beats_on_real(kit_n, kit_p, tts_p, tts_p).better
    worse_tts = dict(tts_p, precision=tts_p["precision"] / 2)
    v = train_cli.beats_on_real(kit_p, kit_n, worse_tts, tts_p)
    assert not v.better and "TTS F1" in v.reason
    # round 24's second guard: lip closures under the degradations must hold (a never-on model
    # closes none of them, so it fails it against the packaged model, and not the other way)
    clean, changed = train_cli.kit_scores(packaged, [out]), []
    for d in train_cli.DEGRADATIONS:
        kp = train_cli.kit_scores(packaged, [out], d.apply)
        changed.append(kp != clean)
        kn = train_cli.kit_scores(never, [out], d.apply)
        assert kp["all gold"]["bilabials"] > 0 and kn["all gold"]["closure"] == 0.0
        assert train_cli.closures_hold({d.name: kp}, {d.name: kn}).better
        v = train_cli.closures_hold({d.name: kn}, {d.name: kp})
        assert not v.better and d.name in v.reason
    assert any(changed)                     # the degradation reaches what the model hears


def test_the_install_rank_weighs_both_truths_with_a_margin(labelled):
    """beats_on_real (round 31): the gold (English, forced-aligned) and silver (held-out Debian
    voice) ranks must gain in sum and neither may fall by more than REAL_MARGIN; a kit without
    silver utterances ranks on the gold alone."""
    from visemenet_core.training import cli as train_cli
    _, out, _ = labelled
    kit = train_cli.kit_scores(None, [out])
    tts = {"precision": 0.7, "recall": 0.8, "curve_diff": 0.2}
    g, m = kit["all gold"], train_cli.REAL_MARGIN

    def with_ranks(d_gold, d_silver):   # the same kit, its shape moved on each truth
        silver = dict(g, shape=g["shape"] - 0.2 + d_silver)
        return dict(kit, **{"all gold": dict(g, shape=g["shape"] + d_gold), "all silver": silver})

    base = with_ranks(0.0, 0.0)
    assert not train_cli.beats_on_real(base, base, tts, tts).better          # a tie is no win
    assert train_cli.beats_on_real(with_ranks(0.0, 0.01), base, tts, tts).better
    assert train_cli.beats_on_real(with_ranks(-m / 2, 0.01), base, tts, tts).better
    v = train_cli.beats_on_real(with_ranks(-2 * m, 0.01), base, tts, tts)
    assert not v.better and "falls more than" in v.reason and "silver" in v.reason
    assert not train_cli.beats_on_real(with_ranks(0.01, -2 * m), base, tts, tts).better
    assert not train_cli.beats_on_real(with_ranks(-m / 2, m / 4), base, tts, tts).better   # sum < 0
    # no silver truth on either side: the gold alone, any gain wins (the rule before round 31)
    assert kit["all silver"]["frames"] == 0
    up = dict(kit, **{"all gold": dict(g, shape=g["shape"] + m / 10)})
    assert train_cli.beats_on_real(up, kit, tts, tts).better
    assert not train_cli.beats_on_real(kit, up, tts, tts).better


def test_rank_noise_bootstrap_is_paired(labelled, tmp_path):
    """bench/rank_noise.py: a model against itself differs by exactly 0 in every draw (the draw
    is shared); the never-on model against the packaged one ranks lower on average."""
    from bench import rank_noise
    from test_corpus import _constant_model
    from visemenet_core import pipeline
    from visemenet_core.audio import load
    _, out, _ = labelled
    never = _constant_model(str(tmp_path / "never.json"), on=False)
    counts = {"packaged": [], "never": []}
    for ln in R.read_labels(out):
        x, phones = load(R.audio_path(ln)).samples, R.phones_of(R.truth_rows(ln))
        for name, m in (("packaged", None), ("never", never)):
            counts[name].append(mm.measure_curves(phones, pipeline.animate(x, 16000, model=m, keys=False).dense))
    same = rank_noise.paired_bootstrap(counts["packaged"], counts["packaged"], 50)
    assert np.all(same == 0.0)
    worse = rank_noise.paired_bootstrap(counts["never"], counts["packaged"], 50)
    d = rank_noise.rank(counts["never"]) - rank_noise.rank(counts["packaged"])
    assert d < 0 and worse.mean() < 0 and worse.std() > 0
    assert worse.min() <= d <= worse.max()


def test_degradations_keep_the_length_and_repeat():
    from visemenet_core.training import cli as train_cli
    x = (0.1 * np.sin(2 * np.pi * 200 * np.arange(16000) / 16000)).astype(np.float32)
    for d in train_cli.DEGRADATIONS:
        y = d.apply(x, "a.wav")
        assert y.shape == x.shape and y.dtype == np.float32 and not np.array_equal(y, x)
        assert np.array_equal(y, d.apply(x, "a.wav"))          # seeded by the file name
