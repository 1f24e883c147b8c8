"""The espeak_dtw label route measured where the truth is known (issue 13).

    nice .venv/bin/python bench/dtw_route.py [--labels corpus/realspeech] [--limit N] [--json F]
                                             [--reference espeak|festival]

Runs the route (visemenet_core/training/corpus/dtw_align.py: espeak-ng en-us rendering of the
transcript, DTW onto the real audio; --reference festival: festival's English diphone voices
instead, dtw_align.FESTIVAL_VOICES) on every transcribed English utterance of a `label-real`
folder and scores it against that utterance's pocketsphinx alignment (`gold_phones`):
  * the kit's measures (mouth_measures) of the procedural animator's curves from the DTW phones,
    next to the same for the recognised route (`recognised_phones`) and transcript mode (gold);
  * boundary error: |start difference| of the phones both sequences share (edit-matched labels),
    median and share within 50 ms;
  * silver_ceiling: the other way round, transcript mode's curves (gold) scored with the DTW
    phones as truth: what a model as good as the forced alignment scores where the route's own
    labels are the truth, as on the held-out Debian voice (real_dev.py), i.e. that row's ceiling.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import features, mouth_measures as mm, safe_io  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core.procedural import animator  # noqa: E402
from visemenet_core.training.corpus import dtw_align, realspeech  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--labels", default="corpus/realspeech")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--reference", choices=dtw_align.REFERENCES, default="espeak",
                    help="the renderings warped onto the audio (default espeak)")
    a = ap.parse_args(argv)
    route = f"{a.reference}_dtw"
    lines = [ln for ln in realspeech.read_labels(a.labels) if ln.get("gold_phones") and ln["text"]]
    lines = lines[:a.limit] if a.limit else lines
    counts = {k: mm.MouthCounts() for k in (route, "recognised", "transcript", "silver_ceiling")}
    errs, failed, costs, t0 = [], [], [], time.time()
    for ln in lines:
        x = load(realspeech.audio_path(ln)).samples
        T = features.n_frames(len(x))
        gold = realspeech.phones_of(ln["gold_phones"])
        try:
            al = dtw_align.align(x, ln["text"], "en", reference=a.reference)
        except dtw_align.DtwError as ex:
            failed.append((ln["file"], str(ex)))
            continue
        costs.append(al.cost)
        counts[route].add(mm.measure_curves(gold, animator.animate(al.phones, x, 16000, n_frames=T).dense))
        gold_curves = animator.animate(gold, x, 16000, n_frames=T).dense
        counts["transcript"].add(mm.measure_curves(gold, gold_curves))
        counts["silver_ceiling"].add(mm.measure_curves(al.phones, gold_curves))
        rec = realspeech.phones_of(ln.get("recognised_phones") or [])
        counts["recognised"].add(mm.measure_curves(gold, animator.animate(rec, x, 16000, n_frames=T).dense))
        errs.append(dtw_align.boundary_errors(al.phones, gold))
    e = np.concatenate(errs) if errs else np.zeros(0)
    out = {"reference": a.reference, "utterances": len(lines) - len(failed), "failed": failed,
           "boundary_median_ms": round(float(np.median(e)) * 1000, 1) if len(e) else None,
           "boundary_within_50ms": round(float(np.mean(e <= 0.05)), 4) if len(e) else None,
           "matched_boundaries": int(len(e)), "cost_median": round(float(np.median(costs)), 3),
           "seconds": round(time.time() - t0, 1),
           **{k: c.scores() for k, c in counts.items()}}
    print(json.dumps(out, indent=1))
    if a.json:
        safe_io.write_text(a.json, json.dumps(out, indent=1))      # atomic
    return 0


if __name__ == "__main__":
    sys.exit(main())
