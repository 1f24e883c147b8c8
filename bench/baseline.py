"""The paper's ASR-based baseline (section 6), scored with the same measures as the network.

Methods, on the English utterances of the held-out voices split (re-rendered from the manifest,
which reproduces the stored targets exactly):
  network          our VisemeNet (numpy engine + post-processing)
  asr_allphone     pocketsphinx phone recognition -> phoneme groups -> procedural animator
  asr_lvcsr_align  pocketsphinx word recognition (en-us LM) -> forced alignment of the
                   recognised words -> procedural animator
  transcript       forced alignment with the true text -> procedural animator (upper reference)
Truth: the corpus targets (procedural animator on the exact TTS timings).
    .venv/bin/python bench/baseline.py --corpus corpus/full [--max-utts 60]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Dict, List

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core.align import FreshDecoder, pcm16  # noqa: E402  (each utterance from a new decoder's state)


class Recogniser:
    def __init__(self):
        from pocketsphinx import get_model_path
        mp = get_model_path()
        self.allphone = FreshDecoder(allphone=os.path.join(mp, "en-us", "en-us-phone.lm.bin"), lm=None,
                                     lw=2.0, beam=1e-20, pbeam=1e-20)
        self.lvcsr = FreshDecoder()

    def phones(self, x: np.ndarray):
        from visemenet_core.phones import Phone
        d = self.allphone.decode(pcm16(x))
        return [Phone(s.word, s.start_frame / 100.0, (s.end_frame + 1) / 100.0, "arpabet")
                for s in d.seg() if s.word not in ("SIL", "+NSN+", "+SPN+")]

    def words(self, x: np.ndarray) -> str:
        h = self.lvcsr.decode(pcm16(x)).hyp()
        return h.hypstr if h is not None else ""


def run_baseline(corpus: str, max_utts: int = 60) -> Dict[str, Dict]:
    from visemenet_core import align, evaluate, pipeline
    from visemenet_core.procedural import animator
    from visemenet_core.training.corpus import build
    from visemenet_core.training.corpus.dataset import iter_split, read_manifest
    lines = {ln["id"]: ln for ln in read_manifest(corpus, "test_voices")}
    rec = Recogniser()
    counts = {k: evaluate.Counts() for k in ("network", "asr_allphone", "asr_lvcsr_align", "transcript")}
    n = 0
    for u in iter_split(corpus, "test_voices"):
        ln = lines[u.utt_id]
        if ln["language"] != "en" or "prompt" in ln:
            continue
        r = build.render_utterance({**ln, "kind": "tts"}, keep_audio=True)
        x = r["audio"]
        T = len(u.feats)
        truth, tg = u.rig.astype(np.float32), u.groups
        net = pipeline.animate(x, 16000)
        counts["network"].add(evaluate.counts(net.dense, truth, true_active=u.act,
                                              pred_groups=net.phoneme_groups, true_groups=tg))
        ap = animator.animate(rec.phones(x), x, n_frames=T)
        counts["asr_allphone"].add(evaluate.counts(ap.dense, truth, true_active=u.act,
                                                   pred_groups=ap.phoneme_groups, true_groups=tg))
        for name, text in (("asr_lvcsr_align", rec.words(x)), ("transcript", ln["text"])):
            try:
                a = animator.animate(align.align(x, text), x, n_frames=T)
                dense, pg = a.dense, a.phoneme_groups
            except (align.AlignmentError, ValueError):
                dense, pg = np.zeros_like(truth), np.full(T, 20)     # no animation at all
            counts[name].add(evaluate.counts(dense, truth, true_active=u.act, pred_groups=pg,
                                             true_groups=tg))
        n += 1
        if n >= max_utts:
            break
    out = {}
    for k, c in counts.items():
        s = evaluate.scores(c)
        out[k] = {"precision": s.precision, "recall": s.recall, "curve_difference": s.curve_difference,
                  "group_accuracy": s.group_accuracy, "frames": s.frames, "utterances": n}
        print(f"{k:<16} precision {100 * s.precision:5.1f}%  recall {100 * s.recall:5.1f}%  "
              f"curve diff {100 * s.curve_difference:5.1f}%  group acc {100 * (s.group_accuracy or 0):5.1f}%",
              flush=True)
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--corpus", default=os.path.join(ROOT, "corpus", "full_v2"))
    ap.add_argument("--max-utts", type=int, default=60)
    args = ap.parse_args()
    res = run_baseline(args.corpus, args.max_utts)
    os.makedirs(os.path.join(ROOT, "docs"), exist_ok=True)
    with open(os.path.join(ROOT, "docs", "baseline.json"), "w") as f:
        json.dump(res, f, indent=1)
