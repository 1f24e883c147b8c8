"""`visemenet train`: corpus -> trained model files (+ evaluation on the held-out splits).

    visemenet train --corpus corpus/full --run runs/main --minutes 40
Steps: load the training splits (TRAIN_SPLITS: TTS, asterisk and realspeech); hold out 10% of its utterances (by id hash) for
the activation thresholds; normalise features with the training statistics; pre-train, then joint
training (train.py); grid-search thresholds on the hold-out; score the test splits; write
RUN/model.json + RUN/model.npz. `--install` copies the model into the package when it beats the
packaged one on the held-out voices split (F1 of activations, then curve difference).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import time
from dataclasses import asdict, replace
from typing import Any, Dict, Iterator, List, NamedTuple, Optional, Sequence

import numpy as np

from ..channel_norm import FEATURE_NORMS

EVAL_SPLITS = ("test_voices", "test_texts", "real_dev", "realspeech_dev")
TRAIN_SPLITS = ("train", "real_train", "realspeech_train")


def add_parser(sub) -> None:
    p = sub.add_parser("train", help="train the network on a corpus (torch)")
    p.add_argument("--corpus", required=True, help="corpus folder (visemenet corpus build)")
    p.add_argument("--extra-corpus", action="append", default=[], metavar="DIR",
                   help="another corpus folder whose splits join --corpus's (e.g. a realspeech-only "
                        "build: corpus build --hours 0 --real-labels ...); repeatable")
    p.add_argument("--run", required=True, help="run folder: log, checkpoint, model files")
    p.add_argument("--pretrain-steps", type=int, default=1500)
    p.add_argument("--joint-steps", type=int, default=3000)
    p.add_argument("--minutes", type=float, default=1e9, help="wall-clock budget")
    p.add_argument("--seed", type=int, default=0,
                   help="seed of the crops, their warps and a fresh network's weights: a second run "
                        "of one set-up with another seed measures the spread between runs")
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--crop", type=int, default=200)
    p.add_argument("--lr", type=float, default=1e-3)
    p.add_argument("--hidden", type=int, default=256)
    p.add_argument("--viseme-hidden", type=int, default=256)
    p.add_argument("--layers", type=int, default=3)
    p.add_argument("--viseme-layers", type=int, default=None,
                   help="LSTM layers per viseme stack (default 3; with --init, the model's). With "
                        "--init and another count (e.g. 1, a student): the model's weights that "
                        "fit carry over (nets.warm_start), the others start fresh")
    p.add_argument("--cell", choices=("lstm", "gru", "mlp"), default="lstm")
    p.add_argument("--fc", type=int, default=256, help="decoder hidden width")
    p.add_argument("--forget-bias", type=float, default=None, help="LSTM forget-gate bias at init")
    p.add_argument("--viseme-inputs", default="zqx", help="ablations: zqx (full), x, zx, qx")
    p.add_argument("--context", type=int, nargs=2, default=(12, 11), metavar=("BEFORE", "AFTER"))
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--max-utts", type=int, default=0, help="cap training utterances (0 = all)")
    p.add_argument("--init", default=None, metavar="MODEL.json",
                   help="warm start: weights, config and feature normalisation from a model file "
                        "(e.g. the packaged one); use with --pretrain-steps 0 to train jointly only")
    p.add_argument("--teacher", default=None, metavar="MODEL.json",
                   help="distil: in the joint phase this model's outputs on each batch are soft "
                        "targets too (e.g. the packaged model, for a student made from it with "
                        "--init and --viseme-layers 1); it must normalise its inputs as the "
                        "trained model does")
    p.add_argument("--distil-weight", type=float, default=None, metavar="W",
                   help="weight of the teacher's targets against the corpus's (with --teacher; "
                        "default 1)")
    p.add_argument("--distil-dtw", type=float, default=1.0, metavar="F",
                   help="factor on the teacher's weight at the frames labelled by the espeak_dtw "
                        "route (the Debian voices in other languages, which the teacher shows "
                        "poorly; 0: their own targets only; default 1)")
    p.add_argument("--distil-language", action="append", default=[], metavar="LANG=F",
                   help="factor on the teacher's weight at the frames of the utterances whose "
                        "manifest language is LANG, relative to the batch's other frames (e.g. "
                        "it=0: a language the teacher was not taught learns its own targets "
                        "only; repeatable; times --distil-dtw)")
    p.add_argument("--distil-rounded", type=float, default=1.0, metavar="F",
                   help="factor on the teacher's weight at the frames labelled with a rounded "
                        "mouth (Oh, Uh, U, Eu, WA_PEDAL), where the teacher often shows an "
                        "unrounded vowel on real voices (0: the labels' rounding only; default 1)")
    p.add_argument("--distil-clean", action="store_true",
                   help="the teacher hears each augmented utterance's clean copy (the same "
                        "recording and length, unaugmented, in any of the corpora) while the "
                        "student hears the augmented one: the student learns what the teacher "
                        "shows on the clean recording (with --teacher; not with --tempo)")
    p.add_argument("--warp", type=float, default=0.0,
                   help="voicewarp: each crop's spectral envelope stretched by a random factor in "
                        "[1-W, 1+W] (vocal-tract-length variation; e.g. 0.12)")
    p.add_argument("--tilt", type=float, default=0.0,
                   help="voicewarp: random spectral tilt and gain up to this many log units")
    p.add_argument("--tempo", type=float, default=0.0,
                   help="tempo perturbation: each crop spoken at a rate drawn in [1/(1+T), 1+T] "
                        "(frames resampled, targets follow; e.g. 0.25)")
    p.add_argument("--time-mask", type=int, default=0, metavar="FRAMES",
                   help="mask up to this many consecutive frames of each crop to the mean, "
                        "targets kept (the context must fill them in; e.g. 10)")
    p.add_argument("--closure-weight", type=float, default=1.0,
                   help="weight of active lip-closure frames (MBP, lips_MMM) in the activation "
                        "loss (e.g. 3: a missed closure costs 3x)")
    # train.CLOSURE_FRAMES (train imports torch; the parser must not: tests/test_train_losses.py
    # checks that the two agree)
    p.add_argument("--closure-frames", choices=("active", "bilabial"), default="active",
                   help="which active lip-closure frames --closure-weight weighs: active (every "
                        "frame a closure control is on, the co-articulated vowels beside an M "
                        "included) or bilabial (the M/B/P phone frames only: on a voice the "
                        "network is unsure of, the co-articulated frames' weight pulls MBP up on "
                        "every vowel and stop; docs/model.md round 22)")
    p.add_argument("--confuser-weight", type=float, default=1.0,
                   help="activation-loss weight of the lip-closure controls' inactive frames on "
                        "N/T/D/L, TH/DH and F/V (where real voices get false closures)")
    p.add_argument("--silver-negatives", type=float, default=1.0, metavar="W",
                   help="activation-loss weight of the lip-closure controls' inactive frames in "
                        "utterances labelled from recognised words (route 'recognised', which "
                        "misses about a quarter of the bilabials: docs/corpus.md); 0 ignores them")
    p.add_argument("--group-closure-weight", type=float, default=1.0, metavar="G",
                   help="weight of the M/B/P frames in the phoneme-group loss (the lip-closure "
                        "event needs the group stage's MBP posterior; e.g. 3)")
    p.add_argument("--rounding-weight", type=float, default=1.0, metavar="R",
                   help="weight of the rounded mouths (Oh, Uh, U, Eu, WA_PEDAL: the E/F mouths) in "
                        "the phoneme-group loss and of their controls' active frames in the "
                        "activation loss (held-out voices lose the rounding of OW and UW; e.g. 2)")
    p.add_argument("--feature-norm", choices=tuple(FEATURE_NORMS), default=None,
                   help="speaker/channel normalisation of the inputs (default: the --init model's, "
                        "else global): " + "; ".join(f"{k}: {v}" for k, v in FEATURE_NORMS.items()))
    p.add_argument("--new-unit-lr", type=float, default=1.0, metavar="K",
                   help="with --init a model made by `visemenet widen`: its new units' weights "
                        "step K times as far as the others (e.g. 10: they learn at a fresh "
                        "network's rate while the model's own weights continue at --lr)")
    p.add_argument("--install", action="store_true", help="copy into the package if it beats it")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("score", help="score a model file on corpus splits (numpy engine, as shipped)")
    p.add_argument("model", nargs="?", default=None, help="model .json (default: the packaged one)")
    p.add_argument("--corpus", required=True)
    p.add_argument("--splits", nargs="+", default=list(EVAL_SPLITS))
    p.add_argument("--json", dest="json_out", help="write the scores (with per-control rows) here")
    p.add_argument("--real-labels", action="append", default=None, metavar="DIR",
                   help="a label-real folder (repeatable, e.g. corpus/realspeech and "
                        "corpus/realspeech_debian) whose realspeech_dev utterances are scored with "
                        "the real-speech kit's measures too")
    p.add_argument("--install", action="store_true",
                   help="copy the model into the package if it beats the packaged one here: on "
                        "the held-out TTS voices, or with --real-labels on the real-speech dev "
                        "set (gold truth; the TTS voices' F1 may fall at most "
                        f"{TTS_F1_SLACK}, and its lip closures under each of "
                        f"{', '.join(d.name for d in DEGRADATIONS)} at most {ROBUST_SLACK} "
                        "bilabial fewer)")
    p.set_defaults(func=cmd_score)


def _holdout(uid: str) -> bool:
    return int(hashlib.md5(uid.encode()).hexdigest(), 16) % 10 == 0


def load_utterances(corpus, splits) -> List[tuple]:
    """Utterances of the splits of one corpus folder or a list of them (missing splits: none)."""
    from .corpus.dataset import load_split
    out = []
    for c in ([corpus] if isinstance(corpus, str) else corpus):
        for s in splits:
            try:
                out += list(load_split(c, s))
            except (KeyError, FileNotFoundError):
                pass
    return out


def _ids_by(corpora, keys: Sequence[str]) -> Dict[str, Dict[str, List[str]]]:
    """{key: {manifest value of key: ids of its utterances}}, the manifests read once (lines
    without the key left out). "text_source" gives the label routes (e.g. "recognised":
    recognised words, not a transcript; "espeak_dtw": the other-language voices), "language" the
    languages."""
    from .corpus.dataset import read_manifest
    out: Dict[str, Dict[str, List[str]]] = {k: {} for k in keys}
    for c in corpora:
        for ln in read_manifest(c):
            for k in keys:
                if ln.get(k):
                    out[k].setdefault(ln[k], []).append(ln["id"])
    return out


def _manifest_lines(per_corpus) -> List[Dict]:
    """[(corpus folder, its utterances), ...] -> each utterance's manifest line, in that order."""
    from .corpus.dataset import read_manifest
    out = []
    for c, us in per_corpus:
        by_id = {ln["id"]: ln for ln in read_manifest(c)}
        out += [by_id[u.utt_id] for u in us]
    return out


