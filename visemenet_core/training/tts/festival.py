"""festival 2.5 (Debian): waveforms plus exact segment end times (`utt.save.segs`).

Many sentences go through one festival process (its start-up is ~0.2 s); each sentence gives a
RIFF wav and a .segs file ("end_time 100 phone" lines) in a temporary folder.
Rate: `Duration_Stretch` works on the diphone voices; the HTS voice ignores it (the caller
then changes tempo with sox, see tts.synthesize). The English voices' phones are festival's
"radio" set (ARPAbet in lower case plus pau), phone_set="festival"; the Italian voices' (the
Italian FESTIVAL Modules' SAMPA-like set, italian_scm/italian_phoneset.scm) come back in IPA,
phone_set="ipa", as espeak-ng's do.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from typing import List, Optional, Sequence, Tuple

import numpy as np

from ...phones import Phone, from_end_times

VOICES = ("kal_diphone", "ked_diphone", "cmu_us_slt_arctic_hts", "lp_diphone", "pc_diphone")
# voice -> language of the texts it reads (the others: "en"). lp (female) and pc (male) are the
# Italian FESTIVAL Modules' diphone voices (Debian festvox-italp16k / festvox-itapc16k): diphones
# cut from a real Italian speaker, unaspirated stops and geminates included
LANGUAGE = {"lp_diphone": "it", "pc_diphone": "it"}
# voices whose synthesis honours Duration_Stretch
STRETCH_VOICES = frozenset({"kal_diphone", "ked_diphone", "lp_diphone", "pc_diphone"})
# the Italian phone set in IPA; a trailing "1" (stressed vowel) is dropped first. A geminate is
# two phones in a row ("tutti": t u t t i)
ITALIAN_IPA = {"i": "i", "e": "e", "E": "ɛ", "a": "a", "o": "o", "O": "ɔ", "u": "u",
               "j": "j", "w": "w", "p": "p", "t": "t", "k": "k", "b": "b", "d": "d", "g": "g",
               "f": "f", "s": "s", "S": "ʃ", "v": "v", "z": "z", "Z": "ʒ",
               "ts": "ts", "tS": "tʃ", "dz": "dz", "dZ": "dʒ",
               "m": "m", "n": "n", "J": "ɲ", "ng": "ŋ", "nf": "ɱ", "l": "l", "L": "ʎ", "r": "r",
               "#": "pau"}


def italian_ipa(label: str) -> str:
    """One Italian FESTIVAL phone -> IPA ("pau" for its pause "#"); unknown ones fail loudly."""
    base = label[:-1] if label.endswith("1") and label[:-1] in ITALIAN_IPA else label
    if base not in ITALIAN_IPA:
        raise FestivalError(f"Italian festival phone {label!r} has no IPA entry in "
                            f"tts/festival.py ITALIAN_IPA: add it there")
    return ITALIAN_IPA[base]


# language -> how its .segs labels become phones: (phone set, label mapper or None)
_PHONES_OF_LANGUAGE = {"en": ("festival", None), "it": ("ipa", italian_ipa)}


def phone_set(voice: str) -> str:
    """The phone set (schema.PHONE_SETS) of a voice's phones."""
    return _PHONES_OF_LANGUAGE[LANGUAGE.get(voice, "en")][0]


def phone_label(voice: str, label: str) -> str:
    """One of the voice's own phone labels (.segs, its phone set) in phone_set(voice)."""
    mapper = _PHONES_OF_LANGUAGE[LANGUAGE.get(voice, "en")][1]
    return mapper(label) if mapper else label


class FestivalError(RuntimeError):
    """festival missing, voice not installed, or a sentence failed (message says which)."""


def _scheme_string(text: str) -> str:
    # festival strings: backslash and double quote need escaping; newlines would split commands
    return '"' + " ".join(text.split()).replace("\\", "\\\\").replace('"', '\\"') + '"'


def available_voices() -> List[str]:
    """The VOICES festival can load here (asks festival itself)."""
    if not shutil.which("festival"):
        return []
    out = subprocess.run(["festival", "--pipe"], input="(print (voice.list))\n",
                         capture_output=True, text=True, timeout=60).stdout
    names = out.replace("(", " ").replace(")", " ").split()
    return [v for v in VOICES if v in names]


def synthesize_batch(texts: Sequence[str], voice: str, duration_stretch=1.0,
                     timeout_s: float = 600.0) -> List[Tuple[np.ndarray, int, List[Phone]]]:
    """Speak each text with one festival process. Returns (float32 samples, rate Hz, phones).

    duration_stretch: one factor (>1 slower) or one per text; ignored by the HTS voice.
    """
    stretches = ([float(duration_stretch)] * len(texts) if np.isscalar(duration_stretch)
                 else [float(v) for v in duration_stretch])
    if not shutil.which("festival"):
        raise FestivalError("festival not installed (Debian package festival)")
    if voice not in VOICES:
        raise FestivalError(f"festival voice {voice!r} unknown; known: {', '.join(VOICES)}")
    import soundfile as sf
    tmp = tempfile.mkdtemp(prefix="vn_festival_")
    try:
        lines = [f"(voice_{voice})"]
        for i, t in enumerate(texts):
            if voice in STRETCH_VOICES:
                lines.append(f"(Parameter.set 'Duration_Stretch {stretches[i]:.4f})")
            if not t.strip():
                raise FestivalError(f"festival: text {i} is empty")
            w, s = os.path.join(tmp, f"{i}.wav"), os.path.join(tmp, f"{i}.segs")
            lines.append(f'(set! u (SynthText {_scheme_string(t)}))'
                         f'(utt.save.wave u "{w}" \'riff)(utt.save.segs u "{s}")')
        script = os.path.join(tmp, "run.scm")
        with open(script, "w", encoding="latin-1", errors="replace") as f:
            f.write("\n".join(lines) + "\n")
        r = subprocess.run(["festival", "--batch", script], capture_output=True, text=True,
                           timeout=timeout_s)
        out = []
        for i, t in enumerate(texts):
            w, s = os.path.join(tmp, f"{i}.wav"), os.path.join(tmp, f"{i}.segs")
            if not (os.path.exists(w) and os.path.exists(s)):
                raise FestivalError(f"festival voice {voice}: no output for text {i} {t[:60]!r} "
                                    f"(stderr: {r.stderr.strip()[-300:]})")
            x, sr = sf.read(w, dtype="float32", always_2d=True)
            out.append((x[:, 0].copy(), int(sr), read_segs(s, voice, len(x) / sr)))
        return out
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def read_segs(path: str, voice: str, total_s: Optional[float] = None) -> List[Phone]:
    """Parse a festival .segs file (header up to '#', then 'end_time 100 phone') written by
    `voice`; the phones in phone_set(voice) (the Italian voices' mapped to IPA)."""
    def ends():
        body = False
        with open(path, encoding="latin-1") as f:
            for line in f:
                if not body:
                    body = line.strip() == "#"
                    continue
                parts = line.split()
                if len(parts) >= 3:
                    yield phone_label(voice, parts[2]), float(parts[0])
    return from_end_times(ends(), phone_set(voice), total_s)
