"""docs/chart_frames.png: the Rhubarb chart's mouths for one held-out real utterance, before and
after round 29: the minimum hold grown into the next shape or centred, and the chart on 24 fps
scene frames read at each frame's start or by hold_frames (issue 13, docs/model.md round 29).

    .venv/bin/python scripts/chart_frames_figure.py [--labels corpus/realspeech] [--utt N]
        [--start S] [--seconds 3]
"""
import argparse
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import features, mouth_measures as mm, pipeline, rigmap  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core.keys.frames import hold_frames, scene_grid  # noqa: E402
from visemenet_core.training.corpus import realspeech  # noqa: E402
import mouth_figures  # noqa: E402  (scripts/, beside this file)


def chart(dense, centre: bool) -> np.ndarray:
    """(T, 9) the rhubarb template's one-hot shapes, with the centred or the old minimum hold."""
    t = rigmap.get("rhubarb")
    hold = rigmap.hold_runs
    rigmap.hold_runs = lambda c, h, keep=frozenset(), centre_=True: hold(c, h, keep, centre)
    try:
        return rigmap.apply_template(t, dense)
    finally:
        rigmap.hold_runs = hold


def on_frames(onehot, T, fps, new: bool) -> np.ndarray:
    """The chart on scene frames, read back as (T,) shape indices at 100 fps."""
    g = scene_grid((T - 1) / 100, fps, 1.0, 1.0)
    per = hold_frames(onehot, 100, g, 1.0 / fps) if new else \
        onehot[np.clip(np.floor(g * 100 + 1e-6).astype(int), 0, T - 1)]
    k = np.clip(np.floor(np.arange(T) / 100 * fps + 1e-6).astype(int), 0, len(g) - 1)
    return np.argmax(per, axis=1)[k]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--labels", default=os.path.join(ROOT, "corpus", "realspeech"))
    ap.add_argument("--utt", type=int, default=0)
    ap.add_argument("--start", type=float, default=0.0)
    ap.add_argument("--seconds", type=float, default=3.0)
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "chart_frames.png"))
    a = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ln = [l for l in realspeech.read_labels(a.labels, "realspeech_dev") if l.get("gold_phones")][a.utt]
    gold = realspeech.phones_of(ln["gold_phones"])
    x = load(realspeech.audio_path(ln)).samples
    T = features.n_frames(len(x))
    dense = pipeline.animate(x, 16000, keys=False).dense[:T]
    old, new = chart(dense, False), chart(dense, True)
    letters = rigmap.get("rhubarb").targets
    rows = [("100 fps, hold into the next shape (before)", np.argmax(old, axis=1)),
            ("100 fps, hold centred (now)", np.argmax(new, axis=1)),
            ("24 fps, shape at each frame's start (before)", on_frames(old, T, 24.0, False)),
            ("24 fps, frames by hold_frames, centred (now)", on_frames(new, T, 24.0, True))]
    truth = mm.truth_track(gold, T)
    t0, t1 = int(a.start * 100), min(T, int((a.start + a.seconds) * 100))
    fig, ax = plt.subplots(figsize=(14, 3.4))
    colours = mouth_figures.colours(plt)
    for r, (name, shapes) in enumerate(reversed(rows)):
        bits = np.array([mm.mask(letters[k]) for k in shapes])
        scored, agrees = mm.shape_frames(truth, bits)
        for t in range(t0, t1):
            ok = agrees[t] or not scored[t]
            ax.add_patch(plt.Rectangle((t / 100, r), 0.01, 0.8, color=colours[letters[shapes[t]]],
                                       alpha=1 if ok else 0.3, lw=0))
        ax.text(t0 / 100 - 0.02, r + 0.4, name, ha="right", va="center", fontsize=9)
        c = mm.measure_mouths(gold, bits)
        ax.text(t1 / 100 + 0.02, r + 0.4, f"clip: shape {c.scores()['shape']:.3f}, "
                f"{c.closure_hit}/{c.closure_n} closures", ha="left", va="center", fontsize=8)
    mouth_figures.finish(fig, ax, plt, gold, t0 / 100, t1 / 100, 4.1,
                         f"{ln['speaker']} (held out), the packaged model through the Rhubarb "
                         f"chart; faded = disagrees with the phone within +-40 ms (A = lips closed)",
                         a.out)


if __name__ == "__main__":
    main()
