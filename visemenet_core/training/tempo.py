"""Training-time tempo perturbation in feature space: each crop spoken faster or slower.

Real speakers differ in rate far more than the corpus's voices (docs/model.md, round 5: the
held-out MFA author's fast, disfluent speech is where most lip closures go missing), and the
corpus's own tempo augmentation (sox, 25% of the TTS utterances, x0.85-1.15) reaches the real
speech only through its one augmented copy. Resampling a crop's frames along time changes the
rate at no synthesis cost, like speed perturbation in speech recognition (Ko et al. 2015) but
without its pitch change: every frame keeps its spectrum, only the frames per phone change.

A crop at rate r covers r x crop frames of the stream (r > 1: faster speech, more phones per
crop). Its frame i reads the stream at the fractional position start + i x r: features are
interpolated linearly between the two neighbouring frames, targets (phoneme groups, rig values,
activations, landmarks) are taken from the nearest frame, so a phone's label spans exactly the
frames its audio does.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class CropPositions(NamedTuple):
    """Where each frame of each crop reads the training stream (frame units, 10 ms)."""
    lower: np.ndarray    # (B, crop) int: the stream frame at or before the position
    frac: np.ndarray     # (B, crop) float32 in [0, 1): weight of the frame after `lower`
    nearest: np.ndarray  # (B, crop) int: the nearest stream frame (where targets are read)
    rates: np.ndarray    # (B,) tempo factor of each crop (1: as recorded)


def draw_positions(rng: np.random.Generator, n_frames: int, crop: int, batch: int,
                   max_change: float) -> CropPositions:
    """Random crops of `crop` frames from a stream of n_frames, each at a rate drawn log-uniformly
    in [1 / (1 + max_change), 1 + max_change] (max_change 0: every rate is 1 and the positions
    are whole frames)."""
    if max_change < 0:
        raise ValueError(f"tempo change must be >= 0 (got {max_change})")
    lim = np.log1p(max_change)
    rates = np.exp(rng.uniform(-lim, lim, batch)) if max_change > 0 else np.ones(batch)
    span = np.ceil((crop - 1) * rates).astype(np.int64) + 1        # stream frames each crop reads
    starts = rng.integers(0, np.maximum(n_frames - span, 1))
    pos = starts[:, None] + np.arange(crop)[None, :] * rates[:, None]
    pos = np.minimum(pos, n_frames - 1)
    lower = np.floor(pos).astype(np.int64)
    frac = (pos - lower).astype(np.float32)
    nearest = np.minimum(np.floor(pos + 0.5).astype(np.int64), n_frames - 1)
    return CropPositions(lower, frac, nearest, rates)


def gather_features(feats: np.ndarray, p: CropPositions) -> np.ndarray:
    """(N, D) stream features -> (B, crop, D) float32, linearly interpolated at the positions."""
    upper = np.minimum(p.lower + 1, len(feats) - 1)
    f = p.frac[..., None]
    return ((1.0 - f) * feats[p.lower] + f * feats[upper]).astype(np.float32)
