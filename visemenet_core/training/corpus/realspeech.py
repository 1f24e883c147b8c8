"""Real human speech from the shared realspeech folder -> phone labels, one route per utterance.

    visemenet corpus label-real --out corpus/realspeech [--workers 2]

writes `labels.jsonl` there (resumable: utterances already labelled are kept), one line each:
    file, speaker, language, duration, split ("realspeech_dev" or "realspeech_train"),
    route (see ROUTES), text (the words aligned), phones [[ARPAbet, start_s, end_s], ...],
    gold_phones (the transcript's alignment, where a transcript exists, for measuring the
    recognised route), error (why no label; then phones is empty).

Routes (issue 13), chosen per utterance:
  transcript   pocketsphinx forced alignment of the manifest's transcript: the gold labels.
  recognised   no transcript: pocketsphinx word recognition (en-us LM), then forced alignment
               of the recognised words (silver). Wrong words still give phones of a similar
               sound; bench/real_labels.py measures the route against the transcript route on
               the transcribed utterances. Kept only when recognition covers at least
               MIN_SPEECH_SHARE of the utterance with words (filters music, noise, other
               languages).
Only English utterances are labelled (the aligner's acoustic model and dictionary are en-us).

The split is by speaker (DEV_SPEAKERS): no voice of the dev set is ever trained on.
"""
from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
from typing import Dict, Iterable, List, Optional

import numpy as np

REALSPEECH_DIR = os.path.normpath(os.environ.get("VISEMENET_REALSPEECH",
                                os.path.join(os.path.dirname(__file__), "..", "..", "..", "..", "shared",
                                             "data", "realspeech")))
ROUTES = ("transcript", "recognised")
SPLITS = ("realspeech_dev", "realspeech_train")
# Held-out speakers with a transcript (gold truth): two full VCTK speakers (m, f), an American
# author, a 1961 public address, a third of the VCTK speakers with one utterance, Common Voice.
DEV_SPEAKERS = frozenset({
    "VCTK-p226", "VCTK-p228", "MFA-author-michael", "JFK", "VCTK-p230", "VCTK-p243", "VCTK-p254",
    "VCTK-p258", "VCTK-p273", "VCTK-p301", "VCTK-p334", "CommonVoice-en-unknown-22058264",
    "CommonVoice-en-unknown-22058266", "CommonVoice-en-unknown-22058267",
})
MIN_SPEECH_SHARE = 0.4


