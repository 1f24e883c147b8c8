"""Sound in: the scene's sound strips and any audio file Blender can play -> mono samples at the
core's rate (visemenet_core.audio: its resampler and its limits)."""
from __future__ import annotations

import os
import tempfile
from typing import Optional, Tuple

import bpy
import numpy as np

from visemenet_core import audio as core_audio

from . import compat
from .settings import LipSyncError


def find_strip(scene, name):
    """The strip named `name` in the scene's Sequencer (any type), or None."""
    for s in compat.strips(scene):
        if s.name == name:
            return s
    return None


def strip_file(strip) -> str:
    """The file a sound strip plays; a packed sound is written to a temporary file (the caller
    removes it: is_temporary)."""
    snd = strip.sound
    if snd is None:
        raise LipSyncError(f"Sound strip '{strip.name}' has no sound; pick another strip")
    if snd.packed_file is not None:          # packed sound: decode a temporary copy
        fd, tmp = tempfile.mkstemp(suffix=os.path.splitext(snd.filepath)[1] or ".wav")
        with os.fdopen(fd, "wb") as f:
            f.write(snd.packed_file.data)
        return tmp
    return bpy.path.abspath(snd.filepath, library=snd.library)


def is_temporary(strip) -> bool:
    """strip_file wrote a temporary copy for this strip (a packed sound)."""
    return strip.sound is not None and strip.sound.packed_file is not None


def read_audio(path: str, channel: Optional[int] = None) -> Tuple[np.ndarray, int]:
    """Any sound Blender can play -> (mono float32 samples, core_audio.SAMPLE_RATE). Decoded at
    the file's own rate by aud first (Blender's own decoder); the bpy 4.2 wheel has no aud:
    soundfile (bundled wheel), then WAV through the stdlib. Resampled by the core's numpy
    resampler (core_audio.resample_fft) in every form, not by aud: Blender 3.4's and 5.0's aud
    resample differently, and the UI, `blender -b` and the bpy module must give the same keys.
    channel: one channel of a multi-channel sound (0 = left); None: the core's downmix (which
    takes one channel when the mix cancels)."""
    shown = os.path.basename(path) or path
    if not path or not os.path.isfile(path):
        raise LipSyncError(f"Sound file not found: {path or '(empty)'}; pick an existing audio file")
    try:
        import aud
    except ImportError:
        aud = None
    try:
        if aud is not None:
            snd = aud.Sound(path)
            # probe first: .specs raises aud.error for an unreadable file, while .data() on a
            # resampled unreadable file aborts the whole process (uncaught C++ exception)
            snd.specs
            if snd.length == 0:
                raise LipSyncError(f"Sound '{shown}' is empty: pick a dialogue recording")
            rate = int(round(snd.specs[0]))
            # all channels at the file's rate: the core downmixes (and catches a phase-cancelled
            # mix) or picks one, then resamples
            x = np.asarray(snd.data(), np.float32)
        else:
            x, rate = _read_without_aud(path)
    except LipSyncError:
        raise
    except Exception as ex:
        raise LipSyncError(f"Cannot read sound '{shown}' ({str(ex).strip() or type(ex).__name__}): "
                           f"use a WAV, FLAC, OGG or MP3 file") from None
    try:
        a = core_audio.from_array(x, rate, shown, channel=channel, resampler=core_audio.resample_fft)
    except core_audio.AudioError as ex:          # empty, under one analysis window, NaN ...
        raise LipSyncError(f"Sound '{shown}' is unusable ({ex}): pick a dialogue recording") from None
    return a.samples, a.rate


def _read_without_aud(path):
    try:
        import soundfile as sf
        x, rate = sf.read(path, dtype="float32", always_2d=True)
        return x, rate
    except ImportError:
        import wave
        with wave.open(path, "rb") as w:
            n, ch, width, rate = w.getnframes(), w.getnchannels(), w.getsampwidth(), w.getframerate()
            raw = w.readframes(n)
        if width != 2:
            raise ValueError("only 16-bit WAV can be read without Blender's audio module")
        x = np.frombuffer(raw, "<i2").reshape(-1, ch) / 32768.0
        return x.astype(np.float32), rate