def parse_distil_languages(specs: Sequence[str]) -> Dict[str, float]:
    """["it=0", "fr=0.5"] -> {"it": 0.0, "fr": 0.5} (--distil-language); ValueError naming the
    spec that is not LANG=F with F >= 0."""
    out: Dict[str, float] = {}
    for spec in specs:
        lang, sep, f = spec.partition("=")
        try:
            factor = float(f)
        except ValueError:
            factor = -1.0
        if not sep or not lang or not 0 <= factor < math.inf:
            raise ValueError(f"--distil-language {spec!r}: give LANG=F, a manifest language and a "
                             f"factor of 0 or more (e.g. it=0)")
        if lang in out:
            raise ValueError(f"--distil-language {lang} is given twice: give each language once")
        out[lang] = factor
    return out


def _scores(run, utts, thresholds, closures=None) -> Dict:
    """Paper measures over utterances with raw features (the pause gate reads their log energy);
    run(feats) -> outputs with "a" as probabilities; closures: the model's
    postprocess.ClosureSettings (None: the defaults, as a freshly trained model has)."""
    from .. import evaluate, features, postprocess
    total, n = evaluate.Counts(), 0
    for feats, groups, rig, act, lmk, uid in utts:
        out = run(feats)
        dense = postprocess.to_dense(out, thresholds, closures or postprocess.DEFAULT_CLOSURES,
                                     level=features.level(feats))
        total.add(evaluate.counts(dense, rig.astype(np.float32), true_active=act,
                                  pred_groups=out["z"].argmax(1), true_groups=groups))
        n += 1
    s = evaluate.scores(total)
    return {"precision": s.precision, "recall": s.recall, "curve_difference": s.curve_difference,
            "group_accuracy": s.group_accuracy, "frames": s.frames, "utterances": n,
            "per_control": s.per_control}


