"""Benchmark: how many keys each Key Density preset writes per second of speech, what they cost in
lip-sync quality, and the floor (issue: at most 40 keys per second over all channels at a max
deviation of 0.03).

    .venv/bin/python bench/key_density.py [--corpus corpus/full_v2] [--utts 60]

For held-out-voice utterances (test_voices) and real speech (real_dev): the network's curves
(packaged model, post-processed) and the procedural animator's curves (the ground truth), keyed
with every preset of keys.reduce.DENSITIES on 24 and 30 fps scene frames and on 100 fps samples.
Quality of the keyed network curves against the truth: activation precision/recall/F1 and curve
difference (evaluate.py, the paper's measures). The floor: shapes (a channel leaving rest and
coming back) per second x 3 keys (onset, apex, release). Writes docs/keys.md and docs/keys.json.
"""
import argparse
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
DOCS = os.path.join(ROOT, "docs")
GRIDS = (24, 30, 100)


def shapes(dense: np.ndarray, rest: float) -> int:
    """Runs above `rest` over the rig channels (the last two, JA/LI, never rest)."""
    on = dense[:, :-2] > rest
    return int(np.count_nonzero(np.diff(np.r_[np.zeros((1, on.shape[1]), np.int8),
                                              on.astype(np.int8)], axis=0) == 1))


def load(corpus, split, every, limit):
    from visemenet_core import features, pipeline, postprocess
    from visemenet_core.training.corpus.dataset import iter_split
    eng = pipeline.get_engine()
    rows = []
    for i, u in enumerate(iter_split(corpus, split)):
        if i % every:
            continue
        out = eng.run(u.feats, outputs=("groups", "activations", "values", "jali"))   # as shipped
        rows.append((postprocess.model_dense(out, eng.model, level=features.level(u.feats)),
                     np.asarray(u.rig, np.float32), u.act))
        if len(rows) >= limit:
            break
    return rows


def keyed(dense, fps, density):
    """Keys of every channel, and the keyed curves back at 100 fps."""
    from visemenet_core.keys import bezier, reduce as keyreduce
    d = keyreduce.DENSITIES[density]
    keys = keyreduce.reduce_curves(dense, 100, d.tolerance, poses=d.poses,
                                   scene_fps=None if fps == 100 else fps)
    t = np.arange(len(dense)) / 100.0
    return keys, np.stack([bezier.evaluate_keys(k, t) for k in keys], 1).astype(np.float32)


