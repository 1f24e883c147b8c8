"""Per-control activation thresholds that trade recall for precision, with post-processing as shipped.

    .venv/bin/python bench/tune_thresholds.py MODEL.json --corpus corpus/v3 --beta 0.8 [--write OUT.json]
    .venv/bin/python bench/tune_thresholds.py MODEL.json --corpus corpus/v3 \
        --real-labels corpus/realspeech [--write OUT.json]

Training picks each control's threshold for the best F1 of the raw activation on the training
hold-out. What ships is the post-processed curves (median, minimum runs, smoothing, closure
events), and the paper's precision is what an animator sees as wrong keys: this script runs the
numpy engine once on the hold-out utterances of the corpus's train split (the same 10% the
training CLI holds out, never test_voices) and picks, per control, the threshold of the best
F-beta of the post-processed curves (beta < 1 weighs precision more). Columns are independent in
postprocess.to_dense, so one pass per grid value scores every control at once. Prints the pooled
precision / recall / curve difference before and after; --write saves a copy of the model file
with the new thresholds (weights and everything else as they were).

--real-labels (issue 13): the viseme thresholds are fitted instead to the real-speech kit's
measures on the gold-labelled utterances of those folders' realspeech_train split (the training
speakers; the dev set is only reported, by bench/real_dev.py): coordinate ascent, two sweeps over
REAL_GRID, maximising shape + 0.5 x lip closure + rest in pauses, a change kept only while the
TTS hold-out's precision stays within PRECISION_SLACK of where it started (real voices want
lower thresholds on some vowels; TTS precision is the guard against a mouth that never rests).
--precision-gain G (round 23, with --real-labels): instead of that fit, raise_precision lifts
the TTS hold-out's precision by G, one threshold raise at a time, each keeping the real-speech
objective within --real-slack (a model whose weights show a vowel more readily than the one its
thresholds came from loses TTS precision on it). --real-split realspeech_dev fits on the dev set.
--recall-slack R guards the TTS hold-out's recall the same way (a raised threshold costs recall:
round 12's sb1 and sb3 kept the TTS precision floor and missed the recall floor by 0.1).
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import Optional

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import evaluate, features, model_io, postprocess as P  # noqa: E402
from visemenet_core.engine import Engine  # noqa: E402
from visemenet_core.schema import ACTIVE_THRESHOLD, CHANNELS, N_RIG  # noqa: E402

# the closure controls keep the model's thresholds: on TTS the closure events already carry MBP,
# so its curve-F1 threshold goes to 0.95 and real voices lose their closures (the closure steps,
# bench/tune_post.py on real speech, own these)
KEEP = sorted(P.CLOSURE_CHANNELS)
from visemenet_core.training.cli import _holdout  # noqa: E402
from visemenet_core.training.corpus.dataset import iter_split  # noqa: E402
from bench.tune_post import kit, outputs  # noqa: E402  (the real-speech fit's utterances and measures)

GRID = np.round(np.arange(0.1, 0.96, 0.05), 2)
REAL_GRID = np.round(np.arange(0.2, 0.81, 0.1), 2)
PRECISION_SLACK = 0.015


def cache(eng: Engine, corpus: str, max_utts: int):
    out = []
    for u in iter_split(corpus, "train"):
        if _holdout(u.utt_id):
            res = eng.run(u.feats, outputs=("z", "a", "v", "j"))
            out.append((res, u.rig.astype(np.float32), u.act, features.level(u.feats)))
            if len(out) >= max_utts:
                break
    return out


def per_control(cached, thresholds, closures=P.DEFAULT_CLOSURES):
    """(tp, n_pred, n_true) per control, thresholds: one for every control or (29,)."""
    tp = np.zeros(N_RIG)
    npred = np.zeros(N_RIG)
    ntrue = np.zeros(N_RIG)
    thr = np.broadcast_to(np.asarray(thresholds, np.float64), (N_RIG,)).copy()
    for res, rig, act, level in cached:
        d = P.to_dense(res, thr, closures, level=level)
        pa = d[:, :N_RIG] > ACTIVE_THRESHOLD
        ta = act[:len(d)] > 0.5
        tp += (pa & ta).sum(0)
        npred += pa.sum(0)
        ntrue += ta.sum(0)
    return tp, npred, ntrue


def pooled(cached, thr, closures=P.DEFAULT_CLOSURES) -> evaluate.Scores:
    total = evaluate.Counts()
    for res, rig, act, level in cached:
        total.add(evaluate.counts(P.to_dense(res, thr, closures, level=level), rig, true_active=act))
    return evaluate.scores(total)


def pick(stats, beta: float, start: np.ndarray) -> np.ndarray:
    """Per control, the grid threshold of the best F-beta (start's value where it has no truth)."""
    b2 = beta ** 2
    new = start.copy()
    for c in range(N_RIG):
        if c in KEEP:
            continue
        best = -1.0
        for g in GRID:
            tp, npred, ntrue = (s[c] for s in stats[g])
            if ntrue == 0:
                continue
            f = (1 + b2) * tp / max((1 + b2) * tp + b2 * (ntrue - tp) + (npred - tp), 1)
            if f > best:
                best, new[c] = f, g
    return new


def real_cache(model_path: str, label_dirs, split: str = "realspeech_train"):
    """tune_post.Cached rows of the gold-labelled utterances of `split` (default: the training
    speakers, the set bench/tune_post.py tunes on)."""
    from visemenet_core.training.corpus import realspeech
    return [row for d in label_dirs
            for row in outputs(realspeech.read_labels(d, split), model_path)]


def _real_objective(s: dict) -> float:
    return s["shape"] + 0.5 * (s["closure"] or 0) + (s["rest"] or 0)


def raise_precision(cached_real, cached_tts, start: np.ndarray, gain: float, real_slack: float,
                    closures=P.DEFAULT_CLOSURES, log=print) -> np.ndarray:
    """Thresholds raised, one control at a time, until the TTS hold-out's pooled precision is
    `gain` over start's: each step takes the raise (to any higher GRID value) with the most
    precision per recall lost whose real-speech objective (as fit_real's) stays within
    real_slack of start's.
    Columns are independent in postprocess.to_dense, so the TTS counts of every control at every
    GRID value come from one pass per value. Stops short when no allowed raise adds precision."""
    grid = {g: per_control(cached_tts, g, closures) for g in GRID}
    tp, npred, ntrue = (x.copy() for x in per_control(cached_tts, start, closures))
    floor = _real_objective(kit(cached_real, start)) - real_slack
    target = tp.sum() / npred.sum() + gain
    thr, refused = start.copy(), set()
    while tp.sum() / npred.sum() < target:
        prec, rec = tp.sum() / npred.sum(), tp.sum() / ntrue.sum()
        moves = []
        for c in (c for c in range(N_RIG) if c not in KEEP):
            for g in (g for g in GRID if g > thr[c] + 1e-9 and (c, g) not in refused):
                t2, n2 = tp.sum() - tp[c] + grid[g][0][c], npred.sum() - npred[c] + grid[g][1][c]
                dp, dr = t2 / max(n2, 1) - prec, rec - t2 / ntrue.sum()
                if dp > 0:
                    moves.append((dp / max(dr, 1e-6), -g, c))     # ties: the smaller raise
        if not moves:
            log("  no raise adds precision within the real-speech slack")
            break
        _, g, c = max(moves)
        g = -g
        t = thr.copy()
        t[c] = g
        s = kit(cached_real, t)
        if _real_objective(s) < floor:
            refused.add((c, g))
            continue
        thr = t
        tp[c], npred[c] = grid[g][0][c], grid[g][1][c]
        log(f"  {CHANNELS[c]} -> {g:g}: TTS precision {tp.sum() / npred.sum():.4f} recall "
            f"{tp.sum() / ntrue.sum():.4f}; real {s}")
    return thr


def fit_real(cached_real, cached_tts, start: np.ndarray,
             precision_slack: float = PRECISION_SLACK,
             recall_slack: Optional[float] = None,
             closures=P.DEFAULT_CLOSURES) -> np.ndarray:
    """Viseme thresholds by coordinate ascent on the kit's measures (see the module docstring);
    a change is kept only while the TTS hold-out's precision stays within precision_slack of
    where it started, and (recall_slack not None) its recall within recall_slack."""
    from visemenet_core.schema import N_VISEMES
    objective = _real_objective
    at_start = pooled(cached_tts, start, closures)
    floor = at_start.precision - precision_slack
    recall_floor = -1.0 if recall_slack is None else at_start.recall - recall_slack

    def tts_ok(t: np.ndarray) -> bool:
        s = pooled(cached_tts, t, closures)
        return s.precision >= floor and s.recall >= recall_floor
    thr, scores = start.copy(), kit(cached_real, start)
    for sweep in range(2):
        for c in range(N_VISEMES):
            if c in KEEP:
                continue
            for g in REAL_GRID:
                t = thr.copy()
                t[c] = g
                s = kit(cached_real, t)
                if objective(s) > objective(scores) + 1e-4 and tts_ok(t):
                    thr, scores = t, s
        print(f"  sweep {sweep + 1}: {scores}", flush=True)
    return thr


def _line(s: evaluate.Scores) -> str:
    return f"precision {s.precision:.3f} recall {s.recall:.3f} curve diff {s.curve_difference:.3f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("model")
    ap.add_argument("--corpus", default="corpus/v3")
    ap.add_argument("--beta", type=float, nargs="+", default=[0.8],
                    help="F-beta weights to try (the first is written)")
    ap.add_argument("--max-utts", type=int, default=250)
    ap.add_argument("--write", default=None, metavar="OUT.json")
    ap.add_argument("--precision-slack", type=float, default=PRECISION_SLACK, metavar="P",
                    help="with --real-labels: the TTS hold-out precision a threshold change may "
                         f"cost, in all (default {PRECISION_SLACK}; the held-out voices' precision "
                         "falls with it)")
    ap.add_argument("--recall-slack", type=float, default=None, metavar="R",
                    help="with --real-labels: the TTS hold-out recall a threshold change may cost, "
                         "in all (default: recall unguarded)")
    ap.add_argument("--real-labels", action="append", default=None, metavar="DIR",
                    help="fit the viseme thresholds to the kit's measures on these label-real "
                         "folders' gold-labelled training speakers (repeatable)")
    ap.add_argument("--real-split", default="realspeech_train",
                    help="with --real-labels: the split to fit on (default realspeech_train; "
                         "realspeech_dev: the dev set, which then scores a model tuned on it)")
    ap.add_argument("--precision-gain", type=float, default=None, metavar="G",
                    help="with --real-labels: instead of the fit, raise thresholds until the TTS "
                         "hold-out's precision is G over the model's, each raise keeping the "
                         "real-speech objective within --real-slack (raise_precision)")
    ap.add_argument("--real-slack", type=float, default=0.002, metavar="S",
                    help="with --precision-gain: the real-speech objective (shape + 0.5 x "
                         "closure + rest) the raises may cost, in all (default 0.002)")
    a = ap.parse_args(argv)
    if a.precision_gain is not None and not a.real_labels:
        ap.error("--precision-gain needs --real-labels DIR (the real speech the raises must keep)")
    for name, v in (("--precision-slack", a.precision_slack), ("--recall-slack", a.recall_slack),
                    ("--precision-gain", a.precision_gain), ("--real-slack", a.real_slack)):
        if v is not None and not (v >= 0 and np.isfinite(v)):
            ap.error(f"{name} must be a finite number >= 0, got {v}")
    if a.write and os.path.abspath(a.write) == os.path.abspath(a.model):
        ap.error("--write must name a new file, not the model itself")
    m = model_io.load(a.model)
    cached = cache(Engine(m), a.corpus, a.max_utts)
    print(f"{len(cached)} hold-out utterances")
    start = np.array(m.thresholds, np.float64)
    print(f"model's thresholds: {_line(pooled(cached, start, m.closures))}")
    if a.real_labels:
        reals = real_cache(a.model, a.real_labels, a.real_split)
        if not reals:
            ap.error(f"{', '.join(a.real_labels)}: no gold-labelled {a.real_split} utterance "
                     f"(route transcript) to fit on")
        print(f"{len(reals)} gold-labelled real utterances; model's thresholds: {kit(reals, start)}")
        if a.precision_gain is not None:
            new = raise_precision(reals, cached, start, a.precision_gain, a.real_slack, m.closures)
            how = (f"bench/tune_thresholds.py --real-labels {' '.join(a.real_labels)} --real-split "
                   f"{a.real_split} --precision-gain {a.precision_gain:g} --real-slack "
                   f"{a.real_slack:g}")
        else:
            new = fit_real(reals, cached, start, a.precision_slack, a.recall_slack, m.closures)
            how = (f"bench/tune_thresholds.py --real-labels {' '.join(a.real_labels)} --real-split "
                   f"{a.real_split} --precision-slack {a.precision_slack:g}"
                   + ("" if a.recall_slack is None else f" --recall-slack {a.recall_slack:g}"))
        print(f"fitted: {_line(pooled(cached, new, m.closures))}; real: {kit(reals, new)}")
        print("  thresholds:", [round(float(x), 2) for x in new])
    else:
        stats = {g: per_control(cached, g, m.closures) for g in GRID}
        chosen = {}
        for beta in a.beta:
            chosen[beta] = pick(stats, beta, start)
            print(f"F{beta:g} thresholds: {_line(pooled(cached, chosen[beta], m.closures))}")
            print("  thresholds:", [round(float(x), 2) for x in chosen[beta]])
        new = chosen[a.beta[0]]
        how = f"bench/tune_thresholds.py --beta {a.beta[0]:g}"
    if a.write:
        model_io.save_copy(a.model, a.write, {"thresholds": [round(float(t), 4) for t in new]},
                           {"thresholds": f"{how}, TTS guard: {len(cached)} hold-out utterances of "
                                          f"{os.path.basename(os.path.normpath(a.corpus))}"})
        print("wrote", a.write)
    return 0


if __name__ == "__main__":
    sys.exit(main())
