"""Training-time voice variation in feature space: vocal-tract-length warp, spectral tilt, gain.

The network's weakest point is voices it has not heard (docs/model.md: held-out voices score
10 points below held-out texts). The corpus has 48 training voice configurations; warping the
spectral envelope of each training crop by a random factor (VTLP, Jaitly & Hinton 2013) and
tilting it gives every crop a slightly different "speaker" at no synthesis cost.

Works on raw (unnormalised) 65-feature frames (features.py layout):
  [0:13]  MFCC (c0 = log energy)   [13:39] log mel energies   [39:65] subband centroids (Hz)
A warp by alpha moves spectral content from f to alpha * f: the log mel energy of band k becomes
the old envelope at mel band position of f_k / alpha (interpolated); MFCC 1..12 are recomputed
from the warped log mel with the same DCT + lifter as features.py; a centroid is kept as its
offset from its band's centre, taken from that position and scaled by alpha (a band past the
voice's spectrum keeps a centroid near its own centre, as in real audio). Tilt adds a slope
across the bands (log units from the lowest to the highest band); gain shifts every log energy.
"""
from __future__ import annotations

import numpy as np

from .. import features as F


LOGMEL = slice(F.N_CEP, F.N_CEP + F.N_FILT)          # feature columns (features.py layout)
SSC = slice(F.N_CEP + F.N_FILT, F.N_FEAT)


def _positions(alpha: float) -> np.ndarray:
    """Fractional band index (0..25) whose centre frequency is f_k / alpha, for each band k."""
    c = F.mel_points()[1:-1]
    return np.interp(F.hz_to_mel(F.mel_to_hz(c) / alpha), c, np.arange(F.N_FILT))


def warp(feats: np.ndarray, alpha: float, tilt: float = 0.0, gain: float = 0.0) -> np.ndarray:
    """(T, 65) raw features -> (T, 65) features of the same audio spoken by a voice whose spectral
    envelope is stretched by alpha (>1: shorter vocal tract, formants up), tilted by `tilt` log
    units from the lowest to the highest band, and louder by `gain` log units."""
    x = np.asarray(feats, np.float64)
    pos = _positions(alpha)
    i0 = np.clip(np.floor(pos).astype(int), 0, F.N_FILT - 2)
    w = (pos - i0)[None, :]
    logfe = x[:, LOGMEL]
    new_logfe = logfe[:, i0] * (1 - w) + logfe[:, i0 + 1] * w
    new_logfe = new_logfe + gain + tilt * (np.arange(F.N_FILT) / (F.N_FILT - 1) - 0.5)[None, :]
    centres = F.mel_to_hz(F.mel_points()[1:-1])[None, :]
    off = x[:, SSC] - centres
    new_ssc = np.clip(centres + alpha * (off[:, i0] * (1 - w) + off[:, i0 + 1] * w),
                      0.0, F.SAMPLE_RATE / 2)
    mf = new_logfe @ F._dct_lifter_matrix()
    mf[:, 0] = x[:, 0] + gain
    return np.concatenate([mf, new_logfe, new_ssc], axis=1).astype(np.float32)


def random_warp(batch: np.ndarray, rng: np.random.Generator, max_warp: float, max_tilt: float,
                mean: np.ndarray, std: np.ndarray) -> np.ndarray:
    """A (B, T, 65) batch of *normalised* features, each crop warped by its own random alpha in
    [1 - max_warp, 1 + max_warp], tilt in [-max_tilt, max_tilt] and gain in [-1, 1] x max_tilt;
    returned normalised the same way."""
    out = np.empty_like(batch)
    for b in range(len(batch)):
        raw = batch[b] * std + mean
        a = float(rng.uniform(1 - max_warp, 1 + max_warp))
        t = float(rng.uniform(-max_tilt, max_tilt))
        g = float(rng.uniform(-max_tilt, max_tilt))
        out[b] = (warp(raw, a, t, g) - mean) / std
    return out
