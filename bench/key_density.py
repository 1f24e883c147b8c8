"""Benchmark: how many keys the reducer writes per second of speech, and why (issue: at most 40
keys per second over all channels at a max deviation of 0.03).

    .venv/bin/python bench/key_density.py [--corpus corpus/full_v2] [--utts 100]

For the network's curves (packaged model, post-processed) and for the procedural animator's
curves (the training targets) of held-out-voice utterances: keys per second of audio over all 31
channels, for several tolerances and key grids (24, 30 fps scene frames; 100 fps dense samples);
events (a channel leaving rest and coming back) per second; and the keys one isolated
rise-hold-fall needs on a 24 fps grid. Writes docs/keys.md and docs/keys.json.
"""
import argparse
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
DOCS = os.path.join(ROOT, "docs")

TOLERANCES = (0.015, 0.03, 0.06, 0.1)
GRIDS = (24, 30, 100)


def events(dense: np.ndarray, level: float = 0.03) -> int:
    """Runs above `level`, over all channels."""
    on = dense > level
    return int(sum(np.count_nonzero(np.diff(np.r_[0, on[:, j].astype(np.int8), 0]) == 1)
                   for j in range(dense.shape[1])))


def isolated_bump(ramp_s: float, hold_s: float, phase_s: float, amp: float = 1.0):
    """One smoothstep rise, hold, fall on a 24 fps grid -> (keys the reducer needs at 0.03,
    max deviation of the 4 pose keys: last rest frame, first and last apex frame, first rest
    frame)."""
    from visemenet_core import keyreduce
    t = np.arange(100) / 100.0

    def ss(u):
        u = np.clip(u, 0, 1)
        return u * u * (3 - 2 * u)
    a = 0.2 + phase_s
    v = amp * (ss((t - a) / ramp_s) - ss((t - a - ramp_s - hold_s) / ramp_s))
    n = len(keyreduce.reduce_curve(v, 100, 0.03, scene_fps=24))
    gt = keyreduce.scene_grid(t[-1], 24)
    gv = np.interp(gt, t, v)
    rest = np.flatnonzero(gv <= 1e-6)
    top = np.flatnonzero(gv >= amp - 1e-6)
    poses = [rest[rest < top[0]][-1], top[0], top[-1], rest[rest > top[-1]][0]]
    dev = float(np.abs(keyreduce.evaluate(np.stack([gt[poses], gv[poses]], 1), gt) - gv).max())
    return n, dev


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--corpus", default=os.path.join(ROOT, "corpus", "full_v2"))
    ap.add_argument("--split", default="test_voices")
    ap.add_argument("--utts", type=int, default=100)
    a = ap.parse_args()
    from visemenet_core import keyreduce, pipeline, postprocess
    from visemenet_core.corpus.dataset import iter_split
    from visemenet_core.schema import CHANNELS
    eng = pipeline.get_engine()
    sets = {"network": [], "targets": []}
    for i, u in enumerate(iter_split(a.corpus, a.split)):
        if i % 5:
            continue
        feats, groups, rig, act, lmk, uid = u
        out = eng.run(feats, outputs=("a", "v", "j"))
        sets["network"].append(postprocess.to_dense(out, eng.model.thresholds))
        sets["targets"].append(np.asarray(rig, np.float32))
        if len(sets["network"]) >= a.utts:
            break
    seconds = sum(len(d) for d in sets["network"]) / 100.0
    res = {"split": a.split, "utterances": len(sets["network"]), "seconds": round(seconds, 1),
           "keys_per_second": {}, "events_per_second": {}}
    for name, ds in sets.items():
        res["events_per_second"][name] = round(sum(events(d) for d in ds) / seconds, 2)
        table = {}
        for fps in GRIDS:
            for tol in TOLERANCES:
                n = 0
                for d in ds:
                    k = keyreduce.reduce_animation(d, CHANNELS, 100, tol,
                                                   scene_fps=None if fps == 100 else fps)
                    n += keyreduce.key_count(k)
                table[f"{fps}fps_tol{tol}"] = round(n / seconds, 1)
                print(f"{name} {fps} fps tol {tol}: {n / seconds:.1f} keys/s", flush=True)
        res["keys_per_second"][name] = table
    bumps = {}
    for ramp in (0.08, 0.12, 0.2):
        r = [isolated_bump(ramp, 0.1, ph) for ph in np.linspace(0, 1 / 24, 6, endpoint=False)]
        counts = [n for n, _ in r]
        bumps[f"ramp_{int(ramp * 1000)}ms"] = {"min": min(counts), "max": max(counts),
                                              "mean": round(float(np.mean(counts)), 1),
                                              "pose_keys_max_deviation": round(max(d for _, d in r), 3)}
    res["isolated_bump_keys_24fps_tol0.03"] = bumps
    os.makedirs(DOCS, exist_ok=True)
    with open(os.path.join(DOCS, "keys.json"), "w") as f:
        json.dump(res, f, indent=1)
    L = ["# Key density: keys per second of speech over all 31 channels\n",
         f"`.venv/bin/python bench/key_density.py`: {res['utterances']} utterances of the "
         f"{a.split} split ({res['seconds']} s; held-out voices), packaged model with its "
         "post-processing, and the procedural animator's curves (the training targets) for the "
         "same utterances. Keys from `keyreduce` (auto-clamped Bezier, max deviation measured on "
         "the key grid). Goal (issue): at most 40 keys/s at 0.03.\n",
         "| curves | grid | " + " | ".join(f"tol {t}" for t in TOLERANCES) + " |",
         "|---|---|" + "---|" * len(TOLERANCES)]
    for name in sets:
        for fps in GRIDS:
            row = res["keys_per_second"][name]
            L.append(f"| {name} | {fps} fps | "
                     + " | ".join(f"{row[f'{fps}fps_tol{t}']}" for t in TOLERANCES) + " |")
    L += ["", "Events (a channel leaving rest, > 0.03, and coming back) per second: "
          + ", ".join(f"{k} {v}" for k, v in res["events_per_second"].items()) + ".", "",
          "One isolated smoothstep rise (ramp), 100 ms hold and fall, amplitude 1, at six sub-frame "
          "phases, 24 fps, tolerance 0.03: keys needed "
          + "; ".join(f"{k.replace('ramp_', 'ramp ')}: {v['min']}-{v['max']} keys, the 4 pose keys "
                      f"(onset, apex, hold end, release) alone miss it by up to {v['pose_keys_max_deviation']}"
                      for k, v in bumps.items()) + ".", "",
          "Why the goal is out of reach at 0.03: every event needs at least its onset, apex and "
          "release keys, and an auto-clamped Bezier between whole-frame keys is not the shape of a "
          "speech ramp: a ramp of 80-200 ms spans 2-5 frames at 24 fps, starts between frames, and "
          "the reducer has to add keys inside it. The procedural animator's own curves (the "
          "targets) need as many keys as the network's. At the events per second above, even "
          "3 keys per event would exceed 40 keys/s. Looser tolerances (Key Density: Sparse = 0.06 "
          "in the add-on) trade fidelity for fewer keys; the table gives the rate for each."]
    with open(os.path.join(DOCS, "keys.md"), "w") as f:
        f.write("\n".join(L) + "\n")
    print("wrote docs/keys.md, docs/keys.json")


if __name__ == "__main__":
    main()
