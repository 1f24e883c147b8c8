"""Speaker/channel normalisation of the 65 features, the same offline and in streaming.

A recording's microphone, room and the speaker's vocal tract add a roughly constant offset to the
log-spectral features (features.py [0:39]: MFCC with log energy, and the 26 log mel energies);
a network trained on TTS voices then reads a new voice as a different sound. Running cepstral
mean normalisation (CMN) removes that offset with a causal estimate, so a live stream and the
offline run of the same clip give identical inputs:

    speech_s = c0_s > max(c0_0 .. c0_s) - GATE            (log energy within 30 dB of the loudest
               and c0_s > mu_c0 - FLOOR                     frame so far, and not 22 dB under the
                                                            training average: silence and room tone
                                                            before the first word do not count)
    m_t      = (PRIOR_FRAMES * mu + sum of x_s over speech frames s <= t)
               / (PRIOR_FRAMES + number of speech frames s <= t)
    x'_t     = x_t - m_t + mu                               (for the 39 log dims; SSC, in Hz, kept)

mu is the training corpus's mean (Model.norm_mean[0:39]): at the start of a clip m_t = mu and the
features pass unchanged, and after about a second of speech the clip's own mean takes over. The
result stays on the training scale, so the per-feature z-score (Model.norm_mean/norm_std) follows
as before. Frame t depends on frames 0..t only; sums are float64 and accumulate frame by frame in
the same order in both modes, so `RunningCMN` fed one frame at a time equals one call on the clip.

The registry FEATURE_NORMS names the normalisations a model file may ask for ("feature_norm").
"""
from __future__ import annotations

from typing import Dict

import numpy as np

LOG_DIMS = 39            # features [0:39] are log-domain (MFCC incl. log energy, log mel)
PRIOR_FRAMES = 100.0     # weight of the training mean, in frames (1 s of speech)
GATE = 6.9               # natural-log energy below the running peak that counts as silence (30 dB)
FLOOR = 5.0              # ... and below the training mean log energy (22 dB): room tone before the
                         # first word (at 40 dB, 2 s of it became the clip's mean and the network
                         # closed the lips in it: dev-set rest 0.921 -> 0.952 with 22 dB)

FEATURE_NORMS: Dict[str, str] = {
    "global": "per-feature z-score with the training statistics (models before issue 13)",
    "running_cmn": "causal cepstral mean normalisation of the log features, then the z-score",
}


class RunningCMN:
    """Stateful running CMN: call it on successive blocks of raw (n, 65) features of one clip;
    returns (n, 65) float32 with the log dims mean-normalised. One instance per clip or stream."""

    def __init__(self, prior_mean: np.ndarray):
        self.prior = np.asarray(prior_mean, np.float64)[:LOG_DIMS]   # (39,) the training mean
        self.total = np.zeros(LOG_DIMS, np.float64)    # sum of the speech frames' log dims so far
        self.count = 0.0                               # speech frames so far
        self.peak = -np.inf                            # loudest log energy (c0) so far

    def __call__(self, feats: np.ndarray) -> np.ndarray:
        x = np.asarray(feats, np.float32)
        if len(x) == 0:
            return x.copy()
        logx = x[:, :LOG_DIMS].astype(np.float64)
        peak = np.maximum.accumulate(np.concatenate([[self.peak], logx[:, 0]]))[1:]
        speech = ((logx[:, 0] > peak - GATE) & (logx[:, 0] > self.prior[0] - FLOOR)).astype(np.float64)
        # prepend the carried state so the running sums add in the same order as one long call
        sums = np.cumsum(np.vstack([self.total, logx * speech[:, None]]), axis=0)[1:]
        counts = np.cumsum(np.concatenate([[self.count], speech]))[1:]
        mean = (PRIOR_FRAMES * self.prior + sums) / (PRIOR_FRAMES + counts)[:, None]
        self.total, self.count, self.peak = sums[-1], counts[-1], peak[-1]
        out = x.copy()
        out[:, :LOG_DIMS] = (logx - mean + self.prior).astype(np.float32)
        return out


def check(name: str) -> str:
    """The feature_norm name, or ValueError naming the known ones."""
    if name not in FEATURE_NORMS:
        raise ValueError(f"feature_norm {name!r} is not one of {', '.join(FEATURE_NORMS)}")
    return name