def evaluate_split(model, utts, thresholds, mean, std, feature_norm: str) -> Dict:
    """Paper measures of the torch model + post-processing on a list of utterances with raw
    features, channel-normalised here as inference does (feature_norm)."""
    from .train import channel_normalise, predict

    def run(feats):
        out = predict(model, (channel_normalise(feats, feature_norm, mean) - mean) / std)
        out["a"] = 1 / (1 + np.exp(-out["a"]))
        return out
    return _scores(run, utts, thresholds)


def score_model(model_json: Optional[str], corpus: str, splits=EVAL_SPLITS) -> Dict:
    """Paper measures of a model file on corpus splits, through what ships: the numpy engine
    (chunked) and the current post-processing. Both models of an --install comparison are scored
    this way, on the same corpus."""
    from .. import model_io
    from .corpus.dataset import iter_split, read_manifest
    from ..engine import Engine
    eng = Engine(model_io.load(model_json))
    res = {}
    for split in splits:
        if not read_manifest(corpus, split):      # unknown split names raise ValueError
            continue                              # a split this corpus does not have
        res[split] = _scores(lambda f: eng.run(f, outputs=("z", "a", "v", "j")),
                             iter_split(corpus, split), eng.model.thresholds, eng.model.closures)
    return res


class DevUtterance(NamedTuple):
    """One realspeech_dev utterance scored by the kit's measures (what dev_counts yields)."""
    line: Dict            # its label line (realspeech.read_labels; `gold_phones` set: gold truth)
    counts: Any           # mouth_measures.MouthCounts of the model's curves against its truth


