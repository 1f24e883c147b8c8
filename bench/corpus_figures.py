"""docs/corpus_<engine>.png: one corpus utterance per engine (and one real prompt) rendered the way
the builder renders it: spectrogram with the phone boundaries, and the target curves under it.

    .venv/bin/python bench/corpus_figures.py [--out docs]
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from visemenet_core.training.corpus import build as B  # noqa: E402
from visemenet_core.schema import CHANNELS, N_VISEMES, PHONEME_GROUPS  # noqa: E402

CASES = (
    ("festival", {"engine": "festival", "voice": "kal_diphone", "variant": "", "language": "en"},
     "Bin blue at f two now, please."),
    ("flite", {"engine": "flite", "voice": "slt", "variant": "", "language": "en"},
     "A thin film of oil keeps the machine from freezing."),
    ("espeak", {"engine": "espeak", "voice": "en-us", "variant": "f3", "language": "en"},
     "We should measure the church bells by their weight."),
    ("espeak_de", {"engine": "espeak", "voice": "de", "variant": "", "language": "de"},
     "Viele Menschen sind unglücklich, weil sie nicht abstrahieren können."),
)


def spec_of(case, voice, text):
    return {"kind": "tts", "id": f"figure-{case}", "split": "figure", "text": text,
            "text_source": "figure", "rate_factor": 1.0, "pitch": 0.0,
            "augmentation": {"gain": {"kind": "normal", "level_dbfs": -20.0}, "floor_dbfs": -70.0,
                             "floor_seed": 1}, **voice}


def real_spec():
    p = next(p for p in B.asterisk_prompts() if p["name"] == "agent-alreadyon")
    return {"kind": "real", "id": "figure-real", "split": "figure", "engine": "human",
            "voice": "asterisk_allison", "variant": "", "language": "en", "text": p["text"],
            "text_source": "asterisk", "wav": p["wav"], "prompt": p["name"], "rate_factor": 1.0,
            "pitch": 0.0, "augmentation": {}}


def plot(res, title, path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    x, phones, a = res["audio"], res["phones"], res["arrays"]
    rig = a["rig"].astype(np.float32)
    T = rig.shape[0]
    t = np.arange(T) / 100.0
    fig, (ax0, ax1, ax2) = plt.subplots(3, 1, figsize=(12, 8), sharex=True,
                                        gridspec_kw={"height_ratios": [3, 3, 1.2]})
    ax0.specgram(x + 1e-7, NFFT=400, Fs=16000, noverlap=240, cmap="magma")
    ax0.set_ylabel("Hz")
    ax0.set_title(title, fontsize=10)
    for p in phones:
        ax0.axvline(p.start, color="c", lw=0.6)
        ax0.text((p.start + p.end) / 2, 7400, p.label, color="w", ha="center", va="top", fontsize=7)
    top = np.argsort(-rig[:, :N_VISEMES].max(axis=0))[:8]
    for i in top:
        ax1.plot(t, rig[:, i], lw=1.2, label=CHANNELS[i])
    for i in (CHANNELS.index("lips_MMM"), CHANNELS.index("tongue_LNTD")):
        ax1.plot(t, rig[:, i], lw=0.8, ls="--", label=CHANNELS[i])
    for name in ("JA", "LI"):
        ax1.plot(t, rig[:, CHANNELS.index(name)], lw=1.6, color="k" if name == "JA" else "grey",
                 label=name)
    ax1.set_ylim(0, 1.05)
    ax1.set_ylabel("target curve")
    ax1.legend(fontsize=7, ncol=7, loc="upper right")
    g = a["groups"].astype(int)
    ax2.imshow(g[None, :], aspect="auto", cmap="tab20", extent=(0, T / 100.0, 0, 1),
               interpolation="nearest")
    for k in range(1, T):
        if g[k] != g[k - 1] or k == 1:
            ax2.text(k / 100.0, 0.5, PHONEME_GROUPS[g[k]], fontsize=6, va="center", rotation=90)
    ax2.set_yticks([])
    ax2.set_xlabel("seconds (frame t at 0.01 t)")
    ax2.set_ylabel("group")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "..", "docs"))
    args = ap.parse_args()
    for case, voice, text in CASES:
        res = B.render_utterance(spec_of(case, voice, text), keep_audio=True)
        name = f"{voice['engine']}:{voice['voice']}{'+' + voice['variant'] if voice['variant'] else ''}"
        plot(res, f"{name}: {text}", os.path.join(args.out, f"corpus_{case}.png"))
    res = B.render_utterance(real_spec(), keep_audio=True)
    plot(res, "real speech (asterisk prompt, pocketsphinx alignment): " + res["line"]["text"],
         os.path.join(args.out, "corpus_real.png"))
    print("wrote", ", ".join(f"corpus_{c}.png" for c, _, _ in CASES), "corpus_real.png")


if __name__ == "__main__":
    main()
