"""JA (jaw) and LI (lip) field values from audio, as JALI derives them.

Per 10 ms frame (frame t: samples [160 t, 160 t + 400) at 16 kHz, as features.py):
  loud(t)  = clip((L(t) + 50 dB) / 40 dB)         L = frame RMS level in dBFS
  pitch(t) = clip(log2(f0 / 75 Hz) / log2(400/75)) f0 by autocorrelation on voiced frames,
                                                    held across unvoiced frames
  hf(t)    = clip((H(t) + 70 dB) / 50 dB)          H = level above 3 kHz in dBFS
  JA(t) = smooth( loud_v(t) * jaw(t) )             loud_v: loudness of voiced (vowel) frames,
                                                    held across the rest; jaw(t): the animator's
                                                    jaw envelope = vowel opening x (1 - consonant
                                                    closing: 0.5, short obstruents/nasals 0.15)
  LI(t) = smooth( (0.5 pitch(t) + 0.5 hf(t)) * speech(t) )
smooth = Hann window of 25 frames (250 ms: JA/LI are style, slower than the visemes).
The calibration is in absolute dBFS, so the range of
plausible speech levels (-50 .. -10 dBFS) maps to [0, 1]: a louder rendering of the same sentence
gets a higher JA and a quiet, mumbled (low-passed) one lower JA and LI. A per-clip min-max
normalisation would erase exactly that style difference.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

from ..features import HOP, WIN, n_frames as count_frames

SMOOTH_FRAMES = 25
F0_MIN, F0_MAX = 75.0, 400.0


def _frames(x: np.ndarray, T: int, win: int = WIN) -> np.ndarray:
    pad = np.zeros((T - 1) * HOP + max(win, WIN), np.float32)
    pad[:len(x)] = x[:len(pad)]
    return np.lib.stride_tricks.sliding_window_view(pad, win)[::HOP][:T]


def _hann_smooth(y: np.ndarray, n: int = SMOOTH_FRAMES) -> np.ndarray:
    w = np.hanning(n + 2)[1:-1]
    w /= w.sum()
    yp = np.pad(y, (n // 2, n - 1 - n // 2), mode="edge")
    return np.convolve(yp, w, mode="valid")


def _hold(values: np.ndarray, valid: np.ndarray, default: float) -> np.ndarray:
    """Fill invalid frames with the nearest previous valid value (the first valid one at the start)."""
    if not valid.any():
        return np.full_like(values, default)
    idx = np.where(valid, np.arange(len(values)), -1)
    np.maximum.accumulate(idx, out=idx)
    first = np.argmax(valid)
    idx[idx < 0] = first
    return values[idx]


def frame_levels(samples: np.ndarray, rate: int = 16000, T: Optional[int] = None):
    """(level dBFS, level above 3 kHz dBFS, f0 Hz or 0 when unvoiced), each (T,)."""
    x = np.asarray(samples, np.float32)
    T = T or count_frames(len(x))
    fr = _frames(x, T)
    rms = np.sqrt(np.mean(fr.astype(np.float64) ** 2, axis=1) + 1e-12)
    level = 20 * np.log10(rms + 1e-10)
    spec = np.fft.rfft(fr * np.hanning(WIN), 512, axis=1)
    pw = (spec.real ** 2 + spec.imag ** 2) / (WIN * 0.375 * WIN / 2)
    k3 = int(3000 * 512 / rate)
    hf = 10 * np.log10(pw[:, k3:].sum(axis=1) + 1e-12)
    # f0: normalised autocorrelation over 40 ms windows
    fr2 = _frames(x, T, win=640).astype(np.float64)
    fr2 = fr2 - fr2.mean(axis=1, keepdims=True)
    S = np.fft.rfft(fr2, 1280, axis=1)
    ac = np.fft.irfft(S.real ** 2 + S.imag ** 2, axis=1)[:, :640]
    lo, hi = int(rate / F0_MAX), int(rate / F0_MIN)
    norm = ac[:, :1] + 1e-12
    r = ac[:, lo:hi] / norm
    lag = np.argmax(r, axis=1) + lo
    peak = r[np.arange(T), lag - lo]
    voiced = (peak > 0.45) & (level > -55)
    f0 = np.where(voiced, rate / lag, 0.0)
    return level, hf, f0


def compute(samples: Optional[np.ndarray], jaw_env: np.ndarray, speech: np.ndarray,
            rate: int = 16000) -> np.ndarray:
    """(T, 2) float32 [JA, LI] in [0, 1]. Without audio, a neutral 0.5 style scaled by the envelopes."""
    T = len(jaw_env)
    if samples is None:
        ja, li = 0.5 * jaw_env, 0.5 * speech
    else:
        level, hf, f0 = frame_levels(samples, rate, T)
        voiced = f0 > 0
        loud = np.clip((level + 50.0) / 40.0, 0, 1)
        loud_v = _hold(loud, voiced, float(np.median(loud)))
        pitch = np.clip(np.log2(np.maximum(f0, 1.0) / F0_MIN) / np.log2(F0_MAX / F0_MIN), 0, 1)
        pitch = _hold(pitch, voiced, 0.3)
        hfn = np.clip((hf + 70.0) / 50.0, 0, 1)
        ja = loud_v * jaw_env
        li = (0.5 * pitch + 0.5 * hfn) * speech
    out = np.stack([_hann_smooth(ja), _hann_smooth(li)], axis=1)
    return np.clip(out, 0.0, 1.0).astype(np.float32)
