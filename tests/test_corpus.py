"""The corpus builder: a tiny real build (all engines, real prompts), its format, splits,
timing alignment, determinism and resuming."""
import json
import os

import numpy as np
import pytest

from visemenet_core import features
from visemenet_core.training.corpus import build as B
from visemenet_core.training.corpus import dataset, realspeech as R, text as T, voices as V
from visemenet_core.schema import N_GROUPS, SILENCE_GROUP, VISEME_INDEX, VOWELS


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = str(tmp_path_factory.mktemp("corpus") / "tiny")
    summary = B.build(out, 0.0, seed=7, workers=2, tiny=True, log=lambda m: None)
    return out, summary


def lines_of(out):
    return dataset.read_manifest(out)


def test_tiny_build_covers_every_engine_and_split(tiny):
    out, s = tiny
    assert s["complete"] and s["failures"] == 0, s["failure_examples"]
    ls = lines_of(out)
    assert {ln["engine"] for ln in ls if ln["split"] == "train"} == {"festival", "flite", "espeak"}
    # the realspeech splits need `corpus label-real` labels (tests/test_realspeech.py builds them)
    splits = set(B.SPLITS) - set(R.SPLITS)
    assert {ln["split"] for ln in ls} == splits
    assert len({ln["language"] for ln in ls}) >= 2
    for split in splits:
        cov = s["splits"][split]["group_coverage"]
        assert set(cov) and abs(sum(cov.values()) - 1.0) < 1e-3
    assert s["licences"]
    # the CI-sized build must stay well under two minutes (it takes ~10 s on 2 cores)
    assert 0 < s["build_wall_seconds"] < 120


def test_shard_arrays_shapes_dtypes_ranges(tiny):
    out, _ = tiny
    ls = lines_of(out)
    shards = sorted({ln["shard"] for ln in ls})
    for sh in shards:
        with np.load(os.path.join(out, sh)) as z:
            f, g, rig, act, lmk = z["feats"], z["groups"], z["rig"], z["act"], z["lmk"]
            off, ids = z["utt_offsets"], z["utt_ids"]
        N = f.shape[0]
        assert f.dtype == np.float32 and f.shape == (N, 65) and np.isfinite(f).all()
        assert g.dtype == np.int8 and g.shape == (N,) and g.min() >= 0 and g.max() < N_GROUPS
        assert rig.dtype == np.float16 and rig.shape == (N, 31)
        assert rig.min() >= 0 and rig.max() <= 1 and rig.max() > 0.3
        assert act.dtype == np.uint8 and act.shape == (N, 29) and set(np.unique(act)) <= {0, 1}
        assert lmk.dtype == np.float16 and lmk.shape == (N, 76) and np.isfinite(lmk).all()
        assert np.abs(lmk).max() > 0
        assert off.dtype == np.int64 and off[0] == 0 and off[-1] == N and len(ids) == len(off) - 1
        mine = [ln for ln in ls if ln["shard"] == sh]
        assert [ln["id"] for ln in mine] == list(ids)
        for i, ln in enumerate(mine):
            assert ln["offset"] == off[i] and ln["n_frames"] == off[i + 1] - off[i]
            # frame count follows features.n_frames of the audio length
            assert ln["n_frames"] == features.n_frames(int(round(ln["duration"] * 16000)))
            for key in ("engine", "voice", "variant", "language", "text", "text_source",
                        "augmentation", "rate_factor", "pitch", "duration", "split"):
                assert key in ln


def test_phone_timings_line_up_with_audio(tiny):
    """Frame log-energy (feature 0) of vowel frames must exceed that of silence frames by far
    in every utterance recorded without added noise or reverb."""
    out, _ = tiny
    man = {ln["id"]: ln for ln in lines_of(out)}
    vowels = [VISEME_INDEX[v] for v in VOWELS]
    checked = 0
    for split in B.SPLITS:
        for u in dataset.iter_split(out, split):
            aug = man[u.utt_id]["augmentation"]
            if "noise" in aug or "reverb" in aug:
                continue
            e = u.feats[:, 0]
            g = u.groups.astype(int)
            sil = e[g == SILENCE_GROUP]
            vow = e[np.isin(g, vowels)]
            if len(sil) < 5 or len(vow) < 5:
                continue
            # log energy is natural-log power: 3.45 nats = 15 dB
            assert np.median(vow) - np.median(sil) > 3.45, (u.utt_id, np.median(vow), np.median(sil))
            checked += 1
    assert checked >= 10


