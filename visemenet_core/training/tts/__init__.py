"""Offline text-to-speech with exact phone timings: festival, flite and espeak-ng.

`synthesize(voice, text, rate_factor, pitch_semitones)` returns 16 kHz mono float32 audio and the
phones (seconds) the engine actually spoke. Rate and pitch use each engine's own control where it
works (festival diphone Duration_Stretch, flite duration_stretch, flite kal16 f0 mean, espeak-ng
rate/pitch) and sox `tempo`/`pitch` where it does not (festival HTS rate, festival/flite pitch);
sox tempo f scales every phone time by 1/f, sox pitch keeps the timings.
"""
from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import numpy as np

from ...audio import SAMPLE_RATE, resample
from ...phones import Phone
from . import espeak, festival, flite

ENGINES = ("festival", "flite", "espeak")
_SILENCE = {"pau", "sil", "h#"}


class TTSError(RuntimeError):
    """An engine, voice or sox failure; the message names the engine, voice and text."""


@dataclass(frozen=True)
class Voice:
    """One voice configuration. espeak variants are written "voice+variant" (e.g. en-us+f3)."""
    engine: str
    voice: str
    variant: str = ""
    language: str = "en"

    @property
    def name(self) -> str:
        v = f"{self.voice}+{self.variant}" if self.variant else self.voice
        return f"{self.engine}:{v}"


@dataclass
class Rendering:
    samples: np.ndarray          # float32 mono, 16 kHz
    phones: List[Phone]          # seconds; each in its own phone_set (festival English: "festival",
                                 # festival Italian and espeak: "ipa", flite: "flite")
    voice: Voice
    text: str
    rate_factor: float = 1.0     # speaking rate relative to the voice default (>1 faster)
    pitch_semitones: float = 0.0
    controls: Dict = field(default_factory=dict)   # what was used: engine parameter or sox

    @property
    def duration(self) -> float:
        return len(self.samples) / float(SAMPLE_RATE)


def sox_tempo_pitch(x: np.ndarray, rate: int, tempo: float = 1.0, cents: float = 0.0) -> np.ndarray:
    """sox `tempo -s` (speech mode; duration / tempo) and `pitch` (cents) on float32 mono."""
    if abs(tempo - 1.0) < 1e-4 and abs(cents) < 0.5:
        return x
    if not shutil.which("sox"):
        raise TTSError("sox not installed (Debian package sox): needed for tempo/pitch changes")
    fx = []
    if abs(tempo - 1.0) >= 1e-4:
        fx += ["tempo", "-s", f"{tempo:.5f}"]
    if abs(cents) >= 0.5:
        fx += ["pitch", f"{cents:.1f}"]
    fmt = ["-t", "raw", "-r", str(rate), "-e", "floating-point", "-b", "32", "-c", "1"]
    r = subprocess.run(["sox", "-q", "-V1"] + fmt + ["-"] + fmt + ["-"] + fx,
                       input=np.ascontiguousarray(x, np.float32).tobytes(), capture_output=True,
                       timeout=120)
    if r.returncode != 0:
        raise TTSError(f"sox {' '.join(fx)} failed: {r.stderr.decode(errors='replace')[-300:]}")
    return np.frombuffer(r.stdout, np.float32).copy()


def scale_phones(phones: Sequence[Phone], factor: float, total_s: float) -> List[Phone]:
    """Multiply every time by `factor` and clip to [0, total_s] (drops phones that vanish)."""
    out = []
    for p in phones:
        a, b = min(p.start * factor, total_s), min(p.end * factor, total_s)
        if b > a:
            out.append(Phone(p.label, a, b, p.phone_set, p.word))
    if out and out[-1].end < total_s:
        last = out[-1]
        out[-1] = Phone(last.label, last.start, total_s, last.phone_set, last.word)
    return out


def merge_silences(phones: Sequence[Phone]) -> List[Phone]:
    out: List[Phone] = []
    for p in phones:
        if out and p.label in _SILENCE and out[-1].label in _SILENCE:
            out[-1] = Phone(out[-1].label, out[-1].start, p.end, p.phone_set)
        else:
            out.append(p)
    return out