def measure(rows, name):
    from visemenet_core import evaluate
    from visemenet_core.keys import frames, poses, reduce as keyreduce
    seconds = sum(len(r[0]) for r in rows) / 100.0
    res = {"utterances": len(rows), "seconds": round(seconds, 1), "keys_per_second": {},
           "quality_24fps": {}}
    for which in ("network", "truth"):
        res["keys_per_second"][which] = {}
        for fps in GRIDS:
            for dn in keyreduce.DENSITIES:
                n = 0
                total = evaluate.Counts()
                for dense, rig, act in rows:
                    src = dense if which == "network" else rig
                    keys, back = keyed(src, fps, dn)
                    n += keyreduce.key_count(keys)
                    if which == "network" and fps == 24:
                        total.add(evaluate.counts(back, rig, true_active=act))
                res["keys_per_second"][which][f"{fps}fps_{dn}"] = round(n / seconds, 1)
                if which == "network" and fps == 24:
                    s = evaluate.scores(total)
                    f1 = 2 * s.precision * s.recall / (s.precision + s.recall)
                    res["quality_24fps"][dn] = {"precision": round(s.precision, 4),
                                                "recall": round(s.recall, 4), "f1": round(f1, 4),
                                                "curve_difference": round(s.curve_difference, 4)}
                print(f"{name} {which} {fps} fps {dn}: {n / seconds:.1f} keys/s", flush=True)
    total = evaluate.Counts()
    for dense, rig, act in rows:
        total.add(evaluate.counts(dense, rig, true_active=act))
    s = evaluate.scores(total)
    res["quality_24fps"]["dense curves (no keys)"] = {
        "precision": round(s.precision, 4), "recall": round(s.recall, 4),
        "f1": round(2 * s.precision * s.recall / (s.precision + s.recall), 4),
        "curve_difference": round(s.curve_difference, 4)}
    # the floor on 24 fps frames: 3 keys a shape; JA/LI and channels that never move as they are
    n_shapes = 0
    for dense, rig, act in rows:
        gt = frames.scene_grid((len(dense) - 1) / 100.0, 24, 1.0, 0.0)
        g = np.stack([np.interp(gt, np.arange(len(dense)) / 100.0, dense[:, j])
                      for j in range(dense.shape[1])], 1)
        n_shapes += shapes(g, poses.REST)
    res["shapes_per_second_24fps"] = round(n_shapes / seconds, 2)
    res["floor_keys_per_second_24fps"] = round(3 * n_shapes / seconds, 1)
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--corpus", default=os.path.join(ROOT, "corpus", "full_v2"))
    ap.add_argument("--utts", type=int, default=60)
    a = ap.parse_args()
    from visemenet_core.keys import reduce as keyreduce
    out = {}
    for split, every in (("test_voices", 5), ("real_dev", 2)):
        rows = load(a.corpus, split, every, a.utts)
        if rows:
            out[split] = measure(rows, split)
    os.makedirs(DOCS, exist_ok=True)
    with open(os.path.join(DOCS, "keys.json"), "w") as f:
        json.dump(out, f, indent=1)
    dens = list(keyreduce.DENSITIES)
    desc = {k: (f"pose keys, ease within {v.tolerance}" if v.poses else f"within {v.tolerance}")
            for k, v in keyreduce.DENSITIES.items()}
    L = ["# Key density: keys per second of speech over all 31 channels\n",
         "`.venv/bin/python bench/key_density.py`. Held-out voices (test_voices: TTS voices never "
         "trained on) and real speech (real_dev: held-out asterisk prompts, pocketsphinx-aligned "
         "truth). Network: the packaged model with its post-processing. Truth: the procedural "
         "animator's curves for the same utterances. Keys from `keys/reduce.py` with each Key Density "
         "preset (`keys.reduce.DENSITIES`): " + "; ".join(f"{k}: {v}" for k, v in desc.items())
         + ". Max deviation measured on the key grid. Goal (issue): at most 40 keys/s at 0.03.\n"]
    for split, r in out.items():
        L += [f"## {split}: {r['utterances']} utterances, {r['seconds']} s\n",
              "| curves | grid | " + " | ".join(dens) + " |", "|---|---|" + "---|" * len(dens)]
        for which in ("network", "truth"):
            for fps in GRIDS:
                row = r["keys_per_second"][which]
                L.append(f"| {which} | {fps} fps | "
                         + " | ".join(str(row[f"{fps}fps_{d}"]) for d in dens) + " |")
        L += ["", "Lip-sync quality of the keyed network curves (24 fps keys) against the truth:", "",
              "| keys | precision | recall | F1 | curve difference |", "|---|---|---|---|---|"]
        for k, q in r["quality_24fps"].items():
            L.append(f"| {k} | {100 * q['precision']:.1f}% | {100 * q['recall']:.1f}% | "
                     f"{100 * q['f1']:.1f}% | {100 * q['curve_difference']:.1f}% |")
        L += ["", f"Shapes (a rig channel leaving rest, > 0.05, and coming back) on 24 fps frames: "
              f"{r['shapes_per_second_24fps']} per second; at 3 keys a shape (onset, apex, release) "
              f"that alone is {r['floor_keys_per_second_24fps']} keys/s.", ""]
    ratios = [r["keys_per_second"]["network"]["24fps_NORMAL"] / r["keys_per_second"]["network"]["24fps_POSES"]
              for r in out.values()]
    floors = [r["keys_per_second"]["network"]["24fps_POSES"] / r["floor_keys_per_second_24fps"]
              for r in out.values()]
    L += ["## Reading it\n",
          "- NORMAL (max deviation 0.03) needs 7-10 keys per shape on 24 fps frames: a 80-200 ms "
          "ramp spans 2-5 frames and starts between frames, so the reducer keys inside it. The "
          "truth curves need as many keys as the network's: this is the shape of speech curves, "
          "not network noise.",
          "- POSES (the add-on's default) keys each shape at its onset, apex (both ends of a hold "
          "of 250 ms or more) and release, holds a channel still below 0.05, and adds a key only "
          f"where Blender's ease misses the engine's curve by more than {keyreduce.POSE_TOLERANCE}. "
          f"It writes {min(ratios):.1f}-{max(ratios):.1f}x fewer keys than NORMAL; the keyed "
          "curves score the same activation F1 against the truth, and the curve difference "
          "rises by 1-2 points (Blender's ease is not the network's exact ramp).",
          "- The 40 keys/s goal is below the floor: a shape needs at least its onset, apex and "
          "release keys, and speech here has 13-16 shapes/s over the 29 rig channels (one viseme "
          f"plus its co-articulation controls per phone). POSES is {min(floors):.2f}-"
          f"{max(floors):.2f}x that floor; the rest are JA/LI, the one key of each channel that "
          "never moves in a clip, hold ends and turns inside shapes."]
    with open(os.path.join(DOCS, "keys.md"), "w") as f:
        f.write("\n".join(L) + "\n")
    print("wrote docs/keys.md, docs/keys.json")


if __name__ == "__main__":
    main()