def dev_counts(model_json: Optional[str], label_dirs, degrade=None) -> Iterator[DevUtterance]:
    """The realspeech_dev utterances with truth (realspeech.truth_rows) of label-real folders, in
    file order, each run through what ships (pipeline.animate: numpy engine + post-processing,
    model_json or the packaged model) and counted against its truth (mouth_measures). degrade:
    optional Degradation.apply, (16 kHz float32 samples, the line's file name) -> samples, run on
    each utterance first. kit_scores pools these; bench/rank_noise.py resamples them."""
    from .. import mouth_measures as mm, pipeline
    from ..audio import SAMPLE_RATE, load
    from .corpus import realspeech
    for d in label_dirs:
        for ln in realspeech.read_labels(d, "realspeech_dev"):
            rows = realspeech.truth_rows(ln)
            if not rows:
                continue
            x = load(realspeech.audio_path(ln)).samples
            if degrade is not None:
                x = degrade(x, ln["file"])
            anim = pipeline.animate(x, SAMPLE_RATE, model=model_json, keys=False)
            yield DevUtterance(ln, mm.measure_curves(realspeech.phones_of(rows), anim.dense))


def kit_scores(model_json: Optional[str], label_dirs, degrade=None) -> Dict:
    """The real-speech kit's measures (mouth_measures: shape, lip closure, false closures, rest)
    of a model file on the realspeech_dev utterances of label-real folders (dev_counts; degrade as
    there), per speaker and pooled ("all"; "all gold": the utterances with gold,
    transcript-aligned truth; "all silver": the others, whose truth is their label route's own,
    e.g. the held-out Debian voice's espeak_dtw labels)."""
    from .. import mouth_measures as mm
    per: Dict[str, mm.MouthCounts] = {}
    gold, silver = mm.MouthCounts(), mm.MouthCounts()
    for u in dev_counts(model_json, label_dirs, degrade):
        per.setdefault(u.line["speaker"], mm.MouthCounts()).add(u.counts)
        (gold if u.line.get("gold_phones") else silver).add(u.counts)
    allc = mm.MouthCounts()
    for c in per.values():
        allc.add(c)
    out = {s: c.scores() for s, c in sorted(per.items())}
    out["all"], out["all gold"], out["all silver"] = allc.scores(), gold.scores(), silver.scores()
    return out


def _kit_line(name: str, s: Dict) -> str:
    f = lambda k: "-" if s.get(k) is None else f"{s[k]:.3f}"
    return (f"  {name}: shape {f('shape')} lip closure {f('closure')} false closures "
            f"{f('false_closure')} rest {f('rest')}")


def cmd_score(args) -> int:
    res = score_model(args.model, args.corpus, args.splits)
    if not res:
        raise ValueError(f"{args.corpus}: none of the splits {', '.join(args.splits)} found")
    for k, v in res.items():
        print(f"{k}: precision {v['precision']:.3f} recall {v['recall']:.3f} "
              f"curve diff {v['curve_difference']:.3f} group acc {v['group_accuracy']:.3f} "
              f"({v['utterances']} utterances)")
    dirs = args.real_labels or []
    if dirs:
        kit = kit_scores(args.model, dirs)
        print(f"real-speech dev set, kit measures ({', '.join(dirs)}):")
        for name, s in kit.items():
            print(_kit_line(name, s))
        res["realspeech_kit"] = kit
    if args.json_out:
        with open(args.json_out, "w") as f:
            json.dump(res, f, indent=1, default=float)
    if args.install:
        if not args.model:
            raise ValueError("--install needs the model file to install")
        install_if_better(args.model, args.corpus, new_scores=res.get("test_voices"),
                          real_labels=dirs or None, new_kit=res.get("realspeech_kit"))
    return 0


def _teacher(t, path: str, feature_norm: str, mean: np.ndarray, std: np.ndarray):
    """The --teacher model file `t` (model_io.load of `path`) as a torch network. It is fed the
    trained model's normalised inputs, so its own normalisation must be the same."""
    from ..nets import from_model
    if t.feature_norm != feature_norm:
        raise ValueError(f"{path}: this teacher's feature normalisation is {t.feature_norm!r}, the "
                         f"trained model's {feature_norm!r}; give --feature-norm {t.feature_norm}")
    if not (np.allclose(t.norm_mean, mean) and np.allclose(t.norm_std, std)):
        raise ValueError(f"{path}: this teacher's input statistics differ from the trained "
                         f"model's; warm-start the student from it (--init {path})")
    return from_model(t)


