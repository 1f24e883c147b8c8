"""The pause gate's silence threshold, minimum run and word-tail hold (postprocess step 5,
PAUSE_SIL_P, PAUSE_MIN_RUN, PAUSE_TAIL_DB and PAUSE_LAG_MAX) against the real-speech kit's
measures, on every real-speech label set with truth.

    .venv/bin/python bench/tune_pause.py [--model M] [--values 0.4 0.3 0.25 0.2]
        [--min-runs 20 24] [--tail off 4:7 3:8] [--labels corpus/realspeech --labels ...]

--tail: "off" scores without the frame level (the gate as before round 11), DB:FRAMES sets
PAUSE_TAIL_DB and PAUSE_LAG_MAX.

The network runs once per utterance (numpy engine, as shipped); each value is then scored with
the shape, lip-closure, false-closure and rest measures on each folder's realspeech_train and
realspeech_dev splits (gold truth for English, the espeak_dtw route's own phones, silver, for the
Debian voices; the Debian training split every 6th utterance, for time), with the speakers
whose shape is under the goal (0.90 per held-out speaker).
"""
from __future__ import annotations

import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "bench"))

from visemenet_core import mouth_measures as mm, postprocess as P  # noqa: E402
from visemenet_core.training.corpus import realspeech  # noqa: E402
from tune_post import outputs  # noqa: E402


def _tail(text: str):
    """--tail's "off" -> None, "DB:FRAMES" -> (dB, frames)."""
    if text == "off":
        return None
    try:
        db, frames = text.split(":")
        return float(db), int(frames)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give off or DB:FRAMES, e.g. 4:7")


SHAPE_GOAL = 0.90       # issue 13's shape goal, per held-out speaker
NAMED_UNDER = 20        # name the speakers under it in a set of at most this many


def _under_goal(per_speaker) -> str:
    """{speaker: MouthCounts} -> "under 0.9: 2 of 14 (JFK 0.886, ...)"; the names only in a small
    set (a dev split), the count alone in a training split of hundreds."""
    shapes = {spk: c.scores()["shape"] for spk, c in per_speaker.items()}
    under = sorted((v, spk) for spk, v in shapes.items() if v is not None and v < SHAPE_GOAL)
    names = ", ".join(f"{spk} {v:.3f}" for v, spk in under)
    shown = f" ({names})" if under and len(shapes) <= NAMED_UNDER else ""
    return f"under {SHAPE_GOAL:g}: {len(under)} of {len(shapes)}{shown}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=None)
    ap.add_argument("--values", type=float, nargs="+", default=[0.4, 0.3, 0.25, 0.2])
    ap.add_argument("--min-runs", type=int, nargs="+", default=[P.PAUSE_MIN_RUN])
    ap.add_argument("--tail", nargs="+", type=_tail, default=[(P.PAUSE_TAIL_DB, P.PAUSE_LAG_MAX)],
                    help='"off" or DB:FRAMES (PAUSE_TAIL_DB, PAUSE_LAG_MAX)')
    ap.add_argument("--labels", action="append", default=None)
    a = ap.parse_args()
    dirs = a.labels or [d for d in (os.path.join(ROOT, "corpus", "realspeech"),
                                    os.path.join(ROOT, "corpus", "realspeech_debian")) if os.path.isdir(d)]
    sets = {}
    for d in dirs:
        for split in ("realspeech_train", "realspeech_dev"):
            lines = realspeech.read_labels(d, split)
            if "debian" in d and split == "realspeech_train":
                lines = lines[::6]
            sets[f"{os.path.basename(d)} {split[11:]}"] = list(outputs(lines, a.model))
    was = P.PAUSE_SIL_P, P.PAUSE_MIN_RUN, P.PAUSE_TAIL_DB, P.PAUSE_LAG_MAX
    try:
        for v, run, tail in ((v, r, t) for v in a.values for r in a.min_runs for t in a.tail):
            P.PAUSE_SIL_P, P.PAUSE_MIN_RUN = v, run
            if tail:
                P.PAUSE_TAIL_DB, P.PAUSE_LAG_MAX = tail
            cells = []
            for name, cache in sets.items():
                c, per_speaker = mm.MouthCounts(), {}
                for row in cache:
                    level = row.level if tail else None
                    m = mm.measure_curves(row.phones, P.to_dense(row.out, row.thresholds, row.closures, level=level))
                    c.add(m)
                    per_speaker.setdefault(row.speaker, mm.MouthCounts()).add(m)
                s = c.scores()
                cells.append(f"{name}: shape {s['shape']:.4f} closure {s['closure'] or 0:.3f} "
                             f"rest {s['rest']:.4f} " + _under_goal(per_speaker))
            label = f"{tail[0]:g} dB, {tail[1]} frames" if tail else "off"
            print(f"PAUSE_SIL_P {v:g} PAUSE_MIN_RUN {run} tail {label} | " + " | ".join(cells),
                  flush=True)
    finally:
        P.PAUSE_SIL_P, P.PAUSE_MIN_RUN, P.PAUSE_TAIL_DB, P.PAUSE_LAG_MAX = was
    return 0


if __name__ == "__main__":
    sys.exit(main())
