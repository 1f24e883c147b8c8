"""Post-processing settings against the real-speech kit's measures, on gold-labelled real speech.

    .venv/bin/python bench/tune_post.py [--model M] [--labels corpus/realspeech] [--split realspeech_train]

The network runs once per utterance (numpy engine, as shipped); each setting of the closure
post-processing (postprocess.ClosureSettings: the closure events' activation and joint
(activation x group posterior) gates, their hold and ramp, the minimum closure run, the snap peak
and the snapped closures' sharpening) is then scored with the shape, lip-closure,
false-closure and rest measures. Tune on the training
speakers' gold labels (the default split), report on realspeech_dev (bench/real_dev.py).
"""
from __future__ import annotations

import argparse
import os
import sys
from typing import NamedTuple

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import features, mouth_measures as mm, pipeline, postprocess as P  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core.training.corpus import realspeech  # noqa: E402



class Cached(NamedTuple):
    """One real utterance, run once, for scoring post-processing settings."""
    phones: list              # truth: realspeech.phones_of (seconds)
    out: object               # the engine's outputs (inference.EngineOutputs; 10 ms frames)
    thresholds: np.ndarray    # (29,) the model's activation thresholds
    level: np.ndarray         # (T,) log frame energy, nats (features.level), for the pause
                              # gate's word tails
    speaker: str              # the label line's speaker (the goal is per held-out speaker)


def outputs(labels, model):
    """Cached rows of each label line with truth (realspeech.truth_rows: the gold alignment; an
    espeak_dtw line's own phones)."""
    eng = pipeline.get_engine(model)
    for ln in labels:
        rows = realspeech.truth_rows(ln)
        if not rows:
            continue
        feats = features.compute(load(realspeech.audio_path(ln)).samples)
        out = eng.run(feats, outputs=("z", "a", "v", "j"))
        yield Cached(realspeech.phones_of(rows), out, eng.model.thresholds, features.level(feats),
                     ln["speaker"])


def kit(cache, thresholds=None, closures: P.ClosureSettings = P.DEFAULT_CLOSURES) -> dict:
    """The kit's measures pooled over Cached rows, post-processed as shipped with `closures` and
    `thresholds` (default: each row's model thresholds)."""
    c = mm.MouthCounts()
    for row in cache:
        thr = np.asarray(row.thresholds if thresholds is None else thresholds)
        c.add(mm.measure_curves(row.phones, P.to_dense(row.out, thr, closures, level=row.level)))
    return c.scores()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=None)
    ap.add_argument("--labels", default="corpus/realspeech")
    ap.add_argument("--split", default="realspeech_train")
    a = ap.parse_args(argv)
    cache = list(outputs(realspeech.read_labels(a.labels, a.split), a.model))
    print(f"{len(cache)} utterances")
    D = P.DEFAULT_CLOSURES
    grid = [D, D._replace(event_act=1.01)]                      # event_act 1.01: no closure events
    grid += [D._replace(event_act=act, event_joint=joint)
             for act, joint in ((0.6, 0.12), (0.3, 0.08), (0.3, 0.1), (0.3, 0.15), (0.3, 0.2))]
    grid += [D._replace(event_hold_max=h, event_ramp=r) for h, r in ((1, 2), (3, 2), (2, 4), (99, 4))]
    grid += [D._replace(sharpen=k) for k in (1.0, 2.0, 4.0)]
    grid += [D._replace(min_run=6), D._replace(snap_peak=0.6), D._replace(snap_peak=0.8)]
    for cs in grid:
        s = kit(cache, closures=cs)
        print(f"{cs}: shape {s['shape']:.3f} closure {s['closure']:.3f} "
              f"false {s['false_closure']:.3f} rest {s['rest']:.3f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