def _file_sha256(path: str) -> str:
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def _copied(u):
    """The utterance with its arrays copied out of the shard they view."""
    from .corpus.dataset import ARRAYS
    return u._replace(**{k: np.array(getattr(u, k)) for k in ARRAYS})


def cmd_train(args) -> int:
    import torch
    from .. import model_io
    from ..nets import NetConfig
    from . import clean_twins
    from .train import (TrainConfig, channel_normalised, distil_factors, grid_thresholds,
                        norm_stats, predict, save_model, stack_utterances, train)
    if args.distil_weight is not None and (not args.teacher or args.distil_weight <= 0):
        raise ValueError("--distil-weight needs --teacher MODEL.json and a weight above 0")
    if args.distil_dtw != 1.0 and (not args.teacher or not 0 <= args.distil_dtw < math.inf):
        raise ValueError("--distil-dtw needs --teacher MODEL.json and a factor of 0 or more")
    if args.distil_rounded != 1.0 and (not args.teacher or not 0 <= args.distil_rounded < math.inf):
        raise ValueError("--distil-rounded needs --teacher MODEL.json and a factor of 0 or more")
    if args.distil_clean and not args.teacher:
        raise ValueError("--distil-clean needs --teacher MODEL.json")
    if args.distil_clean and args.tempo:
        raise ValueError("--distil-clean and --tempo do not go together (a tempo crop's frames lie "
                         "between the clean twin's): drop one of them")
    distil_languages = parse_distil_languages(args.distil_language)
    if distil_languages and not args.teacher:
        raise ValueError("--distil-language needs --teacher MODEL.json")
    # a bad teacher fails now, not after the corpus loads
    teacher_file = model_io.load(args.teacher) if args.teacher else None
    init = None
    if args.new_unit_lr != 1.0:
        if not (args.new_unit_lr > 0 and math.isfinite(args.new_unit_lr)):
            raise ValueError(f"--new-unit-lr {args.new_unit_lr}: give a factor above 0, e.g. 10")
        init = model_io.load(args.init) if args.init else None     # loaded once, used below
        widened = init.meta.get("widened_from") if init else None
        if not widened or "widths_before" not in widened:
            raise ValueError(f"--new-unit-lr needs --init a model made by `visemenet widen` "
                             f"({args.init or 'no --init given'}: no widened_from record)")
        if args.viseme_layers not in (None, init.config["viseme_layers"]):
            raise ValueError(f"--new-unit-lr and --viseme-layers {args.viseme_layers} do not go "
                             f"together: the new units are {args.init}'s, at its "
                             f"{init.config['viseme_layers']} viseme layers; drop one of them")
    os.makedirs(args.run, exist_ok=True)
    t0 = time.time()
    corpora = [args.corpus] + list(args.extra_corpus)
    # per corpus, so each utterance keeps its manifest line (ids repeat across corpora)
    per_corpus = [(c, load_utterances(c, TRAIN_SPLITS)) for c in corpora]
    utts = [u for _, us in per_corpus for u in us]
    if not utts:
        raise ValueError(f"{args.corpus}: no training utterances found")
    lines = _manifest_lines(per_corpus) if args.distil_clean else None
    del per_corpus      # views into whole shards: kept, they would outlive `del utts` below
    if args.max_utts:
        utts = utts[:args.max_utts]
        lines = lines[:args.max_utts] if lines else lines
    init_model = None
    if args.init:
        # the warm start keeps the model's own normalisation: its first layer was fitted to it
        from ..nets import from_model, warm_start
        if init is None:                 # not loaded yet for the --new-unit-lr checks
            init = model_io.load(args.init)
        init_model = from_model(init)
        if args.viseme_layers not in (None, init_model.cfg.viseme_layers):
            init_model, fresh = warm_start(init, replace(init_model.cfg, viseme_layers=args.viseme_layers))
            print(f"warm start from {args.init} with {args.viseme_layers} viseme layers; "
                  f"fresh: {', '.join(fresh) or 'none'}", flush=True)
    new_units = None
    if args.new_unit_lr != 1.0:
        from .widen import new_unit_masks
        new_units = new_unit_masks({k: tuple(v.shape) for k, v in init_model.state_dict().items()},
                                   init.config, init.meta["widened_from"])
    feature_norm = args.feature_norm or (init.feature_norm if init else "global")
    if init is not None:
        mean, std = init.norm_mean, init.norm_std
        net = init_model.cfg
    else:
        mean, std = norm_stats(stack_utterances(utts).feats)
        net = NetConfig(hidden=args.hidden, layers=args.layers, viseme_hidden=args.viseme_hidden,
                        viseme_layers=args.viseme_layers or 3, cell=args.cell, fc=args.fc,
                        forget_bias=args.forget_bias,
                        viseme_inputs=args.viseme_inputs, context_before=args.context[0],
                        context_after=args.context[1])
    teacher = _teacher(teacher_file, args.teacher, feature_norm, mean, std) if args.teacher else None
    distil = 1.0 if args.distil_weight is None else args.distil_weight
    # copies, not views: a view would keep its whole corpus shard alive through training
    hold_raw = [_copied(u) for u in utts if _holdout(u.utt_id)]   # scored as inference sees a clip
    # CMN re-centres the log features on the training mean, so the z-score statistics still fit
    hold = channel_normalised(hold_raw, feature_norm, mean)
    fit_at = [i for i, u in enumerate(utts) if not _holdout(u.utt_id)] or list(range(len(utts)))
    fit = channel_normalised([utts[i] for i in fit_at], feature_norm, mean)
    twins = clean_twins.twin_indices([lines[i] for i in fit_at]) if lines else None
    ids = _ids_by(corpora, ("text_source", "language"))
    routes, languages = ids["text_source"], ids["language"]
    for lang in distil_languages:
        if lang not in languages:
            raise ValueError(f"--distil-language {lang}: no utterance of the corpora has manifest "
                             f"language {lang!r} (they have: {', '.join(sorted(languages))})")
    cfg = TrainConfig(pretrain_steps=args.pretrain_steps, joint_steps=args.joint_steps,
                      batch=args.batch, crop=args.crop, lr=args.lr, threads=args.threads,
                      seed=args.seed,
                      max_minutes=args.minutes, warp=args.warp, tilt=args.tilt,
                      tempo=args.tempo, time_mask=args.time_mask,
                      closure_weight=args.closure_weight, closure_frames=args.closure_frames,
                      confuser_weight=args.confuser_weight,
                      silver_negatives=args.silver_negatives,
                      group_closure_weight=args.group_closure_weight,
                      rounding_weight=args.rounding_weight,
                      distil_weight=distil if teacher is not None else 0.0,
                      distil_dtw=args.distil_dtw, distil_languages=distil_languages,
                      distil_rounded=args.distil_rounded,
                      teacher=_file_sha256(args.teacher) if teacher is not None else "",
                      distil_clean=args.distil_clean, new_unit_lr=args.new_unit_lr, net=net)
    factors = distil_factors(cfg, routes.get("espeak_dtw", ()), languages)
    data = stack_utterances(fit, silver_ids=routes.get("recognised", ()), distil_factors=factors,
                            twins=twins)
    n_fit = len(fit)
    if twins is not None:
        twinned = int((data.teacher_frames >= 0).sum())
        print(f"--distil-clean: the teacher hears a clean twin at {twinned} of {data.n_frames} "
              f"frames ({(twins >= 0).sum()} utterances)", flush=True)
    del utts, fit     # data holds a copy: keeping the list too would double training's memory
    data.feats -= mean
    data.feats /= std
    data.norm_mean, data.norm_std = mean, std
    print(f"training on {n_fit} utterances ({data.n_frames / 360000:.2f} h), "
          f"hold-out {len(hold)}; config {asdict(cfg)}", flush=True)
    model = train(data, cfg, args.run, model=init_model, teacher=teacher, new_units=new_units)
    torch.set_num_threads(args.threads)
    # thresholds on the hold-out
    probs, truth = [], []
    for feats, groups, rig, act, lmk, uid in hold:
        out = predict(model, (feats - mean) / std)
        probs.append(1 / (1 + np.exp(-out["a"])))
        truth.append(act)
    thr = grid_thresholds(np.concatenate(probs), np.concatenate(truth)) if hold else np.full(29, 0.5)
    evals = {"holdout": evaluate_split(model, hold_raw, thr, mean, std, feature_norm)}
    for split in EVAL_SPLITS:
        u = load_utterances(corpora, (split,))
        if u:
            evals[split] = evaluate_split(model, u, thr, mean, std, feature_norm)
    summary_path = os.path.join(args.corpus, "summary.json")
    corpus_summary = json.load(open(summary_path)) if os.path.exists(summary_path) else {}
    meta = {"name": os.path.basename(os.path.normpath(args.run)),
            "training": {"corpus": os.path.basename(os.path.normpath(args.corpus)),
                         "utterances": n_fit, "hours": round(data.n_frames / 360000, 3),
                         "train_config": {k: v for k, v in asdict(cfg).items() if k != "net"},
                         "init": args.init, "teacher": args.teacher,
                         "wall_minutes": round((time.time() - t0) / 60, 1),
                         "corpus_summary": {k: corpus_summary[k] for k in corpus_summary
                                            if k in ("hours", "voices", "languages", "seed")}},
            "evaluation": {k: {m: v[m] for m in v if m != "per_control"} for k, v in evals.items()}}
    out_json = os.path.join(args.run, "model.json")
    save_model(model, out_json, thr, mean, std, meta, feature_norm)
    with open(os.path.join(args.run, "eval.json"), "w") as f:
        json.dump(evals, f, indent=1, default=float)
    for k, v in evals.items():
        print(f"{k}: precision {v['precision']:.3f} recall {v['recall']:.3f} "
              f"curve diff {v['curve_difference']:.3f} group acc {v['group_accuracy']}")
    if args.install:
        install_if_better(out_json, args.corpus)
    return 0


