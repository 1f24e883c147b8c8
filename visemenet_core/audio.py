"""Audio input: any file soundfile reads (WAV, FLAC, OGG/Vorbis, MP3 ...) or a numpy array,
to mono float32 at 16 kHz (SAMPLE_RATE).

Files are read in blocks and resampled with soxr's streaming resampler (anti-aliased, "HQ"), so a
one-hour 48 kHz stereo file needs only its 16 kHz mono result in memory (~230 MB), not the source.

Honesty about what was read (Audio.warnings, one line each, naming the file):
- a WAV whose header declares more data than the file holds (cut-off copy, wrong header): the
  audio that is there is used and the warning says how much that is;
- a multi-channel file whose downmix is far quieter than its channels (one channel phase-
  inverted: the mix cancels to near silence): the loudest channel is used instead, with a warning;
  `channel=` picks one channel explicitly.
Only regular files are read (a FIFO or device would block or never end).
"""
from __future__ import annotations

import math
import os
import struct
from dataclasses import dataclass, field
from typing import Callable, List, Optional, Tuple, Union

import numpy as np

from . import safe_io

SAMPLE_RATE = 16000          # Hz, the rate every feature and model works at
MIN_RATE = 8000              # Hz, lowest accepted input rate (telephone band)
WINDOW_SECONDS = 0.025       # one analysis window; shorter input is an error
_BLOCK_FRAMES = 1 << 18      # source frames per read block
CANCEL_RATIO = 0.1           # downmix energy / mean channel energy below this (-10 dB): cancelled
                             # (uncorrelated channels give 0.5, identical ones 1, inverted ones 0)


class AudioError(ValueError):
    """Unusable audio input. The message names the file (or 'array input') and the problem."""


@dataclass
class Audio:
    """Mono float32 samples at `rate` Hz (SAMPLE_RATE after loading)."""
    samples: np.ndarray
    rate: int
    source: Optional[str] = None          # file name, or None for array input
    source_rate: Optional[int] = None     # the rate before resampling
    warnings: List[str] = field(default_factory=list)   # one line each, naming the file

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


def from_array(samples: np.ndarray, rate: int, source: Optional[str] = None,
               channel: Optional[int] = None,
               resampler: Optional[Callable[[np.ndarray, int, int], np.ndarray]] = None) -> Audio:
    """Array input (how Blender hands audio over): (n,) or (n, channels), any float/int dtype.
    channel: as in load (None: downmix, with the same cancelled-mix fallback and warning).
    resampler: (mono, rate_in, rate_out) -> mono; default `resample` (soxr); the Blender add-on
    passes `resample_fft` (numpy only), the same in every Blender it runs in."""
    where = source or "array input"
    rate = _check_rate(rate, where)
    x = np.asarray(samples)
    if x.ndim not in (1, 2):
        raise AudioError(f"{where}: expected (samples,) or (samples, channels), got shape {x.shape}")
    if np.issubdtype(x.dtype, np.integer):
        x = x.astype(np.float32) / float(np.iinfo(x.dtype).max)
    x = x.astype(np.float32, copy=False)
    warnings: List[str] = []
    if x.ndim == 2:
        if x.shape[1] == 0:
            raise AudioError(f"{where}: zero channels")
        if channel is not None:
            if not 0 <= channel < x.shape[1]:
                raise AudioError(f"{where}: has {x.shape[1]} channel(s), there is no channel "
                                 f"{channel + 1}; pick 1 to {x.shape[1]}")
            x = np.ascontiguousarray(x[:, channel])
        else:
            mono = x.mean(axis=1, dtype=np.float32)
            if x.shape[1] > 1:
                per_channel = np.einsum("ij,ij->j", x, x, dtype=np.float64)
                mixed = float(np.dot(mono.astype(np.float64), mono))
                if per_channel.max() > 1e-8 * len(x) and mixed < CANCEL_RATIO * per_channel.mean():
                    loudest = int(np.argmax(per_channel))
                    warnings.append(f"{where}: the {x.shape[1]} channels cancel when mixed to mono "
                                    f"(one is phase-inverted?); using channel {loudest + 1} alone")
                    mono = np.ascontiguousarray(x[:, loudest])
            x = mono
    _check_samples(x, rate, where)
    return Audio((resampler or resample)(x, rate, SAMPLE_RATE), SAMPLE_RATE, source, rate, warnings)


def resample(x: np.ndarray, rate_in: int, rate_out: int = SAMPLE_RATE) -> np.ndarray:
    """Anti-aliased resampling of mono float32 (soxr HQ: passband to 0.91 Nyquist, >100 dB stop band)."""
    if rate_in == rate_out:
        return np.ascontiguousarray(x, dtype=np.float32)
    import soxr
    return soxr.resample(np.ascontiguousarray(x, dtype=np.float32), rate_in, rate_out, quality="HQ")