def manifest(root: str = REALSPEECH_DIR) -> List[Dict]:
    """The shared folder's manifest rows (dicts), with an absolute `path` added."""
    path = os.path.join(root, "manifest.tsv")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no realspeech manifest (set VISEMENET_REALSPEECH to the "
                                f"shared realspeech folder)")
    with open(path, encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    for r in rows:
        r["path"] = os.path.join(root, r["file"])
    return rows


def split_of(speaker: str, dev_speakers=DEV_SPEAKERS) -> str:
    return "realspeech_dev" if speaker in dev_speakers else "realspeech_train"


class Labeller:
    """Both routes with one aligner and one recogniser (pocketsphinx decoders are slow to make)."""

    def __init__(self, dev_speakers=DEV_SPEAKERS):
        from pocketsphinx import Decoder
        from ...align import Aligner
        self.aligner = Aligner()
        self.lvcsr = Decoder(samprate=16000, loglevel="FATAL")
        self.dev_speakers = frozenset(dev_speakers)

    def recognise(self, x: np.ndarray):
        """(recognised words, share of the audio inside recognised words)."""
        d = self.lvcsr
        d.start_utt()
        d.process_raw((np.clip(x, -1, 1) * 32767).astype(np.int16).tobytes(), full_utt=True)
        d.end_utt()
        if d.hyp() is None:
            return "", 0.0
        words, frames = [], 0
        for s in d.seg():
            if s.word.startswith(("<", "[", "+")) or s.word in ("SIL", "sil"):
                continue
            words.append(s.word.split("(")[0])
            frames += s.end_frame - s.start_frame + 1
        return " ".join(words), frames / 100.0 / max(len(x) / 16000.0, 1e-9)

    def label(self, row: Dict) -> Dict:
        from ...align import AlignmentError
        from ...audio import AudioError, load
        out = {"file": row["file"], "path": os.path.abspath(row["path"]),
               "speaker": row["speaker_id"], "language": row["language"],
               "duration": float(row["duration_s"]),
               "split": split_of(row["speaker_id"], self.dev_speakers),
               "route": None, "text": "", "phones": [], "gold_phones": [], "error": ""}
        try:
            x = load(row["path"]).samples
        except AudioError as ex:
            out["error"] = str(ex)
            return out
        text = row.get("transcript", "").strip()
        if text:
            try:
                out["gold_phones"] = _rows(self.aligner.align(x, text))
            except AlignmentError as ex:
                out["error"] = f"transcript: {ex}"
        hyp, share = self.recognise(x)
        out["recognised_text"], out["speech_share"] = hyp, round(share, 3)
        if out["gold_phones"]:
            out.update(route="transcript", text=text, phones=out["gold_phones"])
            if hyp:    # the recognised route too, to measure it against the gold labels
                try:
                    out["recognised_phones"] = _rows(self.aligner.align(x, hyp))
                except AlignmentError:
                    out["recognised_phones"] = []
            return out
        if not hyp or share < MIN_SPEECH_SHARE:
            out["error"] = out["error"] or f"recognised: speech share {share:.2f} < {MIN_SPEECH_SHARE}"
            return out
        try:
            out.update(route="recognised", text=hyp, phones=_rows(self.aligner.align(x, hyp)))
        except AlignmentError as ex:
            out["error"] = f"recognised: {ex}"
        return out


def _rows(phones) -> List[list]:
    return [[p.label, round(p.start, 3), round(p.end, 3)] for p in phones]


def audio_path(line: Dict) -> str:
    """The audio file of a label line (lines written before `path` was recorded: the shared folder)."""
    return line.get("path") or os.path.join(REALSPEECH_DIR, line["file"])


def phones_of(rows: Iterable[list]):
    """[[label, start, end], ...] -> [Phone] (ARPAbet)."""
    from ...phones import Phone
    return [Phone(a, float(b), float(c), "arpabet") for a, b, c in rows]


_worker: Dict = {}


def _label_one(args) -> Dict:
    row, dev_speakers = args
    if "l" not in _worker:
        _worker["l"] = Labeller(dev_speakers)
    return _worker["l"].label(row)


def read_labels(out_dir: str, split: Optional[str] = None) -> List[Dict]:
    """Label lines of labels.jsonl (of one split, or all), in file order."""
    path = os.path.join(out_dir, "labels.jsonl")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no real-speech labels (run `visemenet corpus label-real "
                                f"--out {out_dir}` first)")
    with open(path, encoding="utf-8") as f:
        lines = [json.loads(ln) for ln in f if ln.endswith("\n")]
    return [ln for ln in lines if split is None or ln["split"] == split]


def label_all(out_dir: str, workers: int = 2, root: str = REALSPEECH_DIR, log=print,
              limit: Optional[int] = None, dev_speakers=DEV_SPEAKERS) -> List[Dict]:
    """Label every English utterance of the shared folder into out_dir/labels.jsonl (resumes)."""
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "labels.jsonl")
    done = {ln["file"] for ln in read_labels(out_dir)} if os.path.exists(path) else set()
    rows = [r for r in manifest(root) if r["language"] == "en" and r["file"] not in done]
    # transcribed utterances first: they are the gold labels (the dev set and the route check)
    rows.sort(key=lambda r: not r.get("transcript", "").strip())
    rows = rows[:limit] if limit is not None else rows
    log(f"label-real: {len(done)} labelled, {len(rows)} to go with {workers} workers")
    with open(path, "a", encoding="utf-8") as f:
        jobs = [(r, frozenset(dev_speakers)) for r in rows]
        results = (map(_label_one, jobs) if workers <= 1 else
                   mp.get_context("fork").Pool(workers).imap_unordered(_label_one, jobs))
        for i, r in enumerate(results):
            f.write(json.dumps(r, ensure_ascii=False) + "\n")
            f.flush()
            if (i + 1) % 20 == 0:
                log(f"label-real: {i + 1}/{len(rows)}")
    return read_labels(out_dir)