def _score(e: Dict) -> tuple:
    """Ranking of one split's scores: F1 of the activations (3 decimals), then curve difference."""
    p, r = e.get("precision", 0) or 0, e.get("recall", 0) or 0
    f1 = 2 * p * r / (p + r) if p + r > 0 else 0
    return (round(f1, 3), -(e.get("curve_difference") or 1))


TTS_F1_SLACK = 0.01     # real-speech installs: the held-out TTS voices' F1 may fall this much


def _real_rank(kit: Dict, part: str = "all gold") -> float:
    """Ranking of kit_scores on one truth of the dev set ("all gold" or "all silver"): shape +
    lip closure + rest (a measure the part cannot score counts 0 for both models)."""
    g = kit.get(part) or {}
    return sum(g.get(k) or 0.0 for k in ("shape", "closure", "rest"))


# Each truth may rank this much lower in a win (round 31). The goal is per speaker and the held-out
# Debian voice is one of them, so a model that gains there while English stays level wins; below
# this the dev set cannot show an English difference: the paired bootstrap sd (over utterances,
# bench/rank_noise.py) of the gold rank's difference between the round's models is 0.0013 (an
# average with the packaged model) to 0.011 (an unaveraged student; docs/model.md round 31).
# Each install is held against the installed model only, so a chain of installs could each spend
# the margin on English; docs/model.md keeps the English gold of every installed model.
REAL_MARGIN = 0.001


