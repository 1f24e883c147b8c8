"""Docs PNGs for the procedural animator and the landmark model (matplotlib):
  docs/animator_curves.png     one sentence's viseme/co-articulation/JA-LI curves over its waveform
  docs/viseme_landmarks.png    contact sheet: the 20 visemes as landmark drawings
  docs/keys_poses.png          examples/hello.wav: the network's curves and the keys of the POSES
                               and NORMAL Key Density presets on 24 fps frames
Run: .venv/bin/python scripts/make_docs.py
"""
import os
import sys

import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from visemenet_core import landmarks as L  # noqa: E402
from visemenet_core.procedural import animator  # noqa: E402
from visemenet_core.schema import CHANNEL_INDEX, COARTIC, VISEMES  # noqa: E402
from visemenet_core.training.tts import Voice, synthesize  # noqa: E402

DOCS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "docs")


def curves_png(path):
    r = synthesize(Voice("flite", "slt"), "Bob made a map of the moon, and we saw it shine.")
    a = animator.animate(r.phones, r.samples)
    t = np.arange(a.n_frames) / 100.0
    fig, ax = plt.subplots(4, 1, figsize=(13, 9), sharex=True,
                           gridspec_kw={"height_ratios": [1, 2.2, 1.2, 0.8]})
    ax[0].plot(np.arange(len(r.samples)) / 16000, r.samples, lw=0.4, color="0.3")
    for p in r.phones:
        ax[0].axvline(p.start, color="tab:blue", lw=0.3)
        if p.label not in ("pau",):
            ax[0].text((p.start + p.end) / 2, 0.9 * np.abs(r.samples).max(), p.label, ha="center",
                       fontsize=7)
    ax[0].set_ylabel("audio")
    cmap = plt.get_cmap("tab20")
    for i, v in enumerate(VISEMES):
        y = a.dense[:, i]
        if y.max() > 0.05:
            ax[1].plot(t, y, color=cmap(i), label=v, lw=1.3)
    ax[1].legend(ncol=10, fontsize=7, loc="upper right")
    ax[1].set_ylabel("visemes")
    for j, c in enumerate(COARTIC):
        y = a.dense[:, CHANNEL_INDEX[c]]
        if y.max() > 0.05:
            ax[2].plot(t, y, label=c, lw=1.2)
    ax[2].legend(ncol=5, fontsize=7, loc="upper right")
    ax[2].set_ylabel("co-articulation")
    ax[3].plot(t, a.dense[:, CHANNEL_INDEX["JA"]], label="JA (jaw)")
    ax[3].plot(t, a.dense[:, CHANNEL_INDEX["LI"]], label="LI (lip)")
    ax[3].legend(fontsize=7)
    ax[3].set_xlabel("seconds")
    fig.suptitle("Procedural JALI animator: flite slt, 'Bob made a map of the moon, and we saw it shine.'")
    fig.tight_layout()
    fig.savefig(path, dpi=90)


def _draw(ax, pts, title):
    segs = [range(0, 9), range(9, 13), range(13, 18)]
    for s in segs:
        ax.plot(pts[list(s), 0], pts[list(s), 1], "k-", lw=1)
    outer = list(range(18, 30)) + [18]
    inner = list(range(30, 38)) + [30]
    ax.fill(pts[outer, 0], pts[outer, 1], color="#d77", alpha=0.6)
    ax.fill(pts[inner, 0], pts[inner, 1], color="#311")
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color="k")
    ax.set_title(title, fontsize=9)
    ax.set_xlim(-1, 1)
    ax.set_ylim(-1.15, 1.1)
    ax.set_aspect("equal")
    ax.axis("off")


def contact_sheet_png(path):
    fig, axes = plt.subplots(3, 7, figsize=(14, 7))
    rest = np.zeros((1, 31), np.float32)
    rest[0, -2:] = 0.5
    _draw(axes.flat[0], L.absolute(L.rig_to_landmarks(rest))[0], "rest")
    for i, v in enumerate(VISEMES):
        d = rest.copy()
        d[0, i] = 1.0
        _draw(axes.flat[i + 1], L.absolute(L.rig_to_landmarks(d))[0], v)
    fig.suptitle("The 20 JALI visemes on the 38-landmark lower face (JA = LI = 0.5)")
    fig.tight_layout()
    fig.savefig(path, dpi=80)


def keys_png(path, channels=("MBP", "Ah", "lips_WA_PEDAL", "JA"), fps=24):
    from visemenet_core import pipeline
    from visemenet_core.keys import bezier, reduce as keyreduce
    root = os.path.dirname(DOCS)
    a = pipeline.animate(os.path.join(root, "examples", "hello.wav"), keys=False)
    t = np.arange(a.n_frames) / 100.0
    fig, ax = plt.subplots(len(channels), 1, figsize=(13, 2.2 * len(channels)), sharex=True)
    counts = {}
    for name in ("NORMAL", "POSES"):
        d = keyreduce.DENSITIES[name]
        counts[name] = keyreduce.reduce_curves(a.dense, 100, d.tolerance, poses=d.poses,
                                               scene_fps=fps)
    for i, c in enumerate(channels):
        j = CHANNEL_INDEX[c]
        ax[i].plot(t, a.dense[:, j], color="0.6", lw=3, label="network curve (100 fps)")
        for name, col in (("NORMAL", "tab:blue"), ("POSES", "tab:red")):
            k = counts[name][j]
            ax[i].plot(t, bezier.evaluate_keys(k, t), color=col, lw=1,
                       label=f"{name}: {len(k)} keys")
            ax[i].plot(k[:, 0], k[:, 1], "o", color=col, ms=4 if name == "POSES" else 2.5)
        ax[i].set_ylabel(c)
        ax[i].legend(fontsize=7, loc="upper right")
    n = {k: sum(len(x) for x in v) for k, v in counts.items()}
    ax[-1].set_xlabel("seconds")
    fig.suptitle(f"examples/hello.wav ({a.duration:.1f} s), keys on {fps} fps frames over all 31 "
                 f"channels: NORMAL (within 0.03) {n['NORMAL']} keys, POSES {n['POSES']} keys")
    fig.tight_layout()
    fig.savefig(path, dpi=80)


if __name__ == "__main__":
    os.makedirs(DOCS, exist_ok=True)
    curves_png(os.path.join(DOCS, "animator_curves.png"))
    contact_sheet_png(os.path.join(DOCS, "viseme_landmarks.png"))
    keys_png(os.path.join(DOCS, "keys_poses.png"))
    print("wrote docs/animator_curves.png, docs/viseme_landmarks.png, docs/keys_poses.png")
