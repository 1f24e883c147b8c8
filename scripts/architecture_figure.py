"""docs/architecture.png: the stages of visemenet_core as folders/modules, data flowing left to
right, and what ships in the Blender add-on.   .venv/bin/python scripts/architecture_figure.py"""
import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# (label, module(s), x, y); arrows follow the list order within each row
MAIN = [("audio", "audio.py", 0), ("65 features / 10 ms", "features.py", 1),
        ("engine (numpy | torch)", "inference.py, engine.py\ntorch_engine.py", 2),
        ("dense curves 100 fps", "postprocess.py", 3), ("keys on scene frames", "keys/", 4),
        ("Animation", "result.py", 5), ("Blender / files", "blender_addon/\nexporters.py", 6)]
SIDE = [("transcript mode", "align.py -> procedural/", 3, -1.3),
        ("training (not shipped)", "training/ -> model files\ncorpus, tts, train", 2, 1.4),
        ("tables", "schema.py, rigmap.py\nrig_templates/", 5, 1.4),
        ("real-speech measures", "mouth_measures.py\nevaluate.py", 5, -1.3)]


def box(ax, x, y, title, body, colour):
    ax.add_patch(plt.Rectangle((x - 0.45, y - 0.42), 0.9, 0.84, fc=colour, ec="0.3", lw=0.8))
    ax.text(x, y + 0.17, title, ha="center", va="center", fontsize=8.5, weight="bold")
    ax.text(x, y - 0.14, body, ha="center", va="center", fontsize=7, family="monospace")


def main():
    fig, ax = plt.subplots(figsize=(13, 4.2))
    for i, (t, b, x) in enumerate(MAIN):
        box(ax, x, 0, t, b, "#dbe9f6" if x < 6 else "#f6e7d2")
        if i:
            ax.annotate("", (x - 0.45, 0), (x - 0.55, 0), arrowprops=dict(arrowstyle="->", lw=1.2))
    for t, b, x, y in SIDE:
        box(ax, x, y, t, b, "#eeeeee" if "training" in t else "#e3f2e1")
    ax.annotate("", (3, -0.42), (3, -0.88), arrowprops=dict(arrowstyle="->", lw=1))
    ax.annotate("", (2, 0.42), (2, 0.98), arrowprops=dict(arrowstyle="->", lw=1, ls="--"))
    ax.text(3.5, -2.05, "pipeline.py runs the top row; the add-on zip carries visemenet_core minus "
            "training/ and the torch code (build_addon.py); data flows core -> add-on, never back",
            ha="center", fontsize=8)
    ax.set_xlim(-0.6, 6.6)
    ax.set_ylim(-2.3, 2.0)
    ax.axis("off")
    fig.tight_layout()
    out = os.path.join(ROOT, "docs", "architecture.png")
    fig.savefig(out, dpi=110)
    print(out)


if __name__ == "__main__":
    main()
