"""Checks of a built corpus, for docs/corpus.md.

1. Labels vs audio: per engine, the median over utterances recorded without noise/reverb/telephone
   (and not quiet)
   of (median log-energy of vowel frames - median log-energy of silence frames), in dB.
2. Exact TTS timings vs pocketsphinx: a few English utterances per engine are re-rendered clean and
   force-aligned; median distance (ms) of each aligned boundary to the nearest exact one.

    .venv/bin/python bench/corpus_check.py corpus/full [--per-engine 8]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from collections import defaultdict

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from visemenet_core.training.corpus import build as B, dataset  # noqa: E402
from visemenet_core.schema import SILENCE_GROUP, VISEME_INDEX, VOWELS  # noqa: E402


def energy_contrast(corpus: str, max_per_engine: int = 400):
    man = {ln["id"]: ln for ln in dataset.read_manifest(corpus)}
    vowels = [VISEME_INDEX[v] for v in VOWELS]
    out = defaultdict(list)
    for split in ("train", "test_voices", "real_train", "real_dev"):
        for u in dataset.iter_split(corpus, split):
            ln = man[u.utt_id]
            key = ln["engine"] if ln["engine"] != "espeak" or ln["language"] == "en" else "espeak(other)"
            if len(out[key]) >= max_per_engine:
                continue
            aug = ln["augmentation"]
            # quiet renderings sit only 10-20 dB above the noise floor: they test the floor, not labels
            if {"noise", "reverb", "telephone"} & set(aug) or aug.get("gain", {}).get("kind") == "quiet":
                continue
            g = u.groups.astype(int)
            e = u.feats[:, 0].astype(np.float64)
            sil, vow = e[g == SILENCE_GROUP], e[np.isin(g, vowels)]
            if len(sil) >= 5 and len(vow) >= 5:
                out[key].append((np.median(vow) - np.median(sil)) * 10 / np.log(10))
    return {k: {"utterances": len(v), "median_db": round(float(np.median(v)), 1),
                "p5_db": round(float(np.percentile(v, 5)), 1)} for k, v in out.items()}


def aligner_agreement(seed: int, per_engine: int):
    from visemenet_core.align import AlignmentError, Aligner
    plan = B.make_plan(seed, 1.0)
    al = Aligner()
    res = defaultdict(list)
    fails = defaultdict(int)
    for sh in plan["shards"]:
        for s in sh["utts"]:
            if s["kind"] != "tts" or s["language"] != "en":
                continue
            key = s["engine"]
            if len(res[key]) >= per_engine:
                continue
            s = dict(s, augmentation={})
            r = B.render_utterance(s, keep_audio=True)
            try:
                ph = al.align(r["audio"], s["text"])
            except AlignmentError:
                fails[key] += 1
                continue
            ref = np.array([p.end for p in r["phones"][:-1]])
            got = np.array([p.end for p in ph[:-1]])
            err = np.abs(got[:, None] - ref[None, :]).min(axis=1)
            res[key].append(err)
    return {k: {"utterances": len(v), "median_ms": round(float(np.median(np.concatenate(v))) * 1000, 1),
                "within_50ms": round(float(np.mean(np.concatenate(v) < 0.05)), 3),
                "alignment_failures": fails[k]} for k, v in res.items()}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("corpus")
    ap.add_argument("--per-engine", type=int, default=8)
    args = ap.parse_args()
    out = {"energy_contrast": energy_contrast(args.corpus),
           "pocketsphinx_vs_exact": aligner_agreement(0, args.per_engine)}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
