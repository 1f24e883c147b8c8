"""How much chunked offline inference differs from one long sequence, by warm-up length, on the
packaged model's trained weights (LSTM state is the only thing chunking changes).
    .venv/bin/python bench/chunking.py      -> docs/chunking.json (+ printed table)
"""
import json
import os
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
from bench.run import speech_clip  # noqa: E402
from visemenet_core import features, pipeline, postprocess  # noqa: E402


def main():
    eng = pipeline.get_engine()
    x = speech_clip(60.0)
    f = features.compute(x)
    level = features.level(f)
    ref = eng.run_sequence(f)
    ref_dense = postprocess.model_dense(ref, eng.model, level=level)
    rows = []
    for warm in (0, 10, 25, 50, 100, 200):
        out = eng.run(f, chunk=400, warmup=warm)
        raw = max(float(np.abs(getattr(out, k) - getattr(ref, k)).max())
                  for k in ("activations", "values", "jali"))
        dense = postprocess.model_dense(out, eng.model, level=level)
        rows.append({"warmup_frames": warm, "max_abs_raw": raw,
                     "max_abs_dense": float(np.abs(dense - ref_dense).max()),
                     "mean_abs_dense": float(np.abs(dense - ref_dense).mean())})
        print(f"chunk 400, warm-up {warm:>3}: raw outputs max |diff| {raw:.2e}, "
              f"dense curves max {rows[-1]['max_abs_dense']:.2e} mean {rows[-1]['mean_abs_dense']:.2e}")
    with open(os.path.join(ROOT, "docs", "chunking.json"), "w") as fh:
        json.dump({"clip_seconds": 60, "chunk_frames": 400, "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