def test_splits_are_disjoint(tiny):
    out, _ = tiny
    ls = lines_of(out)
    held = {v.name for v in V.test_voices()}
    name = lambda ln: f"{ln['engine']}:{ln['voice']}{'+' + ln['variant'] if ln['variant'] else ''}"
    for ln in ls:
        if ln["split"] in ("train", "test_texts"):
            assert name(ln) not in held
            assert T.is_held_out_text(ln["text"]) == (ln["split"] == "test_texts")
        if ln["split"] == "test_voices":
            assert name(ln) in held
    dev = {ln["prompt"] for ln in ls if ln["split"] == "real_dev"}
    train = {ln["prompt"] for ln in ls if ln["split"] == "real_train"}
    assert dev and train and not dev & train
    # the full plan holds out voices of festival, flite and espeak
    assert {v.engine for v in V.test_voices()} == {"festival", "flite", "espeak"}
    assert not {v.name for v in V.train_voices()} & held


def test_same_seed_same_corpus_and_resume(tiny, tmp_path):
    out, _ = tiny
    other = str(tmp_path / "again")
    B.build(other, 0.0, seed=7, workers=1, tiny=True, log=lambda m: None)
    a, b = lines_of(out), lines_of(other)
    assert a == b
    for sh in sorted({ln["shard"] for ln in a}):
        with np.load(os.path.join(out, sh)) as za, np.load(os.path.join(other, sh)) as zb:
            for k in za.files:
                assert np.array_equal(za[k], zb[k]), (sh, k)
    # resume: a lost shard is rebuilt, identical; the others are left alone
    victim = os.path.join(other, a[0]["shard"])
    keep = os.path.join(other, a[-1]["shard"])
    mtime = os.path.getmtime(keep)
    os.remove(victim)
    B.build(other, 0.0, seed=7, workers=1, tiny=True, log=lambda m: None)
    assert lines_of(other) == a
    assert os.path.getmtime(keep) == mtime or a[0]["shard"] == a[-1]["shard"]
    with np.load(os.path.join(out, a[0]["shard"])) as za, np.load(victim) as zb:
        assert np.array_equal(za["rig"], zb["rig"]) and np.array_equal(za["feats"], zb["feats"])
    # a different seed is refused in the same folder, and plans differently
    with pytest.raises(B.CorpusError, match="seed 7"):
        B.build(other, 0.0, seed=8, workers=1, tiny=True, log=lambda m: None)
    p7, p8 = B.make_plan(7, 0.0, tiny=True), B.make_plan(8, 0.0, tiny=True)
    assert [u["text"] for s in p7["shards"] for u in s["utts"]] != \
           [u["text"] for s in p8["shards"] for u in s["utts"]]


def test_full_plan_meets_the_issue(tmp_path):
    p = B.make_plan(0, 10.0)
    utts = [u for s in p["shards"] for u in s["utts"]]
    train = [u for u in utts if u["split"] == "train"]
    configs = {(u["engine"], u["voice"], u["variant"]) for u in train}
    assert len(configs) >= 30
    assert len({u["language"] for u in train} - {"en"}) >= 4
    assert sum(u["est_s"] for u in train) >= 10 * 3600
    assert {u["engine"] for u in utts if u["split"] == "test_voices"} == {"festival", "flite", "espeak"}
    # every augmentation kind occurs, and each is recorded per utterance
    kinds = {k for u in train for k in u["augmentation"]}
    assert {"tempo", "pitch_cents", "gain", "reverb", "noise", "telephone", "floor_dbfs"} <= kinds
    assert {u["augmentation"]["gain"]["kind"] for u in train} == {"quiet", "normal", "loud"}


def test_voice_groups_make_an_add_on_corpus(tmp_path):
    """--voice-groups festival_it: the Italian festival voices alone, no asterisk prompts; the
    default plan leaves them out; a resume with other groups is refused."""
    p = B.make_plan(0, 0.5, voice_groups=("festival_it",))
    utts = [u for s in p["shards"] for u in s["utts"]]
    assert {(u["engine"], u["voice"], u["language"]) for u in utts} == \
        {("festival", "lp_diphone", "it"), ("festival", "pc_diphone", "it")}
    assert {u["split"] for u in utts} == {"train", "test_texts"}
    assert 0.5 * 3600 <= sum(u["est_s"] for u in utts if u["split"] == "train") < 0.6 * 3600
    assert p["voice_groups"] == ["festival_it"]
    full = B.make_plan(0, 1.0)
    assert full["voice_groups"] == list(V.DEFAULT_GROUPS)
    assert not {u["voice"] for s in full["shards"] for u in s["utts"]} & set(V.FESTIVAL_IT_TRAIN)
    out = str(tmp_path / "it")
    s = B.build(out, 0.0, seed=3, workers=1, tiny=True, log=lambda m: None,
                voice_groups=("festival_it",))
    assert s["complete"] and s["failures"] == 0
    assert {ln["voice"] for ln in lines_of(out)} == set(V.FESTIVAL_IT_TRAIN)
    with pytest.raises(B.CorpusError, match="--voice-groups festival_it"):
        B.build(out, 0.0, seed=3, workers=1, tiny=True, log=lambda m: None)
    with pytest.raises(B.CorpusError, match="festival_xx"):
        B.make_plan(0, 1.0, voice_groups=("festival_xx",))
    # a set, whatever the order or repeats: the default groups reordered are the default build
    again = B.make_plan(0, 1.0, voice_groups=tuple(reversed(V.DEFAULT_GROUPS)) + ("flite",))
    assert again["shards"] == full["shards"] and again["voice_groups"] == list(V.DEFAULT_GROUPS)


