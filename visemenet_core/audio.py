"""Audio input: any file soundfile reads (WAV, FLAC, OGG/Vorbis, MP3 ...) or a numpy array,
to mono float32 at 16 kHz (SAMPLE_RATE).

Files are read in blocks and resampled with soxr's streaming resampler (anti-aliased, "HQ"), so a
one-hour 48 kHz stereo file needs only its 16 kHz mono result in memory (~230 MB), not the source.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional, Union

import numpy as np

SAMPLE_RATE = 16000          # Hz, the rate every feature and model works at
MIN_RATE = 8000              # Hz, lowest accepted input rate (telephone band)
WINDOW_SECONDS = 0.025       # one analysis window; shorter input is an error
_BLOCK_FRAMES = 1 << 18      # source frames per read block


class AudioError(ValueError):
    """Unusable audio input. The message names the file (or 'array input') and the problem."""


@dataclass
class Audio:
    """Mono float32 samples at `rate` Hz (SAMPLE_RATE after loading)."""
    samples: np.ndarray
    rate: int
    source: Optional[str] = None          # file name, or None for array input
    source_rate: Optional[int] = None     # the rate before resampling

    @property
    def duration(self) -> float:
        """Length in seconds."""
        return len(self.samples) / float(self.rate)


def _check_samples(x: np.ndarray, rate: int, where: str) -> None:
    if x.size == 0:
        raise AudioError(f"{where}: zero length (no samples)")
    if x.shape[0] < int(round(WINDOW_SECONDS * rate)):
        raise AudioError(f"{where}: too short ({x.shape[0]} samples at {rate} Hz is under one "
                         f"25 ms analysis window)")
    if not np.isfinite(x).all():
        raise AudioError(f"{where}: contains NaN or infinite samples")


def _check_rate(rate, where: str) -> int:
    try:
        rate_i = int(rate)
    except (TypeError, ValueError):
        raise AudioError(f"{where}: sample rate {rate!r} is not a number") from None
    if rate_i != rate or rate_i < MIN_RATE:
        raise AudioError(f"{where}: sample rate {rate} Hz is below the minimum {MIN_RATE} Hz"
                         if rate_i < MIN_RATE else f"{where}: sample rate {rate} is not an integer")
    return rate_i


def from_array(samples: np.ndarray, rate: int, source: Optional[str] = None) -> Audio:
    """Array input (how Blender hands audio over): (n,) or (n, channels), any float/int dtype."""
    where = source or "array input"
    rate = _check_rate(rate, where)
    x = np.asarray(samples)
    if x.ndim not in (1, 2):
        raise AudioError(f"{where}: expected (samples,) or (samples, channels), got shape {x.shape}")
    if np.issubdtype(x.dtype, np.integer):
        x = x.astype(np.float32) / float(np.iinfo(x.dtype).max)
    x = x.astype(np.float32, copy=False)
    if x.ndim == 2:
        if x.shape[1] == 0:
            raise AudioError(f"{where}: zero channels")
        x = x.mean(axis=1, dtype=np.float32)
    _check_samples(x, rate, where)
    return Audio(resample(x, rate, SAMPLE_RATE), SAMPLE_RATE, source, rate)


def resample(x: np.ndarray, rate_in: int, rate_out: int = SAMPLE_RATE) -> np.ndarray:
    """Anti-aliased resampling of mono float32 (soxr HQ: passband to 0.91 Nyquist, >100 dB stop band)."""
    if rate_in == rate_out:
        return np.ascontiguousarray(x, dtype=np.float32)
    import soxr
    return soxr.resample(np.ascontiguousarray(x, dtype=np.float32), rate_in, rate_out, quality="HQ")


def load(path: Union[str, os.PathLike]) -> Audio:
    """Read an audio file to mono float32 at SAMPLE_RATE. Raises AudioError naming the file."""
    import soundfile as sf
    path = os.fspath(path)
    name = os.path.basename(path)
    if not os.path.exists(path):
        raise AudioError(f"{path}: file not found")
    if os.path.isdir(path):
        raise AudioError(f"{path}: is a folder, not an audio file")
    if os.path.getsize(path) == 0:
        raise AudioError(f"{path}: zero length (empty file)")
    try:
        f = sf.SoundFile(path)
    except Exception as ex:  # libsndfile's message says which decoding step failed
        raise AudioError(f"{path}: not a readable audio file or corrupt ({ex})") from None
    with f:
        rate = _check_rate(f.samplerate, path)
        if f.frames == 0:
            raise AudioError(f"{path}: zero length (no samples)")
        parts = []
        rs = None
        if rate != SAMPLE_RATE:
            import soxr
            rs = soxr.ResampleStream(rate, SAMPLE_RATE, 1, dtype="float32", quality="HQ")
        n_in = 0
        try:
            while True:
                block = f.read(_BLOCK_FRAMES, dtype="float32", always_2d=True)
                last = block.shape[0] < _BLOCK_FRAMES
                mono = block.mean(axis=1, dtype=np.float32) if block.shape[1] > 1 else block[:, 0]
                if not np.isfinite(mono).all():
                    raise AudioError(f"{path}: contains NaN or infinite samples")
                n_in += mono.shape[0]
                parts.append(rs.resample_chunk(mono, last=last) if rs else mono.copy())
                if last:
                    break
        except AudioError:
            raise
        except Exception as ex:
            raise AudioError(f"{path}: corrupt audio data after {n_in} samples ({ex})") from None
    if n_in == 0:
        raise AudioError(f"{path}: zero length (no samples)")
    if n_in < int(round(WINDOW_SECONDS * rate)):
        raise AudioError(f"{path}: too short ({n_in} samples at {rate} Hz is under one 25 ms "
                         f"analysis window)")
    x = np.concatenate(parts) if len(parts) > 1 else parts[0]
    return Audio(np.ascontiguousarray(x, dtype=np.float32), SAMPLE_RATE, name, rate)


def as_audio(src, rate: Optional[int] = None) -> Audio:
    """Accept an Audio, a path, or an array plus its rate."""
    if isinstance(src, Audio):
        return src if src.rate == SAMPLE_RATE else from_array(src.samples, src.rate, src.source)
    if isinstance(src, (str, os.PathLike)):
        return load(src)
    if rate is None:
        raise AudioError("array input: the sample rate is required with an array")
    return from_array(src, rate)
