"""flite 2.2 (Debian): one process per sentence (~50 ms), phone end times from `-psdur`.

Rate: `--setf duration_stretch=` works on all voices; pitch: `--setf int_f0_target_mean=` only
changes kal16 (others need sox). Phones are flite's cmu set (ARPAbet lower case + pau),
phone_set="flite". awb_time is a limited-domain voice (it only says clock times), not used.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
from typing import List, Optional, Tuple

import numpy as np

from ...phones import Phone, from_end_times

VOICES = ("kal", "kal16", "awb", "rms", "slt")
F0_VOICES = frozenset({"kal16"})     # voices whose int_f0_target_mean works
DEFAULT_F0_HZ = {"kal16": 105.0}


class FliteError(RuntimeError):
    """flite missing, unknown voice or failed synthesis (message says which)."""


def available_voices() -> List[str]:
    if not shutil.which("flite"):
        return []
    out = subprocess.run(["flite", "-lv"], capture_output=True, text=True, timeout=30).stdout
    names = out.split(":", 1)[-1].split()
    return [v for v in VOICES if v in names]


def synthesize(text: str, voice: str = "slt", duration_stretch: float = 1.0,
               f0_mean_hz: Optional[float] = None) -> Tuple[np.ndarray, int, List[Phone]]:
    """Speak `text`. Returns (float32 samples, rate Hz, phones with times in seconds).

    Text that flite splits into several utterances is spoken sentence by sentence and joined,
    each piece's phones offset by the exact length of the audio before it.
    """
    try:
        return _synthesize_one(text, voice, duration_stretch, f0_mean_hz)
    except _MultiUtterance:
        pieces = [p for p in re.split(r"(?<=[.!?:;])\s+", " ".join(text.split())) if p.strip()]
        if len(pieces) < 2:
            raise FliteError(f"flite voice {voice}: {text[:60]!r} is several utterances to flite "
                             f"and has no sentence boundary to split it at") from None
        xs, phones, t = [], [], 0.0
        sr = None
        for piece in pieces:
            x, sr, ph = synthesize(piece, voice, duration_stretch, f0_mean_hz)
            phones += [Phone(p.label, p.start + t, p.end + t, p.phone_set, p.word) for p in ph]
            xs.append(x)
            t += len(x) / sr
        return np.concatenate(xs), sr, phones


class _MultiUtterance(Exception):
    pass


def _synthesize_one(text: str, voice: str, duration_stretch: float,
                    f0_mean_hz: Optional[float]) -> Tuple[np.ndarray, int, List[Phone]]:
    if not shutil.which("flite"):
        raise FliteError("flite not installed (Debian package flite)")
    if voice not in VOICES:
        raise FliteError(f"flite voice {voice!r} unknown; known: {', '.join(VOICES)}")
    text = " ".join(text.split())
    if not text:
        raise FliteError("flite: empty text")
    import soundfile as sf
    fd, wav = tempfile.mkstemp(prefix="vn_flite_", suffix=".wav")
    os.close(fd)
    try:
        cmd = ["flite", "-voice", voice, "-psdur", "--setf", f"duration_stretch={duration_stretch:.4f}"]
        if f0_mean_hz is not None and voice in F0_VOICES:
            cmd += ["--setf", f"int_f0_target_mean={f0_mean_hz:.1f}"]
        # text through a file: a sentence starting with "-" would be read as an option
        fd2, txt = tempfile.mkstemp(prefix="vn_flite_", suffix=".txt")
        with os.fdopen(fd2, "w", encoding="latin-1", errors="replace") as f:
            f.write(text + "\n")
        r = subprocess.run(cmd + ["-f", txt, "-o", wav], capture_output=True, text=True, timeout=120)
        os.unlink(txt)
        if r.returncode != 0 or os.path.getsize(wav) == 0:
            raise FliteError(f"flite voice {voice} failed on {text[:60]!r}: {r.stderr.strip()[-300:]}")
        x, sr = sf.read(wav, dtype="float32", always_2d=True)
    finally:
        os.unlink(wav)
    return x[:, 0].copy(), int(sr), parse_psdur(r.stdout, len(x) / sr)


def parse_psdur(out: str, total_s: Optional[float] = None) -> List[Phone]:
    """`phone:end_time` tokens -> Phones (seconds).

    flite splits a long text into utterances (at sentence ends, also at ":") and restarts the
    times at each; the wav holds them back to back but without the whole of each final pause,
    so offsetting the times drifts (measured: ~0.1 s after 20 sentences). A time that goes
    backwards raises _MultiUtterance, and synthesize() then speaks sentence by sentence.
    """
    def ends():
        t0 = 0.0
        for tok in out.split():
            if ":" not in tok:
                continue
            label, _, end = tok.rpartition(":")
            try:
                e = float(end)
            except ValueError:
                continue
            if e < t0 - 1e-6:
                raise _MultiUtterance(f"time {e:.3f} s after {t0:.3f} s")
            t0 = max(t0, e if total_s is None else min(e, total_s))   # as from_end_times clips
            yield label, e
    return from_end_times(ends(), "flite", total_s)
