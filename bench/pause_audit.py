"""Audit of the dev set's truth: aligned pauses that hold speech-level sound.

    .venv/bin/python bench/pause_audit.py [--labels corpus/realspeech] [--split realspeech_dev]
        [--db -6]

The rest measure scores every pause of the forced alignment (mouth_measures.pause_spans). Where
the aligner put a pause over speech (a squashed run of 30 ms phones beside it is the usual sign),
a network that shows the speech is counted wrong. This lists each scored pause whose speech band
(300-4000 Hz, 50 ms frames) comes within --db of the utterance's own speech (the 90th percentile
of its frames inside aligned phones), with the pause frames the measure scores; the measure
itself is left as the kit defines it.
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import features, mouth_measures as mm  # noqa: E402
from visemenet_core.audio import SAMPLE_RATE, load  # noqa: E402
from visemenet_core.schema import DENSE_FPS  # noqa: E402
from visemenet_core.training.corpus import realspeech  # noqa: E402

FRAME = int(0.05 * SAMPLE_RATE)      # samples per 50 ms frame


def band_db(x: np.ndarray) -> np.ndarray:
    """(n_frames,) speech-band level in dB of 50 ms frames."""
    m = len(x) // FRAME
    fr = x[:m * FRAME].astype(np.float64).reshape(m, FRAME) * np.hanning(FRAME)
    S = np.abs(np.fft.rfft(fr, axis=1)) ** 2
    f = np.fft.rfftfreq(FRAME, 1 / SAMPLE_RATE)
    return 10 * np.log10(S[:, (f >= 300) & (f <= 4000)].sum(1) + 1e-12)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--labels", default=os.path.join(ROOT, "corpus", "realspeech"))
    ap.add_argument("--split", default="realspeech_dev")
    ap.add_argument("--db", type=float, default=-6.0)
    a = ap.parse_args()
    flagged = scored = 0
    for ln in realspeech.read_labels(a.labels, a.split):
        rows = realspeech.truth_rows(ln)
        if not rows:
            continue
        phones = realspeech.phones_of(rows)
        x = load(realspeech.audio_path(ln)).samples
        e = band_db(x)
        t = (np.arange(len(e)) + 0.5) * FRAME / SAMPLE_RATE
        speech = np.zeros(len(e), bool)
        for p in phones:
            if mm.phone_key(p.label):          # "" for a silence
                speech |= (t >= p.start) & (t < p.end)
        if not speech.any():
            continue
        ref = np.percentile(e[speech], 90)
        n = features.n_frames(len(x))                       # the curves' frames, as the measure
        edge = int(round(mm.PAUSE_EDGE_S * DENSE_FPS))
        for s0, s1 in mm.pause_spans(mm.truth_track(phones, n), DENSE_FPS):
            if s1 - s0 <= 2 * edge:
                continue
            a0, b0 = (s0 + edge) / DENSE_FPS, (s1 - edge) / DENSE_FPS   # what the measure scores
            inside = (t >= a0) & (t < b0)
            scored += s1 - s0 - 2 * edge
            if inside.any() and e[inside].max() - ref >= a.db:
                flagged += s1 - s0 - 2 * edge
                print(f"{ln['file']} ({ln['speaker']}): pause {s0 / DENSE_FPS:.2f}-{s1 / DENSE_FPS:.2f} s, "
                      f"speech band up to {e[inside].max() - ref:+.0f} dB against its speech")
    print(f"{flagged} of {scored} scored pause frames lie in pauses with speech-level sound")
    return 0


if __name__ == "__main__":
    sys.exit(main())
