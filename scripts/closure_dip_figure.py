"""docs/closure_dip.png: a lip closure that the audio shows and the network half hears, with and
without round 30's closure events in level dips (postprocess step 4b; docs/model.md round 30).

    .venv/bin/python scripts/closure_dip_figure.py [--labels corpus/realspeech]
        [--file cold_corpus3] [--start 11.15] [--seconds 0.55]

Top: the frame level (features.level, dB under the window's loudest frame) with the frames that
postprocess.level_dips marks. Bottom: the packaged model's MBP activation and its product with the
group stage's MBP posterior (the closure events' evidence) against the two joint gates, and the
MBP curve an animator gets with the dip events off and on. Phones of the gold alignment on top.
"""
import argparse
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import features, mouth_measures as mm, pipeline, postprocess as P  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core.schema import CHANNEL_INDEX  # noqa: E402
from visemenet_core.training.corpus import realspeech  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--labels", default=os.path.join(ROOT, "corpus", "realspeech"))
    ap.add_argument("--file", default="cold_corpus3", help="a dev utterance's file name contains this")
    ap.add_argument("--start", type=float, default=11.15)
    ap.add_argument("--seconds", type=float, default=0.55)
    ap.add_argument("--out", default=os.path.join(ROOT, "docs", "closure_dip.png"))
    a = ap.parse_args()
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    found = [l for l in realspeech.read_labels(a.labels, "realspeech_dev")
             if l.get("gold_phones") and a.file in l["file"]]
    if not found:
        sys.exit(f"{a.labels}: no gold-labelled realspeech_dev utterance whose file contains "
                 f"{a.file!r}; pass --file with part of a file name from its labels.jsonl")
    ln = found[0]
    gold = realspeech.phones_of(ln["gold_phones"])
    feats = features.compute(load(realspeech.audio_path(ln)).samples)
    eng = pipeline.get_engine(None)
    out = eng.run(feats, outputs=("z", "a", "v", "j"))
    level = features.level(feats)
    cs = eng.model.closures
    on = P.to_dense(out, eng.model.thresholds, cs, level=level)[:, CHANNEL_INDEX["MBP"]]
    off = P.to_dense(out, eng.model.thresholds, cs._replace(dip_db=0.0), level=level)[:, CHANNEL_INDEX["MBP"]]
    act = np.asarray(out["a"])[:, CHANNEL_INDEX["MBP"]]
    joint = act * P.group_posteriors(out["z"])[:, P.MBP_GROUP]    # as step 4 reads it
    dips = P.level_dips(level, cs.dip_db, cs.dip_window)

    f0, f1 = int(a.start * 100), int((a.start + a.seconds) * 100)
    t = np.arange(f0, f1) / 100.0
    db = (level[f0:f1] - level[f0:f1].max()) * 10.0 / np.log(10.0)
    fig, (top, bot) = plt.subplots(2, 1, figsize=(8, 5), sharex=True, gridspec_kw={"height_ratios": [1, 1.6]})
    top.plot(t, db, color="0.2", lw=1.2, label="frame level (dB)")
    for k in np.flatnonzero(dips[f0:f1]):
        top.axvspan(t[k] - 0.005, t[k] + 0.005, color="tab:orange", alpha=0.35, lw=0)
    top.set_ylabel("dB")
    top.plot([], [], color="tab:orange", alpha=0.35, lw=6, label=f"level dip ({cs.dip_db:g} dB, {cs.dip_window * 10} ms)")
    top.legend(fontsize=8, loc="lower left")
    for p in gold:
        if a.start <= p.start < a.start + a.seconds and mm.phone_key(p.label):
            bil = mm.phone_key(p.label) in ("M", "B", "P")
            top.text((p.start + p.end) / 2, 1.5, p.label, ha="center", fontsize=8,
                     color="tab:red" if bil else "0.2", weight="bold" if bil else "normal")
            for ax in (top, bot):
                ax.axvline(p.start, color="0.85", lw=0.5, zorder=0)
    top.set_ylim(db.min() - 2, 5)
    bot.plot(t, act[f0:f1], color="tab:blue", lw=1, label="MBP activation")
    bot.plot(t, joint[f0:f1], color="tab:purple", lw=1, label="activation x MBP group posterior")
    bot.axhline(cs.event_joint, color="tab:purple", ls="--", lw=0.8, label=f"joint gate {cs.event_joint:g}")
    bot.axhline(cs.dip_joint, color="tab:orange", ls="--", lw=0.8, label=f"joint gate in a dip {cs.dip_joint:g}")
    bot.plot(t, on[f0:f1], color="tab:red", lw=2.5, label="MBP curve (installed)")
    bot.plot(t, off[f0:f1], color="black", ls=":", lw=1.5, label="MBP curve, no dip events")
    bot.set_ylim(0, 1.05)
    bot.set_xlabel("seconds")
    bot.legend(fontsize=7, loc="upper right", ncol=2)
    top.set_title(f"{ln['speaker']}, {os.path.basename(ln['file'])}: a closure the audio shows", fontsize=10)
    fig.tight_layout()
    fig.savefig(a.out, dpi=110)
    print(a.out)


if __name__ == "__main__":
    main()
