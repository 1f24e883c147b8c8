"""Feature extraction time for 60 s of 16 kHz audio on one core (goal: under 40 ms).
    .venv/bin/python bench/features.py
"""
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import numpy as np  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from visemenet_core import features  # noqa: E402

x = (0.1 * np.random.default_rng(0).standard_normal(60 * 16000)).astype(np.float32)
features.compute(x)
ts = []
for _ in range(15):
    t = time.perf_counter()
    features.compute(x)
    ts.append(time.perf_counter() - t)
print(f"features for 60 s of audio (6000 frames x 65), 1 thread: median {1000 * np.median(ts):.1f} ms, "
      f"min {1000 * min(ts):.1f} ms over {len(ts)} runs (goal < 40 ms)")
try:
    import python_speech_features as psf
    t = time.perf_counter()
    xd = x.astype(np.float64)
    psf.mfcc(xd, 16000), psf.logfbank(xd, 16000), psf.ssc(xd, 16000)
    print(f"python_speech_features for the same: {1000 * (time.perf_counter() - t):.0f} ms")
except ImportError:
    pass
