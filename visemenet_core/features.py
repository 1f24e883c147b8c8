"""The paper's 65 audio features per 10 ms frame, and its 24-frame context window.

Per frame (python_speech_features 0.6 conventions, which the original VisemeNet release used):
  [0:13]  MFCC 13 (26 mel filters, DCT-II ortho, lifter 22; c0 replaced by log frame energy)
  [13:39] log mel filterbank energies, 26 filters
  [39:65] spectral subband centroids (Hz), 26 filters
Signal: 16 kHz mono plus a fixed -86 dBFS dither (DITHER: digital silence stays in the range the
network knows), pre-emphasis 0.97 over the whole signal, rectangular 25 ms windows
(400 samples) every 10 ms (160 samples), FFT 512, power spectrum |X|^2 / 512.

Timing: frame t covers pre-emphasised samples [160 t, 160 t + 400) (zero-padded past the end), i.e.
seconds [0.01 t, 0.01 t + 0.025); its centre is at 0.01 t + 0.0125 s. A clip of n samples has
1 + ceil((n - 400) / 160) frames (1 when n <= 400). Dense animation frame t is at time 0.01 t.

Unlike the original release we always resample to 16 kHz first (at 44.1 kHz the release truncated
1103-sample windows to the 512-point FFT).
"""
from __future__ import annotations

from functools import lru_cache
from typing import Callable, Optional

import numpy as np

from .audio import SAMPLE_RATE

WIN = 400          # samples per window (25 ms at 16 kHz)
HOP = 160          # samples per hop (10 ms)
NFFT = 512
N_FILT = 26
N_CEP = 13
PREEMPH = 0.97
LIFTER = 22
N_FEAT = N_CEP + 2 * N_FILT          # 65
CONTEXT_BEFORE, CONTEXT_AFTER = 12, 11
CONTEXT = CONTEXT_BEFORE + 1 + CONTEXT_AFTER   # 24 frames
N_WINDOWED = N_FEAT * CONTEXT                  # 1560
_EPS = np.finfo(float).eps
DITHER = 5e-5      # amplitude of the fixed dither added to every sample (-86 dBFS, 16-bit LSB level):
                   # digital silence (exact zeros) gave log energies of -36, far below anything the
                   # network was trained on (-12.5), and the packaged model opened the mouth on it
_DITHER_LEN = 1 << 16
_BLOCK = 512       # frames per FFT block: bounds memory on long clips, and how long one numpy
                   # call holds the GIL (Blender's UI thread waits on it while the worker runs)


def n_frames(n_samples: int) -> int:
    """Number of feature frames for n_samples at 16 kHz."""
    if n_samples <= WIN:
        return 1
    return 1 + int(np.ceil((n_samples - WIN) / HOP))


def frame_span(t: int) -> tuple:
    """(first, last+1) sample index that frame t covers."""
    return HOP * t, HOP * t + WIN


def hz_to_mel(hz):
    return 2595 * np.log10(1 + np.asarray(hz) / 700.0)


def mel_to_hz(mel):
    return 700 * (10 ** (np.asarray(mel) / 2595.0) - 1)


def mel_points(n_filt: int = N_FILT, rate: int = SAMPLE_RATE) -> np.ndarray:
    """The n_filt + 2 mel-spaced points (mels) from 0 Hz to Nyquist: filter j rises from point j,
    peaks at point j + 1 (its centre) and falls to point j + 2."""
    return np.linspace(hz_to_mel(0), hz_to_mel(rate / 2), n_filt + 2)