_FFT_MARGIN = 4096        # input samples each side of a block whose output is discarded (wrap-around)
_FFT_BLOCK_OUT = 1 << 18  # output samples per block (about 16 s at 16 kHz): bounds memory on long clips
_TAPER_FROM = 0.91        # of the lower Nyquist: a raised-cosine roll-off above it (soxr HQ's passband)


def _smooth_at_least(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n (FFT sizes numpy transforms fast)."""
    best = 1 << max(n - 1, 0).bit_length()
    f5 = 1
    while f5 < 2 * n:
        f35 = f5
        while f35 < 2 * n:
            f = f35
            while f < n:
                f *= 2
            best = min(best, f)
            f35 *= 3
        f5 *= 5
    return best


def resample_fft(x: np.ndarray, rate_in: int, rate_out: int = SAMPLE_RATE) -> np.ndarray:
    """Band-limited resampling of mono float32 with numpy alone (Blender's Python has no soxr): the
    clip in blocks of _FFT_BLOCK_OUT output samples, each transformed with a margin of
    _FFT_MARGIN input samples either side (discarded after, so the FFT's wrap-around never shows),
    its spectrum cut at the lower Nyquist with a raised-cosine roll-off from 0.91 of it, and
    transformed back at the new rate. Output sample k is at time k / rate_out, as input sample
    k' is at k' / rate_in; length ceil(len(x) * rate_out / rate_in). Deterministic: the same
    samples give the same output whatever Blender or numpy build runs it (to float rounding)."""
    x = np.ascontiguousarray(x, dtype=np.float32)
    if rate_in == rate_out or len(x) == 0:
        return x.copy()
    g = math.gcd(int(rate_in), int(rate_out))
    up, down = int(rate_out) // g, int(rate_in) // g
    n_out = -(-len(x) * up // down)
    units_margin = -(-_FFT_MARGIN // down)          # margin in units of `down` input samples
    units_block = max(1, _FFT_BLOCK_OUT // up)      # each unit: `down` samples in, `up` out
    units_fft = _smooth_at_least(units_block + 2 * units_margin)
    units_block = units_fft - 2 * units_margin
    n_fft_in, n_fft_out = units_fft * down, units_fft * up
    bins_in, bins_out = n_fft_in // 2 + 1, n_fft_out // 2 + 1
    keep = min(bins_in, bins_out)
    f = np.arange(keep) / (keep - 1)                 # 0 .. the lower Nyquist
    taper = np.where(f <= _TAPER_FROM, 1.0,
                     0.5 * (1 + np.cos(np.pi * (f - _TAPER_FROM) / (1 - _TAPER_FROM))))
    gain = n_fft_out / n_fft_in
    out = np.empty(n_out, np.float32)
    pad = units_margin * down
    xp = np.concatenate([np.zeros(pad, np.float32), x, np.zeros(pad + n_fft_in, np.float32)])
    for b0 in range(0, n_out, units_block * up):
        start = (b0 // up) * down                   # block start in x (and pad ahead of it in xp)
        X = np.fft.rfft(xp[start:start + n_fft_in].astype(np.float64))
        Y = np.zeros(bins_out, np.complex128)
        Y[:keep] = X[:keep] * taper
        y = np.fft.irfft(Y, n_fft_out) * gain
        first = units_margin * up
        n = min(units_block * up, n_out - b0)
        out[b0:b0 + n] = y[first:first + n]
    return out


def _wav_data_sizes(path: str) -> Optional[Tuple[int, int, int]]:
    """(declared data bytes, bytes present, block align) from a RIFF/WAVE header, or None when
    the file is not such a WAV or declares no definite size (0 or 0xFFFFFFFF: streamed, RF64)."""
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as f:
            head = f.read(12)
            if len(head) < 12 or head[:4] not in (b"RIFF", b"RIFX") or head[8:12] != b"WAVE":
                return None
            order = "<" if head[:4] == b"RIFF" else ">"
            align = 0
            for _ in range(64):                     # a real header has a handful of chunks
                hdr = f.read(8)
                if len(hdr) < 8:
                    return None
                cid, n = hdr[:4], struct.unpack(order + "I", hdr[4:])[0]
                if cid == b"fmt ":
                    fmt = f.read(min(n, 16))
                    if len(fmt) >= 14:
                        align = struct.unpack(order + "H", fmt[12:14])[0]
                    f.seek(n - len(fmt) + (n & 1), os.SEEK_CUR)
                elif cid == b"data":
                    if n in (0, 0xFFFFFFFF) or align <= 0:
                        return None
                    return n, size - f.tell(), align
                else:
                    f.seek(n + (n & 1), os.SEEK_CUR)
    except (OSError, struct.error):
        return None
    return None


def load(path: Union[str, os.PathLike], channel: Optional[int] = None) -> Audio:
    """Read an audio file to mono float32 at SAMPLE_RATE. Raises AudioError naming the file.

    channel: None downmixes all channels (falling back to the loudest one when the mix cancels,
    see the module docstring); an index (0 = first/left) reads that channel only."""
    import soundfile as sf
    path = os.fspath(path)
    name = os.path.basename(path)
    st = safe_io.check_input_file(path, AudioError, "an audio file",
                                  "save the audio to a file and give that")
    if st.st_size == 0:
        raise AudioError(f"{path}: zero length (empty file)")
    try:
        f = sf.SoundFile(path)
    except Exception as ex:  # libsndfile's message says which decoding step failed
        raise AudioError(f"{path}: not a readable audio file or corrupt ({ex})") from None
    warnings: List[str] = []
    with f:
        rate = _check_rate(f.samplerate, path)
        if f.frames == 0:
            raise AudioError(f"{path}: zero length (no samples)")
        if channel is not None and not 0 <= channel < f.channels:
            raise AudioError(f"{path}: has {f.channels} channel(s), there is no channel "
                             f"{channel + 1}; pick 1 to {f.channels}")
        mix, n_in, energy = _read_mono(f, path, rate, channel)
        if channel is None and f.channels > 1 and energy is not None:
            per_channel, mixed = energy
            if per_channel.max() > 1e-8 * n_in and mixed < CANCEL_RATIO * per_channel.mean():
                loudest = int(np.argmax(per_channel))
                warnings.append(
                    f"{path}: the {f.channels} channels cancel when mixed to mono (one is phase-"
                    f"inverted? the mix is {10 * np.log10(max(mixed, 1e-30) / per_channel.mean()):.0f} dB "
                    f"below them); using channel {loudest + 1} alone")
                f.seek(0)
                mix, n_in, _ = _read_mono(f, path, rate, loudest)
    sizes = _wav_data_sizes(path)
    if sizes and sizes[1] < sizes[0] - sizes[2]:
        declared, present, align = sizes
        warnings.append(f"{path}: the WAV header declares {declared // align / rate:.2f} s of audio "
                        f"but the file holds {present // align / rate:.2f} s (cut off, or a wrong "
                        f"header); using the {present // align / rate:.2f} s there")
    if n_in < int(round(WINDOW_SECONDS * rate)):
        raise AudioError(f"{path}: too short ({n_in} samples at {rate} Hz is under one 25 ms "
                         f"analysis window)")
    return Audio(np.ascontiguousarray(mix, dtype=np.float32), SAMPLE_RATE, name, rate, warnings)


def _read_mono(f, path: str, rate: int, channel: Optional[int]):
    """Read an open SoundFile from its position to mono at SAMPLE_RATE, block by block.
    Returns (samples, source frames read, (per-channel energy, mix energy) or None)."""
    parts = []
    rs = None
    if rate != SAMPLE_RATE:
        import soxr
        rs = soxr.ResampleStream(rate, SAMPLE_RATE, 1, dtype="float32", quality="HQ")
    n_in = 0
    e_chan = np.zeros(f.channels)
    e_mix = 0.0
    try:
        while True:
            block = f.read(_BLOCK_FRAMES, dtype="float32", always_2d=True)
            last = block.shape[0] < _BLOCK_FRAMES
            if channel is not None:
                mono = block[:, channel].copy()
            elif block.shape[1] > 1:
                mono = block.mean(axis=1, dtype=np.float32)
                e_chan += np.einsum("ij,ij->j", block, block, dtype=np.float64)
                e_mix += float(np.dot(mono.astype(np.float64), mono))
            else:
                mono = block[:, 0]
            if not np.isfinite(mono).all() or not np.isfinite(e_mix):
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
    x = np.concatenate(parts) if len(parts) > 1 else parts[0]
    energy = (e_chan, e_mix) if channel is None and f.channels > 1 else None
    return x, n_in, energy


def as_audio(src, rate: Optional[int] = None, channel: Optional[int] = None) -> Audio:
    """Accept an Audio, a path (read with `channel`, see load), or an array plus its rate."""
    if isinstance(src, Audio):
        return src if src.rate == SAMPLE_RATE else from_array(src.samples, src.rate, src.source)
    if isinstance(src, (str, os.PathLike)):
        return load(src, channel)
    if rate is None:
        raise AudioError("array input: the sample rate is required with an array")
    return from_array(src, rate, channel=channel)