class Verdict(NamedTuple):
    """An install comparison's outcome."""
    better: bool    # the new model replaces the installed one
    reason: str     # one line: both rankings, for the log


def beats_on_real(new_kit: Dict, old_kit: Dict, new_tts: Dict, old_tts: Dict) -> Verdict:
    """The new model wins when its ranks on the dev set's two truths (_real_rank: the gold,
    transcript-aligned utterances, and the silver ones, the held-out Debian voice) gain in sum,
    neither falls by more than REAL_MARGIN, and its held-out TTS F1 is at most TTS_F1_SLACK
    under the old one's. Without silver utterances (in either kit) the gold rank alone decides,
    as before round 31."""
    rn, ro = _real_rank(new_kit), _real_rank(old_kit)
    has_silver = all((k.get("all silver") or {}).get("frames") for k in (new_kit, old_kit))
    sn, so = ((_real_rank(new_kit, "all silver"), _real_rank(old_kit, "all silver"))
              if has_silver else (0.0, 0.0))
    fn, fo = _score(new_tts)[0], _score(old_tts)[0]
    ranks = f"real-speech dev gold {rn:.4f} against {ro:.4f}" + (
        f", silver {sn:.4f} against {so:.4f}" if has_silver else "")
    if (rn - ro) + (sn - so) <= 0:
        return Verdict(False, f"{ranks}: no gain")
    if rn < ro - REAL_MARGIN or sn < so - REAL_MARGIN:
        return Verdict(False, f"{ranks}: one truth falls more than {REAL_MARGIN}")
    if fn < fo - TTS_F1_SLACK:
        return Verdict(False, f"{ranks}, but TTS F1 {fn} < {fo} - {TTS_F1_SLACK}")
    return Verdict(True, f"{ranks}: better (TTS F1 {fn} against {fo})")


class Degradation(NamedTuple):
    """A recording condition the real-speech install guard scores the dev set under."""
    name: str         # for the log
    apply: object     # (16 kHz float32 samples, file name) -> samples of the same length


def _white_noise_20db(x: np.ndarray, name: str) -> np.ndarray:
    from .corpus import augment
    return augment.seeded_noise(x, "white", 20.0, name)


def _telephone_band(x: np.ndarray, name: str) -> np.ndarray:
    from .corpus import augment     # its telephone channel needs scipy (the train extra)
    return augment.telephone(x, "linear")


# the install guard's conditions (round 24: a candidate tied on the clean dev set closed 3 of 197
# bilabials fewer under white noise and 2 fewer through the telephone band)
DEGRADATIONS = (Degradation("white noise 20 dB", _white_noise_20db),
                Degradation("telephone band", _telephone_band))