def test_a_plan_from_before_voice_groups_resumes_as_the_default(tiny):
    """plan.json written before --voice-groups existed has no such key: it is the default build,
    resumes without the option and is refused with another set."""
    out, _ = tiny
    path = os.path.join(out, "plan.json")
    plan = json.load(open(path))
    del plan["voice_groups"]
    with open(path, "w") as f:
        json.dump(plan, f)
    assert B.build(out, 0.0, seed=7, workers=1, tiny=True, log=lambda m: None)["complete"]
    with pytest.raises(B.CorpusError, match="leave --voice-groups out"):
        B.build(out, 0.0, seed=7, workers=1, tiny=True, log=lambda m: None,
                voice_groups=("festival_it",))


def test_bad_options_are_errors(tmp_path):
    with pytest.raises(B.CorpusError, match="--hours"):
        B.make_plan(0, 0.0)
    with pytest.raises(FileNotFoundError, match="manifest"):
        dataset.read_manifest(str(tmp_path))
    with pytest.raises(ValueError, match="unknown split"):
        dataset.read_manifest(str(tmp_path), "nope")


def test_score_and_install_only_when_better(tiny, tmp_path):
    """`visemenet score` scores a model file on corpus splits through the numpy engine; install
    copies a model only when it beats the installed one on the same corpus's held-out voices."""
    import torch                  # a test dependency: never skipped
    from visemenet_core import cli, model_io
    from visemenet_core.training import cli as train_cli, train
    from visemenet_core.nets import NetConfig, VisemeNet
    out, _ = tiny
    feats = np.concatenate([u.feats for u in dataset.iter_split(out, "train")])
    mean, std = train.norm_stats(feats)
    cfg = NetConfig(hidden=16, viseme_hidden=8, fc=8, layers=1, viseme_layers=1)
    paths = []
    for seed in (0, 1):
        torch.manual_seed(seed)
        p = str(tmp_path / f"m{seed}.json")
        train.save_model(VisemeNet(cfg).eval(), p, np.full(29, 0.5), mean, std, {"name": f"m{seed}"})
        paths.append(p)
    res = train_cli.score_model(paths[0], out, ("test_voices",))
    assert set(res) == {"test_voices"}
    with pytest.raises(ValueError, match="unknown split 'no_such_split'"):
        train_cli.score_model(paths[0], out, ("no_such_split",))
    e = res["test_voices"]
    assert e["utterances"] == len(dataset.read_manifest(out, "test_voices")) > 0
    assert 0 <= e["precision"] <= 1 and 0 <= e["recall"] <= 1 and e["frames"] > 0
    dst = str(tmp_path / "installed" / "visemenet_default.json")
    os.makedirs(os.path.dirname(dst))
    assert train_cli.install_if_better(paths[0], out, dst)          # nothing installed yet
    assert model_io.load(dst).meta["evaluation"]["test_voices"]["utterances"] == e["utterances"]
    assert not train_cli.install_if_better(paths[0], out, dst)      # not better than itself
    j = str(tmp_path / "scores.json")
    assert cli.main(["score", paths[1], "--corpus", out, "--splits", "test_voices", "--json", j]) == 0
    assert set(json.load(open(j))) == {"test_voices"}