@lru_cache(maxsize=4)
def mel_filterbank(n_filt: int = N_FILT, nfft: int = NFFT, rate: int = SAMPLE_RATE) -> np.ndarray:
    """Triangular mel filters (n_filt, nfft//2+1), python_speech_features' bin rounding."""
    bins = np.floor((nfft + 1) * mel_to_hz(mel_points(n_filt, rate)) / rate)
    fb = np.zeros((n_filt, nfft // 2 + 1))
    for j in range(n_filt):
        a, b, c = int(bins[j]), int(bins[j + 1]), int(bins[j + 2])
        i = np.arange(a, b)
        fb[j, a:b] = (i - bins[j]) / (bins[j + 1] - bins[j])
        i = np.arange(b, c)
        fb[j, b:c] = (bins[j + 2] - i) / (bins[j + 2] - bins[j + 1])
    return fb


@lru_cache(maxsize=2)
def _dct_lifter_matrix(n_in: int = N_FILT, n_out: int = N_CEP, lifter: int = LIFTER) -> np.ndarray:
    """DCT-II (orthonormal) followed by the sinusoidal lifter, as one (n_in, n_out) matrix."""
    n = np.arange(n_in)
    k = np.arange(n_out)
    m = np.cos(np.pi * np.outer(2 * n + 1, k) / (2 * n_in)) * np.sqrt(2.0 / n_in)
    m[:, 0] *= np.sqrt(0.5)
    lift = 1 + (lifter / 2.0) * np.sin(np.pi * k / lifter)
    return m * lift[None, :]


@lru_cache(maxsize=1)
def _rfft():
    """scipy's pocketfft keeps float32 (faster); Blender has no scipy, numpy is the fallback.
    Looked up once: a failed import searches sys.path again on every call."""
    try:
        from scipy.fft import rfft
        return lambda frames: rfft(frames, NFFT, axis=1, workers=1)
    except ImportError:
        return lambda frames: np.fft.rfft(frames, NFFT, axis=1)


def _rfft_power(frames: np.ndarray) -> np.ndarray:
    spec = _rfft()(frames)
    return (spec.real ** 2 + spec.imag ** 2) * (1.0 / NFFT)


@lru_cache(maxsize=1)
def _dither_table() -> np.ndarray:
    return (DITHER * np.random.default_rng(20261215).standard_normal(_DITHER_LEN)).astype(np.float32)


def dither(x: np.ndarray, start: int = 0) -> np.ndarray:
    """x + the fixed dither of samples start .. start+len(x)-1 (a 65536-sample table repeated, so a
    stream adds exactly what the offline run adds at the same positions)."""
    x = np.asarray(x, np.float32)
    idx = (np.arange(len(x)) + start) % _DITHER_LEN
    return x + _dither_table()[idx]


def compute(samples: np.ndarray, rate: int = SAMPLE_RATE,
            cancel: Optional[Callable[[], bool]] = None) -> np.ndarray:
    """65 features per 10 ms frame: float32 (n_frames, 65). `samples`: mono float at 16 kHz.
    cancel: asked between blocks of _BLOCK frames; True raises InterruptedError("cancelled")
    (an hour of audio takes a second or more here)."""
    if rate != SAMPLE_RATE:
        raise ValueError(f"features need {SAMPLE_RATE} Hz audio, got {rate} Hz: resample first")
    samples = np.asarray(samples, np.float32)
    T = n_frames(len(samples))
    out = np.empty((T, N_FEAT), np.float32)
    for s in range(0, T, _BLOCK):
        if cancel is not None and cancel():
            raise InterruptedError("cancelled")
        e = min(T, s + _BLOCK)
        sig = _preemphasised(samples, s * HOP, (e - 1) * HOP + WIN)
        out[s:e] = compute_frames(np.lib.stride_tricks.sliding_window_view(sig, WIN)[::HOP])
    return out


def _preemphasised(samples: np.ndarray, a: int, b: int) -> np.ndarray:
    """Samples a .. b-1 of the dithered (`dither`), pre-emphasised signal, zero past the end: one
    block's worth, so an hour of audio never has a second full-length copy (it had two: 460 MB)."""
    sig = np.zeros(b - a, np.float32)
    lo, hi = max(a - 1, 0), min(b, len(samples))
    if hi <= a:
        return sig
    x = dither(samples[lo:hi], lo)
    if a == 0:
        sig[0] = x[0]
        sig[1:hi] = x[1:] - PREEMPH * x[:-1]
    else:
        sig[:hi - a] = x[1:] - PREEMPH * x[:-1]
    return sig


@lru_cache(maxsize=1)
def _filterbanks32() -> tuple:
    """The mel filterbank and its frequency-weighted copy (for the SSC), float32, made once."""
    fb = mel_filterbank().astype(np.float32)
    fb_r = fb * np.linspace(1, SAMPLE_RATE / 2, NFFT // 2 + 1).astype(np.float32)[None, :]
    return fb, fb_r


def level(feats: np.ndarray) -> np.ndarray:
    """(T, 65) features (raw: before any channel normalisation) -> (T,) float32 log frame energy
    in nats, a copy (column 0; what the pause gate reads for a word's fading tail)."""
    return np.array(np.asarray(feats)[:, 0], np.float32)


def compute_frames(frames: np.ndarray) -> np.ndarray:
    """(n, 400) pre-emphasised windows -> (n, 65) features (the per-frame core of `compute`;
    the streaming engine calls it one frame at a time)."""
    fb, fb_r = _filterbanks32()
    p = _rfft_power(np.asarray(frames, np.float32)).astype(np.float32)
    energy = p.sum(axis=1, dtype=np.float64)
    energy = np.where(energy == 0, _EPS, energy)
    fe = p @ fb.T
    logfe = np.log(np.where(fe == 0, _EPS, fe).astype(np.float64))
    mf = logfe @ _dct_lifter_matrix()
    mf[:, 0] = np.log(energy)
    # SSC: python_speech_features replaces zero power bins by eps before both sums
    pz = np.where(p == 0, np.float32(_EPS), p)
    ssc = (pz @ fb_r.T).astype(np.float64) / (pz @ fb.T).astype(np.float64)
    return np.concatenate([mf, logfe, ssc], axis=1).astype(np.float32)


def context_window(feat: np.ndarray, before: int = CONTEXT_BEFORE, after: int = CONTEXT_AFTER) -> np.ndarray:
    """Stack frames t-12 .. t+11 (edges replicated): (T, 65) -> (T, 24*65), oldest frame first."""
    return context_window_range(feat, 0, len(feat), before, after)


def context_window_range(feat: np.ndarray, a: int, b: int, before: int = CONTEXT_BEFORE,
                         after: int = CONTEXT_AFTER) -> np.ndarray:
    """The context windows of frames a .. b-1 of feat, (b-a, 24*65): edges replicated at feat's
    own ends only (a chunk's windows see the frames beyond it), oldest frame first."""
    T, D = feat.shape
    if T == 0:
        raise ValueError("no feature frames to window")
    idx = np.clip(np.arange(a - before, b + after), 0, T - 1)
    win = np.lib.stride_tricks.sliding_window_view(feat[idx], before + 1 + after, axis=0)   # (n, D, K)
    return np.ascontiguousarray(win.transpose(0, 2, 1).reshape(b - a, (before + 1 + after) * D))