def _finish(x, sr, phones, voice, text, rate_factor, pitch, controls, sox_tempo, sox_cents):
    if sox_tempo != 1.0 or sox_cents:
        n0 = len(x)
        x = sox_tempo_pitch(x, sr, sox_tempo, sox_cents)
        if sox_tempo != 1.0:
            phones = scale_phones(phones, (len(x) / sr) / (n0 / sr), len(x) / sr)
        controls = dict(controls, sox_tempo=round(sox_tempo, 4), sox_pitch_cents=round(sox_cents, 1))
    y = resample(x, sr, SAMPLE_RATE)
    total = len(y) / float(SAMPLE_RATE)
    phones = scale_phones(phones, 1.0, total)
    if not any(p.label not in _SILENCE for p in phones):
        raise TTSError(f"{voice.name}: no phones for {text[:60]!r}")
    return Rendering(y.astype(np.float32), merge_silences(phones), voice, text, rate_factor,
                     pitch, controls)


def synthesize_many(voice: Voice, texts: Sequence[str], rate_factors: Sequence[float],
                    pitches: Sequence[float]) -> List[Rendering]:
    """Render several texts with one voice (festival runs them in one process)."""
    if voice.engine == "festival":
        stretch = voice.voice in festival.STRETCH_VOICES
        try:
            res = festival.synthesize_batch(texts, voice.voice,
                                            [1.0 / r if stretch else 1.0 for r in rate_factors])
        except festival.FestivalError as ex:
            raise TTSError(str(ex)) from None
        out = []
        for (x, sr, ph), t, r, p in zip(res, texts, rate_factors, pitches):
            ctl = {"duration_stretch": round(1.0 / r, 4)} if stretch else {}
            out.append(_finish(x, sr, ph, voice, t, r, p, ctl, 1.0 if stretch else r, 100.0 * p))
        return out
    return [synthesize(voice, t, r, p) for t, r, p in zip(texts, rate_factors, pitches)]


def synthesize(voice: Voice, text: str, rate_factor: float = 1.0,
               pitch_semitones: float = 0.0) -> Rendering:
    """Speak `text`; rate_factor > 1 speaks faster; pitch in semitones relative to the voice."""
    if rate_factor <= 0:
        raise TTSError(f"rate_factor must be positive, got {rate_factor}")
    if voice.engine == "festival":
        return synthesize_many(voice, [text], [rate_factor], [pitch_semitones])[0]
    if voice.engine == "flite":
        f0 = None
        ctl = {"duration_stretch": round(1.0 / rate_factor, 4)}
        if voice.voice in flite.F0_VOICES:
            f0 = flite.DEFAULT_F0_HZ[voice.voice] * 2 ** (pitch_semitones / 12.0)
            ctl["int_f0_target_mean"] = round(f0, 1)
        try:
            x, sr, ph = flite.synthesize(text, voice.voice, 1.0 / rate_factor, f0)
        except flite.FliteError as ex:
            raise TTSError(str(ex)) from None
        return _finish(x, sr, ph, voice, text, rate_factor, pitch_semitones, ctl, 1.0,
                       0.0 if f0 is not None else 100.0 * pitch_semitones)
    if voice.engine == "espeak":
        wpm = int(round(espeak.DEFAULT_RATE_WPM * rate_factor))
        # espeak's pitch parameter is a 0-99 scale, not Hz; ~4 units per semitone around 50
        ep = int(np.clip(round(espeak.DEFAULT_PITCH + 4.0 * pitch_semitones), 0, 99))
        name = f"{voice.voice}+{voice.variant}" if voice.variant else voice.voice
        try:
            x, sr, ph = espeak.synthesize(text, name, wpm, ep)
        except espeak.EspeakError as ex:
            raise TTSError(str(ex)) from None
        return _finish(x, sr, ph, voice, text, rate_factor, pitch_semitones,
                       {"espeak_rate_wpm": wpm, "espeak_pitch": ep}, 1.0, 0.0)
    raise TTSError(f"unknown engine {voice.engine!r}; known: {', '.join(ENGINES)}")