ROBUST_SLACK = 1        # bilabials of the gold dev set a new model may close fewer under a degradation


def closures_hold(new_kits: Dict[str, Dict], old_kits: Dict[str, Dict]) -> Verdict:
    """The new model passes when, under each degradation (name -> kit_scores of the new / old
    model), its lip closures on the gold-truth dev utterances are at most ROBUST_SLACK bilabials
    fewer than the old model's."""
    hits = lambda k: k["all gold"]["closed_bilabials"]
    worse = [f"{name} {hits(new_kits[name])} < {hits(old)}" for name, old in old_kits.items()
             if hits(new_kits[name]) < hits(old) - ROBUST_SLACK]
    if worse:
        return Verdict(False, "lip closures fall on the degraded dev set: " + "; ".join(worse)
                       + " bilabials")
    return Verdict(True, "lip closures hold on the degraded dev set (" + ", ".join(old_kits) + ")")


def install_if_better(model_json: str, corpus: str, dst: Optional[str] = None,
                      new_scores: Optional[Dict] = None, real_labels=None,
                      new_kit: Optional[Dict] = None) -> bool:
    """Copy the model into the package (or to `dst`) when it beats the model there on the held-out
    voices of `corpus`, both scored now by score_model (same data, engine and post-processing;
    new_scores: the new model's test_voices scores when already measured). With real_labels
    (label-real folders) the comparison is the real-speech dev set instead (beats_on_real: the
    kit's measures on the gold-truth utterances and on the silver ones, the held-out Debian
    voice, the TTS voices as a guard; then closures_hold:
    its lip closures under each of DEGRADATIONS; new_kit: the new model's kit_scores on
    real_labels when already measured)."""
    from .. import model_io
    new = json.load(open(model_json))
    dst = dst or model_io.default_path()
    new_sc = new_scores or score_model(model_json, corpus, ("test_voices",)).get("test_voices")
    if not new_sc:
        print(f"not installed: {corpus} has no test_voices split to compare on")
        return False
    if os.path.exists(dst):
        old_sc = score_model(dst, corpus, ("test_voices",)).get("test_voices")
        if real_labels and old_sc:
            new_kit = new_kit or kit_scores(model_json, real_labels)
            if not (new_kit.get("all gold") or {}).get("frames"):
                raise ValueError(f"{', '.join(real_labels)}: no realspeech_dev utterance with gold "
                                 f"(transcript-aligned) truth to rank on; label them with "
                                 f"`visemenet corpus label-real` or install without --real-labels")
            ok, why = beats_on_real(new_kit, kit_scores(dst, real_labels), new_sc, old_sc)
            if ok:      # and its closures hold where the recording is worse (round 24)
                print(why)
                try:
                    new_deg = {d.name: kit_scores(model_json, real_labels, d.apply) for d in DEGRADATIONS}
                    old_deg = {d.name: kit_scores(dst, real_labels, d.apply) for d in DEGRADATIONS}
                except ImportError as ex:       # the telephone channel needs scipy (the train extra)
                    raise ValueError(f"--install --real-labels scores the dev set degraded too, which "
                                     f"needs {ex.name}: pip install -e '.[train]'") from None
                ok, why = closures_hold(new_deg, old_deg)
            print(("" if ok else "not installed: ") + why)
            if not ok:
                return False
        elif old_sc and _score(new_sc) <= _score(old_sc):
            print(f"not installed: {_score(new_sc)} does not beat the packaged model's "
                  f"{_score(old_sc)} on {corpus} test_voices")
            return False
        elif old_sc:
            print(f"{model_json} {_score(new_sc)} beats the packaged model's {_score(old_sc)}")
    # the recorded held-out-voices score is the one just measured (engine + post-processing as
    # shipped), so the next comparison starts from it
    new.setdefault("evaluation", {})["test_voices"] = {k: v for k, v in new_sc.items()
                                                       if k != "per_control"}
    new["evaluation"]["test_voices"]["corpus"] = os.path.basename(os.path.normpath(corpus))
    # the weights file the model file names (a copy from bench/tune_thresholds.py keeps the
    # original's name), opened before the write so a missing one is reported as itself
    src_npz = os.path.join(os.path.dirname(os.path.abspath(model_json)), new["weights_file"])
    dst_npz = os.path.splitext(dst)[0] + ".npz"
    from .. import safe_io
    with open(src_npz, "rb") as src, safe_io.atomic_write(dst_npz, "wb") as f:
        shutil.copyfileobj(src, f)
    new["weights_file"] = os.path.basename(dst_npz)
    safe_io.write_text(dst, json.dumps(new, indent=1))
    model_io.load(dst)      # checks checksum and shapes
    print(f"installed {model_json} as {dst}")
    return True
