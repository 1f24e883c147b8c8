"""Where one real speaker's mouth shapes fail: the frames the shape measure counts as wrong, in runs.

    .venv/bin/python bench/fail_frames.py SPEAKER [--model M] [--labels corpus/realspeech ...]

SPEAKER is a label line's `speaker` (bench/real_dev.py's table names them, e.g. VCTK-p334). For
each of its utterances with truth (realspeech.truth_rows: the gold alignment, or an espeak_dtw
line's own phones) the network runs as shipped (pipeline.animate, numpy engine, post-processing)
and every run of consecutive failing speech frames is printed: its time span (seconds, 10 ms
frames), the truth phones under it, the mouths their rules accept (mouth_measures.PHONE_MOUTHS)
and the dominant visemes the curves show there (mouth_measures.dominant_names; X = rest). The last lines
count the failing frames by truth phone and by the viseme shown. It is the tool that explains a
speaker's score in bench/real_dev.py (same measure, same frames).
"""
from __future__ import annotations

import argparse
import os
import sys
from collections import Counter
from typing import List, NamedTuple

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import mouth_measures as mm, pipeline  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core.keys.poses import true_runs  # noqa: E402
from visemenet_core.training.corpus import realspeech  # noqa: E402

DEFAULT_LABELS = ("corpus/realspeech", "corpus/realspeech_debian")


class FailRun(NamedTuple):
    """One run of consecutive failing speech frames of an utterance."""
    file: str                 # the label line's file (relative to the realspeech folder)
    first: int                # first failing frame (10 ms frames from the clip's start)
    end: int                  # one past the last failing frame
    phones: List[str]         # the truth phones under the run, in order, repeats merged
    shown: List[str]          # the dominant visemes shown, in order, repeats merged ('X': rest)


def _merged(seq) -> List[str]:
    out: List[str] = []
    for s in seq:
        if not out or out[-1] != s:
            out.append(s)
    return out


def fail_runs(file: str, truth: List[str], shown: List[str], ok: np.ndarray,
              scored: np.ndarray) -> List[FailRun]:
    """The runs of frames that are scored and do not agree (mouth_measures.shape_frames)."""
    starts, ends = true_runs(scored & ~ok)
    return [FailRun(file, int(a), int(b), _merged(truth[a:b]), _merged(shown[a:b]))
            for a, b in zip(starts, ends)]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("speaker")
    ap.add_argument("--model", default=None, help="model .json (default: the packaged one)")
    ap.add_argument("--labels", action="append", metavar="DIR",
                    help="a label-real folder; repeat for several (default: corpus/realspeech + "
                         "corpus/realspeech_debian where they exist)")
    args = ap.parse_args(argv)
    folders = args.labels or [d for d in DEFAULT_LABELS if os.path.isdir(d)]
    try:
        lines = [ln for d in folders for ln in realspeech.read_labels(d)
                 if ln["speaker"] == args.speaker and realspeech.truth_rows(ln)]
    except (OSError, ValueError) as e:
        print(f"fail_frames: {e}", file=sys.stderr)
        return 2
    if not lines:
        print(f"fail_frames: no utterance with truth for speaker {args.speaker!r} in "
              f"{', '.join(folders) or '(no label folder)'}: give the name as bench/real_dev.py "
              f"prints it, and --labels for its folder", file=sys.stderr)
        return 2
    by_phone, by_shown = Counter(), Counter()
    n_scored = n_bad = 0
    for ln in lines:
        phones = realspeech.phones_of(realspeech.truth_rows(ln))
        x = load(realspeech.audio_path(ln)).samples
        dense = pipeline.animate(x, 16000, model=args.model, keys=False).dense
        truth = mm.truth_track(phones, len(dense))      # as mouth_measures.measure reads them
        shown = mm.dominant_names(dense)
        scored, ok = mm.shape_frames(truth, mm.mouth_track(dense))
        runs = fail_runs(ln["file"], truth, shown, ok, scored)
        n_scored += int(scored.sum())
        n_bad += sum(r.end - r.first for r in runs)
        print(f"{ln['file']}: {ln.get('text', '')!r}")
        for r in runs:
            accepts = "/".join(mm.PHONE_MOUTHS.get(p, "?") for p in r.phones)
            print(f"  {r.first / 100:6.2f}-{r.end / 100:6.2f} s ({r.end - r.first:2d} frames)  "
                  f"truth {' '.join(r.phones):<14s} accepts {accepts:<10s} shown {' '.join(r.shown)}")
            for t in range(r.first, r.end):
                by_phone[truth[t]] += 1
                by_shown[shown[t]] += 1
    share = 1 - n_bad / max(n_scored, 1)
    print(f"{args.speaker}: shape {share:.3f}, {n_bad} of {n_scored} speech frames fail")
    print("failing frames by truth phone: " + ", ".join(f"{p} {n}" for p, n in by_phone.most_common()))
    print("failing frames by viseme shown: " + ", ".join(f"{v} {n}" for v, n in by_shown.most_common()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
