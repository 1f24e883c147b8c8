"""Network outputs -> dense Animation curves (100 fps).

1. Activation: a control is on where its activation probability exceeds its threshold (found by
   grid search on the hold-out at training time); a 5-frame median removes flicker and active
   runs shorter than MIN_RUN (10) frames are dropped (4 on the MBP/FV closure channels: a real lip
   contact can be that short).
2. Values: rig values clipped to [0, 1], smoothed with a 15-frame Hann window (150 ms), and gated
   by the activation mask softened with a 21-frame Hann window (ramps instead of steps: fewer keys
   and no pops).
   MIN_RUN and MASK_SMOOTH come from a grid on the training hold-out (200 utterances, packaged
   model): 6/11 -> 10 (closures 6)/21 raised activation F1 from 72.5% to 73.7%, lowered the curve
   difference from 22.6% to 21.8% and the keys at 24 fps from 166 to 151 per second.
3. Closures: on MBP/FV and their co-articulation controls the unsmoothed gated value wins where it
   is larger, and a closure whose peak reaches 0.7 is snapped to full contact, so short lip
   closures are never smoothed away.
4. JA/LI: clipped to [0, 1] and smoothed with a 25-frame Hann window (the targets' own smoothing).
"""
from __future__ import annotations

from typing import Dict

import numpy as np

from .keys.poses import true_runs
from .schema import CHANNEL_INDEX, N_CHANNELS, N_RIG

CLOSURE_CHANNELS = [CHANNEL_INDEX[c] for c in ("MBP", "FV", "lips_MMM", "lips_FFF")]
SNAP_PEAK = 0.7
MIN_RUN = 10         # frames: shorter activations are flicker ...
MIN_RUN_CLOSURE = 4  # ... except on the closure channels: a real M/B/P contact can last 40 ms
                     # (bench/tune_post.py, training speakers' gold labels: 6 -> 4 raised lip
                     # closure 0.809 -> 0.833 for false closures 0.283 -> 0.309)
VALUE_SMOOTH = 15    # Hann window (frames) on rig values
MASK_SMOOTH = 21     # Hann window (frames) softening the activation mask
JALI_SMOOTH = 25     # Hann window (frames) on JA/LI


def _hann(y: np.ndarray, n: int) -> np.ndarray:
    """Hann smoothing along axis 0 with edge padding; y (T, C)."""
    if n <= 1 or len(y) == 0:
        return y
    w = (np.hanning(n + 2)[1:-1]).astype(np.float32)
    w = w / w.sum()
    yp = np.pad(np.asarray(y, np.float32), ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
    out = np.zeros(y.shape, np.float32)      # float32: an hour of curves stays ~45 MB a copy
    for k in range(n):
        out += w[k] * yp[k:k + len(y)]
    return out


def _median5(b: np.ndarray) -> np.ndarray:
    """5-frame median of a boolean (T, C) array (= majority vote)."""
    p = np.pad(b.astype(np.int8), ((2, 2), (0, 0)), mode="edge")
    s = sum(p[k:k + len(b)] for k in range(5))
    return s >= 3


def _drop_short_runs(b: np.ndarray, n) -> np.ndarray:
    """Remove True runs shorter than n frames (an int, or one per column) per column of a
    boolean (T, C) array."""
    out = b.copy()
    n = np.broadcast_to(np.asarray(n), (b.shape[1],))
    for c in range(b.shape[1]):
        for a, e in zip(*true_runs(b[:, c])):
            if e - a < n[c]:
                out[a:e, c] = False
    return out


def _snap_closures(v: np.ndarray) -> np.ndarray:
    """Segments of a closure channel whose peak is >= SNAP_PEAK get their peak raised to 1."""
    on = v > 0.05
    if not on.any():
        return v
    out = v.copy()
    for a, b in zip(*true_runs(on)):
        peak = v[a:b].max()
        if peak >= SNAP_PEAK:
            out[a:b] = np.clip(v[a:b] / peak, 0, 1)
    return out


def to_dense(out: Dict[str, np.ndarray], thresholds: np.ndarray) -> np.ndarray:
    """Engine outputs (a: (T,29) probabilities, v: (T,29), j: (T,2)) -> dense (T, 31) in [0, 1]."""
    prob, val, jl = out["a"], out["v"], out["j"]
    min_run = np.full(N_RIG, MIN_RUN)
    min_run[CLOSURE_CHANNELS] = MIN_RUN_CLOSURE
    active = _drop_short_runs(_median5(prob > thresholds[None, :]), min_run)
    vals = np.clip(val, 0.0, 1.0)
    gated = vals * active
    dense = np.zeros((len(prob), N_CHANNELS), np.float32)
    dense[:, :N_RIG] = _hann(vals, VALUE_SMOOTH)
    dense[:, :N_RIG] *= _hann(active.astype(np.float32), MASK_SMOOTH)
    for c in CLOSURE_CHANNELS:
        dense[:, c] = _snap_closures(np.maximum(dense[:, c], gated[:, c]))
    dense[:, N_RIG:] = _hann(np.clip(jl, 0.0, 1.0), JALI_SMOOTH)
    return np.clip(dense, 0.0, 1.0).astype(np.float32)
