"""How high the network's MBP activation sits off the bilabials, per voice: the lip-closure bias.

    .venv/bin/python bench/closure_bias.py [--model M] [--corpus DIR[:SPLIT] ...]
        [--labels DIR[:SPLIT] ...] [--every N] [--by voice|language]

For each voice the table gives the median MBP activation probability (the network's own output,
before thresholds and post-processing) and the share of frames above 0.5, at the frames of four
kinds of truth: vowels, the tongue stops and nasals (T, D, N, L: the LNTD group), F/V, and the
bilabials themselves. A network that knows a voice keeps the first three near 0 and the last near
1; round 22 (docs/model.md) found the Italian and other Debian voices at 0.15-0.6 on vowels and
stops, training voices among them, where English voices sit at 0.01-0.17.

--corpus DIR[:SPLIT] reads a built corpus's stored features and targets (default split: train),
rows per (language, voice); only utterances without added noise, reverb or telephone band count.
Truth: the corpus's phoneme group per frame.
--labels DIR[:SPLIT] reads a real-speech label folder (default split: realspeech_dev), rows per
speaker; truth: realspeech.truth_rows (the gold alignment, or an espeak_dtw line's own phones)
at each frame's centre, as the kit's measures read it (mouth_measures.truth_track).
--every N keeps each N-th utterance (default 1). With neither source, the real-speech dev set.
--by language pools each folder's rows by manifest language instead of by voice or speaker.
"""
from __future__ import annotations

import argparse
import os
import sys
from collections import defaultdict
from typing import Dict, Iterator, List, NamedTuple, Tuple

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import features, pipeline  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core import mouth_measures as mm  # noqa: E402
from visemenet_core.schema import PHONEME_GROUPS, VISEMES, VOWELS, phone_to_groups  # noqa: E402
from visemenet_core.training.corpus import dataset, realspeech  # noqa: E402

MBP = VISEMES.index("MBP")
KINDS = ("vowel", "LNTD", "FV", "MBP")          # the table's columns, in order
# truth: phoneme group -> kind (a real-speech phone takes its first group's, schema.phone_to_groups)
_GROUP_KIND = {**{g: "vowel" for g in VOWELS}, "LNTD": "LNTD", "FV": "FV", "MBP": "MBP"}
_AUGMENTED = ("noise", "reverb", "telephone")


class Voice(NamedTuple):
    """One voice's frames: the MBP activation probabilities, by kind of truth."""
    name: str                       # "folder: language voice" or "folder: speaker" (--by voice),
                                    # "folder: language" (--by language)
    probs: Dict[str, List[float]]   # kind (KINDS) -> MBP activation probability per frame


def _source(text: str, default_split: str) -> Tuple[str, str]:
    folder, _, split = text.partition(":")
    return folder, split or default_split


def corpus_frames(eng, folder: str, split: str, every: int,
                  by: str = "voice") -> Iterator[Tuple[str, str, np.ndarray]]:
    """(row name, kind, MBP probabilities at that kind's frames) per clean corpus utterance."""
    meta = {m["id"]: m for m in dataset.read_manifest(folder, split)}
    for i, u in enumerate(dataset.iter_split(folder, split, mmap=True)):
        m = meta.get(str(u.utt_id), {})
        if i % every or any(k in m.get("augmentation", {}) for k in _AUGMENTED):
            continue
        p = eng.run(np.asarray(u.feats), outputs=("a",)).activations[:, MBP]
        name = f"{os.path.basename(folder)}: {m.get('language', '?')}"
        name += f" {m.get('voice', '?')}" if by == "voice" else ""
        for g, kind in _GROUP_KIND.items():
            at = np.asarray(u.groups) == PHONEME_GROUPS.index(g)
            if at.any():
                yield name, kind, p[at]


def label_frames(eng, folder: str, split: str, every: int,
                 by: str = "voice") -> Iterator[Tuple[str, str, np.ndarray]]:
    """(row name, kind, MBP probabilities at that kind's frames) per real-speech label line."""
    lines = [ln for ln in realspeech.read_labels(folder, split) if realspeech.truth_rows(ln)]
    for ln in lines[::every]:
        feats = features.compute(load(realspeech.audio_path(ln)).samples)
        p = eng.run(feats, outputs=("a",)).activations[:, MBP]
        truth = np.array(mm.truth_track(realspeech.phones_of(realspeech.truth_rows(ln)), len(p)))
        who = ln["speaker"] if by == "voice" else ln.get("language", "?")
        for key in set(truth) - {""}:
            kind = _GROUP_KIND.get(PHONEME_GROUPS[phone_to_groups(key, "arpabet")[0]])
            if kind:
                yield f"{os.path.basename(folder)}: {who}", kind, p[truth == key]


def table(voices: List[Voice]) -> str:
    """Markdown: per voice and kind, median probability / share above 0.5 (frames)."""
    head = "| voice | " + " | ".join(f"{k}: median / > 0.5" for k in KINDS) + " |"
    rows = [head, "|" + "---|" * (len(KINDS) + 1)]
    for v in voices:
        cells = []
        for k in KINDS:
            x = np.asarray(v.probs.get(k, []), np.float64)
            cells.append(f"{np.median(x):.2f} / {np.mean(x > 0.5):.2f} ({len(x)})" if len(x) else "-")
        rows.append(f"| {v.name} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=None, help="model file (default: the packaged one)")
    ap.add_argument("--corpus", action="append", default=[], metavar="DIR[:SPLIT]")
    ap.add_argument("--labels", action="append", default=[], metavar="DIR[:SPLIT]")
    ap.add_argument("--every", type=int, default=1, metavar="N")
    ap.add_argument("--by", choices=("voice", "language"), default="voice")
    a = ap.parse_args(argv)
    if a.every < 1:
        ap.error("--every must be at least 1")
    labels = a.labels or ([] if a.corpus else ["corpus/realspeech"])
    for folder in (_source(text, "")[0] for text in a.corpus + labels):
        if not os.path.isdir(folder):
            print(f"closure_bias: {folder}: no such folder", file=sys.stderr)
            return 2
    eng = pipeline.get_engine(a.model)
    probs: Dict[str, Dict[str, List[float]]] = defaultdict(lambda: defaultdict(list))
    sources = ([(corpus_frames, *_source(t, "train")) for t in a.corpus]
               + [(label_frames, *_source(t, "realspeech_dev")) for t in labels])
    for frames, folder, split in sources:
        try:
            for name, kind, p in frames(eng, folder, split, a.every, a.by):
                probs[name][kind].extend(p.tolist())
        except (ValueError, FileNotFoundError, KeyError) as e:
            print(f"closure_bias: {folder}:{split}: {e}", file=sys.stderr)
            return 2
    print(table([Voice(n, dict(k)) for n, k in probs.items()]))
    return 0


if __name__ == "__main__":
    sys.exit(main())
