"""docs/closure_lead.png: prompts trimmed to their first P's release, where the closure's silence
lies before the clip, with and without round 33's lead events (postprocess step 4c; docs/model.md
round 33).

    .venv/bin/python scripts/closure_lead_figure.py [--labels corpus/realspeech_debian2]
        [--speaker asterisk-it-IT-m-Carlo] [--n 4]

One panel per prompt (the first --n of the speaker's realspeech_dev prompts that open with a
bilabial the lead events close and the curves without them leave open), its first 250 ms: the
packaged model's MBP activation and its product with the group stage's MBP posterior against
step 4's joint gate and the dip gate step 4c takes, and the MBP curve an animator gets with the
lead events on and off. The shaded span is where the kit counts the bilabial (its phone +- 30 ms).
"""
import argparse
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "bench"))

from visemenet_core import features, mouth_measures as mm, pipeline, postprocess as P  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core.schema import CHANNEL_INDEX  # noqa: E402
from visemenet_core.training.corpus import realspeech  # noqa: E402
from closure_runs import bilabial_context  # noqa: E402

SECONDS = 0.25
MBP = CHANNEL_INDEX["MBP"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--labels", default=os.path.join(ROOT, "corpus", "realspeech_debian2"))
    ap.add_argument("--speaker", default="asterisk-it-IT-m-Carlo")
    ap.add_argument("--n", type=int, default=4)
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "closure_lead.png"))
    a = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    eng = pipeline.get_engine(None)
    cs = eng.model.closures
    if not cs.lead_frames:
        sys.exit("the packaged model has its lead events off (closures.lead_frames 0): nothing to show")
    shown = []
    for ln in realspeech.read_labels(a.labels, "realspeech_dev"):
        rows = realspeech.truth_rows(ln) if ln["speaker"] == a.speaker else None
        if not rows:
            continue
        allp = realspeech.phones_of(rows)
        first = next((i for i, p in enumerate(allp) if mm.phone_key(p.label)), None)
        if (first is None or mm.phone_key(allp[first].label) not in mm.CLOSURE_PHONES
                or bilabial_context(allp, first) != "clip start"):
            continue
        phones = [p for p in allp if mm.phone_key(p.label)]
        feats = features.compute(load(realspeech.audio_path(ln)).samples)
        out = eng.run(feats, outputs=("z", "a", "v", "j"))
        level = features.level(feats)
        on = P.to_dense(out, eng.model.thresholds, cs, level=level)[:, MBP]
        off = P.to_dense(out, eng.model.thresholds, cs._replace(lead_frames=0), level=level)[:, MBP]
        a0, b0 = mm._bilabial_spans(phones[:1], len(on), 100)[0]
        if (on[a0:b0] >= mm.CLOSED).any() and not (off[a0:b0] >= mm.CLOSED).any():
            shown.append((ln, phones, out, on, off, (a0, b0)))
        if len(shown) == a.n:
            break
    if not shown:
        sys.exit(f"{a.labels}: no {a.speaker} prompt opens with a bilabial that only the lead events close")
    fig, axes = plt.subplots(1, len(shown), figsize=(3.2 * len(shown), 3.2), sharey=True, squeeze=False)
    n = int(SECONDS * 100)
    t = np.arange(n) / 100.0
    for ax, (ln, phones, out, on, off, (a0, b0)) in zip(axes[0], shown):
        act = np.asarray(out["a"])[:n, MBP]
        joint = act * P.group_posteriors(out["z"])[:n, P.MBP_GROUP]
        ax.axvspan(a0 / 100.0, b0 / 100.0, color="tab:red", alpha=0.12, lw=0)
        ax.plot(t, act, color="tab:blue", lw=1, label="MBP activation")
        ax.plot(t, joint, color="tab:purple", lw=1, label="activation x MBP group posterior")
        ax.axhline(cs.event_joint, color="tab:purple", ls="--", lw=0.8, label=f"joint gate {cs.event_joint:g}")
        ax.axhline(cs.dip_joint, color="tab:orange", ls="--", lw=0.8,
                   label=f"first {cs.lead_frames} frames: {cs.dip_joint:g}")
        ax.plot(t, on[:n], color="tab:red", lw=2.5, label="MBP curve (installed)")
        ax.plot(t, off[:n], color="black", ls=":", lw=1.5, label="MBP curve, no lead events")
        for p in phones:
            if p.start < SECONDS:
                ax.text((p.start + min(p.end, SECONDS)) / 2, 1.07, p.label, ha="center", fontsize=8)
                ax.axvline(p.start, color="0.85", lw=0.5, zorder=0)
        ax.set_title(f"{os.path.basename(ln['file'])}: \"{ln.get('text', '')[:18]}...\"", fontsize=8)
        ax.set_xlabel("seconds from the clip's start")
        ax.set_ylim(0, 1.15)
    axes[0][0].legend(fontsize=6, loc="center right")
    fig.suptitle(f"{shown[0][0]['speaker']} (held out): prompts trimmed to their first P's release",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(a.out)


if __name__ == "__main__":
    main()
