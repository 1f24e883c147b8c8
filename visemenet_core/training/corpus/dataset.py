"""Read a built corpus back: per-utterance arrays of one split, one shard in memory at a time."""
from __future__ import annotations

import json
import os
from typing import Dict, Iterator, List, NamedTuple, Optional

import numpy as np

SPLITS = ("train", "test_voices", "test_texts", "real_dev", "real_train", "realspeech_dev",
          "realspeech_train")
ARRAYS = ("feats", "groups", "rig", "act", "lmk")


class Utterance(NamedTuple):
    feats: np.ndarray     # float32 (T, 65)
    groups: np.ndarray    # int8 (T,) phoneme group per frame
    rig: np.ndarray       # float16 (T, 31) procedural JALI curves, schema.CHANNELS order
    act: np.ndarray       # uint8 (T, 29) activations
    lmk: np.ndarray       # float16 (T, 76) landmark displacements
    utt_id: str


def read_manifest(corpus_dir: str, split: Optional[str] = None) -> List[Dict]:
    """Manifest lines (dicts), optionally of one split, in file order."""
    if split is not None and split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; known: {', '.join(SPLITS)}")
    path = os.path.join(corpus_dir, "manifest.jsonl")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no manifest (not a corpus folder, or no shard finished yet)")
    out = []
    with open(path, encoding="utf-8") as f:
        for ln in f:
            if not ln.endswith("\n"):
                break          # a line being appended right now
            d = json.loads(ln)
            if split is None or d["split"] == split:
                out.append(d)
    return out


def iter_split(corpus_dir: str, split: str, mmap: bool = False) -> Iterator[Utterance]:
    """Utterances of a split, shard by shard (each shard loaded once; views into it)."""
    lines = read_manifest(corpus_dir, split)
    by_shard: Dict[str, List[Dict]] = {}
    for ln in lines:
        by_shard.setdefault(ln["shard"], []).append(ln)
    for shard, ls in by_shard.items():
        path = os.path.join(corpus_dir, shard)
        if not os.path.exists(path):
            raise FileNotFoundError(f"{path}: shard named in the manifest is missing")
        with np.load(path, mmap_mode="r" if mmap else None) as z:
            data = {k: z[k] for k in ARRAYS}
        for ln in ls:
            a, n = ln["offset"], ln["n_frames"]
            yield Utterance(*(data[k][a:a + n] for k in ARRAYS), ln["id"])


def load_split(corpus_dir: str, split: str) -> List[Utterance]:
    """All utterances of a split as a list of (feats, groups, rig, act, lmk, utt_id)."""
    return list(iter_split(corpus_dir, split))