def test_training_evaluation_scores_what_ships(tiny, tmp_path):
    """The training run's own evaluation (evaluate_split: torch, on raw features it normalises
    itself) gives the numbers `visemenet score` gives the saved model file (numpy engine, chunked),
    with running CMN and the pause gate reading the raw level."""
    import torch
    from visemenet_core.training import cli as train_cli, train
    from visemenet_core.nets import NetConfig, VisemeNet
    out, _ = tiny
    feats = np.concatenate([u.feats for u in dataset.iter_split(out, "train")])
    mean, std = train.norm_stats(feats)
    torch.manual_seed(3)
    model = train.round_to_fp16_(VisemeNet(NetConfig(hidden=16, viseme_hidden=8, fc=8, layers=1,
                                                     viseme_layers=1)).eval())
    thr = np.full(29, 0.5)
    p = str(tmp_path / "m.json")
    train.save_model(model, p, thr, mean, std, {"name": "m"}, feature_norm="running_cmn")
    shipped = train_cli.score_model(p, out, ("test_voices",))["test_voices"]
    utts = train_cli.load_utterances(out, ("test_voices",))
    own = train_cli.evaluate_split(model, utts, thr, mean, std, "running_cmn")
    for k in ("precision", "recall", "curve_difference"):
        assert abs(own[k] - shipped[k]) < 1e-4, (k, own[k], shipped[k])    # to the frame
    unnormalised = train_cli.evaluate_split(model, utts, thr, mean, std, "global")
    # without the CMN the same model scores otherwise (a few frames of a random network's ~0.5
    # activations cross the threshold): the check above sees the normalisation
    assert max(abs(unnormalised[k] - shipped[k]) for k in ("precision", "recall")) > 3e-4


def _constant_model(path, on: bool):
    """The committed tiny test model with its activation and value decoders made constant: every
    control always on at full value (on=True), or never on."""
    from visemenet_core import model_io
    m = model_io.load(os.path.join(os.path.dirname(__file__), "fixtures", "tiny_model.json"))
    w = dict(m.weights)
    for dec, bias in (("act_dec", 20.0 if on else -20.0), ("val_dec", 5.0)):
        w[f"{dec}.2.weight"] = np.zeros_like(w[f"{dec}.2.weight"])
        w[f"{dec}.2.bias"] = np.full_like(w[f"{dec}.2.bias"], bias)
    model_io.save(path, w, m.config, np.full(29, 0.5), m.norm_mean, m.norm_std,
                  {"name": "always-on" if on else "never-on"})
    return path


def test_better_model_replaces_the_installed_one(tiny, tmp_path):
    """install_if_better: a model that beats the installed one on test_voices replaces it (json
    and npz); a worse one then leaves it. Worked by hand: a model whose every control is always
    on at full value has recall 1 (it predicts every true activation); one never on has recall 0."""
    from visemenet_core import model_io
    from visemenet_core.training import cli as train_cli
    out, _ = tiny
    never = _constant_model(str(tmp_path / "never.json"), on=False)
    always = _constant_model(str(tmp_path / "always.json"), on=True)
    s_never = train_cli.score_model(never, out, ("test_voices",))["test_voices"]
    s_always = train_cli.score_model(always, out, ("test_voices",))["test_voices"]
    assert s_never["recall"] == 0.0
    assert s_always["recall"] == 1.0 and 0 < s_always["precision"] < 1
    dst = str(tmp_path / "pkg" / "visemenet_default.json")
    os.makedirs(os.path.dirname(dst))
    assert train_cli.install_if_better(never, out, dst)             # nothing installed yet
    assert model_io.load(dst).meta["name"] == "never-on"
    assert train_cli.install_if_better(always, out, dst)            # better: replaces it
    got = model_io.load(dst)
    assert got.meta["name"] == "always-on"
    assert open(os.path.splitext(dst)[0] + ".npz", "rb").read() == open(tmp_path / "always.npz", "rb").read()
    assert got.meta["evaluation"]["test_voices"]["recall"] == 1.0
    assert not train_cli.install_if_better(never, out, dst)         # worse: the better one stays
    assert model_io.load(dst).meta["name"] == "always-on"


def test_train_pairs_each_stacked_utterance_with_its_own_manifest_line(tiny):
    """train --distil-clean reads every stacked utterance's manifest line (its recording and
    augmentation, training/clean_twins) per corpus, in the stack's order, from a real build:
    the lines follow the shards' order, not the manifest's (tests/test_clean_twins.py: ids that
    repeat across corpora)."""
    from visemenet_core.training import cli as train_cli
    out, _ = tiny
    utts = train_cli.load_utterances(out, train_cli.TRAIN_SPLITS)
    lines = train_cli._manifest_lines([(out, utts), (out, utts[:2])])
    assert [ln["id"] for ln in lines] == [u.utt_id for u in utts] + [u.utt_id for u in utts[:2]]
    assert all(ln["n_frames"] == len(u.feats) for ln, u in zip(lines, utts + utts[:2]))
