"""Network outputs -> dense Animation curves (100 fps).

1. Activation: a control is on where its activation probability exceeds its threshold (found by
   grid search on the hold-out at training time); a 5-frame median removes flicker and active
   runs shorter than MIN_RUN (6) frames are dropped.
2. Values: rig values clipped to [0, 1], smoothed with a 15-frame Hann window (150 ms), and gated
   by the activation mask softened with an 11-frame Hann window (ramps instead of steps: fewer keys
   and no pops).
3. Closures: on MBP/FV and their co-articulation controls the unsmoothed gated value wins where it
   is larger, and a closure whose peak reaches 0.7 is snapped to full contact, so short lip
   closures are never smoothed away.
4. JA/LI: clipped to [0, 1] and smoothed with a 25-frame Hann window (the targets' own smoothing).
"""
from __future__ import annotations

from typing import Dict

import numpy as np

from .schema import CHANNEL_INDEX, N_CHANNELS, N_RIG

CLOSURE_CHANNELS = [CHANNEL_INDEX[c] for c in ("MBP", "FV", "lips_MMM", "lips_FFF")]
SNAP_PEAK = 0.7
MIN_RUN = 6          # frames: shorter activations are flicker
VALUE_SMOOTH = 15    # Hann window (frames) on rig values
MASK_SMOOTH = 11     # Hann window (frames) softening the activation mask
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


def _drop_short_runs(b: np.ndarray, n: int) -> np.ndarray:
    """Remove True runs shorter than n frames, per column of a boolean (T, C) array."""
    out = b.copy()
    for c in range(b.shape[1]):
        edges = np.flatnonzero(np.diff(np.r_[0, b[:, c].astype(np.int8), 0]))
        for a, e in zip(edges[::2], edges[1::2]):
            if e - a < n:
                out[a:e, c] = False
    return out


def _snap_closures(v: np.ndarray) -> np.ndarray:
    """Segments of a closure channel whose peak is >= SNAP_PEAK get their peak raised to 1."""
    on = v > 0.05
    if not on.any():
        return v
    edges = np.flatnonzero(np.diff(np.r_[0, on.astype(np.int8), 0]))
    out = v.copy()
    for a, b in zip(edges[::2], edges[1::2]):
        peak = v[a:b].max()
        if peak >= SNAP_PEAK:
            out[a:b] = np.clip(v[a:b] / peak, 0, 1)
    return out


def to_dense(out: Dict[str, np.ndarray], thresholds: np.ndarray) -> np.ndarray:
    """Engine outputs (a: (T,29) probabilities, v: (T,29), j: (T,2)) -> dense (T, 31) in [0, 1]."""
    prob, val, jl = out["a"], out["v"], out["j"]
    active = _drop_short_runs(_median5(prob > thresholds[None, :]), MIN_RUN)
    vals = np.clip(val, 0.0, 1.0)
    gated = vals * active
    dense = np.zeros((len(prob), N_CHANNELS), np.float32)
    dense[:, :N_RIG] = _hann(vals, VALUE_SMOOTH)
    dense[:, :N_RIG] *= _hann(active.astype(np.float32), MASK_SMOOTH)
    for c in CLOSURE_CHANNELS:
        dense[:, c] = _snap_closures(np.maximum(dense[:, c], gated[:, c]))
    dense[:, N_RIG:] = _hann(np.clip(jl, 0.0, 1.0), JALI_SMOOTH)
    return np.clip(dense, 0.0, 1.0).astype(np.float32)
