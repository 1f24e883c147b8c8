"""docs/real_dev_mouths.png: one held-out real utterance, the mouth each method shows per 10 ms
frame (Hanna-Barbera letters, as the real-speech kit reads them) under its forced alignment.

    .venv/bin/python scripts/real_dev_figure.py [--labels corpus/realspeech] [--utt N]
        [--previous runs/main6/visemenet_default.json]
"""
import argparse
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import features, mouth_measures as mm, pipeline  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core.procedural import animator  # noqa: E402
from visemenet_core.training.corpus import realspeech  # noqa: E402
import mouth_figures  # noqa: E402  (scripts/, beside this file)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--labels", default=os.path.join(ROOT, "corpus", "realspeech"))
    ap.add_argument("--utt", type=int, default=0)
    ap.add_argument("--seconds", type=float, default=4.0)
    ap.add_argument("--previous", default=os.path.join(ROOT, "runs", "main6", "visemenet_default.json"))
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "real_dev_mouths.png"))
    a = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ln = [l for l in realspeech.read_labels(a.labels, "realspeech_dev") if l["route"] == "transcript"][a.utt]
    gold = realspeech.phones_of(ln["gold_phones"])
    x = load(realspeech.audio_path(ln)).samples
    T = min(features.n_frames(len(x)), int(a.seconds * 100))
    rows = [("transcript mode (targets)", animator.animate(gold, x, 16000).dense),
            ("packaged model", pipeline.animate(x, 16000, keys=False).dense),
            ("previous model", pipeline.animate(x, 16000, model=a.previous, keys=False).dense)]
    truth = mm.truth_track(gold, T)
    fig, ax = plt.subplots(figsize=(14, 3.2))
    colours = mouth_figures.colours(plt)
    for r, (name, dense) in enumerate(rows):
        bits = mm.mouth_track(dense[:T])
        scored, agrees = mm.shape_frames(truth, bits)
        for t in range(T):
            m = mm.MOUTHS[int(np.log2(bits[t]))]
            ok = agrees[t] or not scored[t]
            ax.add_patch(plt.Rectangle((t / 100, r), 0.01, 0.8, color=colours[m], alpha=1 if ok else 0.35))
        ax.text(-0.02, r + 0.4, name, ha="right", va="center", fontsize=9)
    mouth_figures.finish(fig, ax, plt, gold, 0.0, T / 100, 3.15,
                         f"{ln['speaker']} (held out): the mouth shown per frame; faded = disagrees "
                         f"with the phone within +-40 ms", a.out)


if __name__ == "__main__":
    main()
