"""Forced alignment of a transcript to speech with pocketsphinx (ARPAbet phones, seconds).

`align(samples, text)` -> list[Phone] (phone_set="arpabet", word on each phone, silences "SIL").
Pitfalls handled (each found by failing, see docs/corpus.md):
  * 0.3 s of silence is padded at both ends (speech touching the file edge makes the second,
    state-level pass fail) and subtracted from every time afterwards;
  * the word pass can stop early without an error and return a partial path: the aligned words
    are compared with the transcript, and a mismatch is retried with wider beams, then without
    filler words; what still fails raises AlignmentError (never a silent partial alignment);
  * words missing from the bundled CMU dictionary get festival's lexicon / letter-to-sound
    pronunciation (`(lex.lookup "word")`), converted to ARPAbet and added with add_word.
Numbers written as digits are spelled out first ("42" -> "forty two").
"""
from __future__ import annotations

import re
import shutil
import subprocess
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from .phones import Phone

SAMPLE_RATE = 16000
PAD_SECONDS = 0.3
FRAME_SECONDS = 0.01          # pocketsphinx frames are 10 ms
LOST_MAX_S = 0.06             # phones pushed into the padding: at most this long in all
# (decoder options) per attempt: default beams, wide beams, wide beams without fillers
ATTEMPTS: Tuple[Dict, ...] = (
    {},
    {"beam": 1e-80, "pbeam": 1e-80, "wbeam": 1e-60},
    {"beam": 1e-80, "pbeam": 1e-80, "wbeam": 1e-60, "fsgusefiller": False},
)
# festival "radio" phones that the pocketsphinx en-us model does not have
_FEST_TO_ARPA = {"ax": "AH", "axr": "ER", "ix": "IH", "ux": "UW", "dx": "D", "nx": "N",
                 "hv": "HH", "el": "AH L", "em": "AH M", "en": "AH N", "zh": "ZH"}
_MODEL_PHONES = frozenset("AA AE AH AO AW AY B CH D DH EH ER EY F G HH IH IY JH K L M N NG OW OY P "
                          "R S SH T TH UH UW V W Y Z ZH".split())
_ONES = "zero one two three four five six seven eight nine ten eleven twelve thirteen fourteen " \
        "fifteen sixteen seventeen eighteen nineteen".split()
_TENS = "_ _ twenty thirty forty fifty sixty seventy eighty ninety".split()


class AlignmentError(ValueError):
    """The transcript could not be aligned to the audio (the message says why)."""


class _StatePhones(NamedTuple):
    """One state-pass alignment read back (Aligner._phones)."""
    phones: List[Phone]              # seconds, padding removed, neighbouring silences merged
    inside: List[str]                # transcript words that kept a phone inside the audio
    lost: List[Tuple[str, float]]    # (label, seconds) of phones left in the padding


def number_words(n: int) -> List[str]:
    """Spell a non-negative integer below one million in English words."""
    if n < 20:
        return [_ONES[n]]
    if n < 100:
        return [_TENS[n // 10]] + ([_ONES[n % 10]] if n % 10 else [])
    if n < 1000:
        return [_ONES[n // 100], "hundred"] + (number_words(n % 100) if n % 100 else [])
    if n < 1_000_000:
        return number_words(n // 1000) + ["thousand"] + (number_words(n % 1000) if n % 1000 else [])
    return [w for d in str(n) for w in number_words(int(d))]


def normalize_words(text: str) -> List[str]:
    """Transcript -> lower-case words (apostrophes kept, digits spelled, other punctuation dropped).
    Annotation tags in angle brackets (<VOCNOISE>, <laugh>: a noise, not words) are dropped; a
    bracketed partial word ([adif]) is kept, as it was spoken."""
    text = re.sub(r"<[A-Za-z_-]+>", " ", text).lower().replace("&", " and ")
    words: List[str] = []
    for tok in re.findall(r"[a-z0-9']+(?:\.[0-9]+)?", text):
        if re.fullmatch(r"[0-9]+\.[0-9]+", tok):
            a, b = tok.split(".")
            words += number_words(int(a)) + ["point"] + [_ONES[int(c)] for c in b]
        elif tok.isdigit():
            words += number_words(int(tok)) if len(tok) <= 6 else [_ONES[int(c)] for c in tok]
        else:
            parts = re.findall(r"[a-z']+|[0-9]+", tok)
            for p in parts:
                words += number_words(int(p)) if p.isdigit() else [p.strip("'")]
    return [w for w in words if w]


def festival_pronunciations(words: Sequence[str]) -> Dict[str, str]:
    """ARPAbet pronunciations from festival's lexicon (+ letter-to-sound rules), one process."""
    if not words:
        return {}
    if not shutil.which("festival"):
        raise AlignmentError(f"words {', '.join(words[:5])} are not in the pocketsphinx dictionary "
                             f"and festival (for their pronunciation) is not installed")
    script = "".join(f'(print (lex.lookup "{w}"))\n' for w in words)
    r = subprocess.run(["festival", "--pipe"], input=script, capture_output=True, text=True,
                       timeout=120)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("(")]
    out: Dict[str, str] = {}
    for w, ln in zip(words, lines):
        # ("word" POS (((p h o n) stress) ...)) -> the phone symbols inside the syllables
        m = re.match(r'^\("(?:[^"\\]|\\.)*"\s+\S+\s+(.*)\)$', ln.strip())
        syms = re.findall(r"[a-z]+", m.group(1)) if m else []
        arpa: List[str] = []
        for s in syms:
            m = _FEST_TO_ARPA.get(s, s.upper())
            arpa += [p for p in m.split() if p in _MODEL_PHONES]
        if arpa:
            out[w] = " ".join(arpa)
    return out


def pcm16(x: np.ndarray) -> bytes:
    """float samples in [-1, 1] (clipped) -> 16-bit PCM bytes, as pocketsphinx reads them."""
    return (np.clip(x, -1, 1) * 32767).astype(np.int16).tobytes()


class FreshDecoder:
    """A pocketsphinx decoder whose every utterance starts from the feature state of a new one.
    Why: pocketsphinx carries its feature state (the live cepstral mean, the noise estimate) from
    each utterance into the next, so a recognition or an alignment depended on what the decoder
    had heard before (in one process, 3 of 12 LibriSpeech recognitions and 1 of 10 VCTK alignments
    changed with the order; resetting the mean alone is not enough), and so did the labels of
    `corpus label-real` with its workers and a second clip in one Blender session.
    opts: pocketsphinx.Decoder options (16 kHz, quiet)."""

    def __init__(self, **opts):
        from pocketsphinx import Decoder
        self.decoder = Decoder(samprate=SAMPLE_RATE, loglevel="FATAL", **opts)

    def decode(self, raw: bytes, fresh: bool = True):
        """Decode one utterance: raw is 16 kHz mono 16-bit PCM bytes; fresh=False continues from
        the state the last utterance left (a second pass over the same audio). Returns the
        pocketsphinx decoder (its hyp(), seg(), get_alignment())."""
        d = self.decoder
        if fresh:
            d.reinit_feat()          # the feature computation as new (about a millisecond)
        d.start_utt()
        d.process_raw(raw, full_utt=True)
        d.end_utt()
        return d


def _decoder(opts: Dict) -> FreshDecoder:
    return FreshDecoder(lm=None, **opts)


def _base(word: str) -> str:
    return re.sub(r"\(\d+\)$", "", word).lower()


class Aligner:
    """Reusable aligner (keeps the decoders and the out-of-vocabulary words it learnt)."""

    def __init__(self):
        self._decoders: Dict[int, FreshDecoder] = {}
        self._added: Dict[str, str] = {}

    def _get(self, attempt: int):
        d = self._decoders.get(attempt)
        if d is None:
            d = self._decoders[attempt] = _decoder(ATTEMPTS[attempt])
            for w, pron in self._added.items():
                d.decoder.add_word(w, pron, True)
        return d

    def _ensure_words(self, words: Sequence[str]) -> None:
        d = self._get(0).decoder
        missing = sorted({w for w in words if w not in self._added and d.lookup_word(w) is None})
        if not missing:
            return
        prons = festival_pronunciations(missing)
        for w in missing:
            # festival's lexicon has no possessives: "waldo's" = "waldo" + Z
            if w not in prons and w.endswith("'s"):
                base = w[:-2]
                pron = d.lookup_word(base) or festival_pronunciations([base]).get(base)
                if pron:
                    prons[w] = pron + " Z"
        unknown = [w for w in missing if w not in prons]
        if unknown:
            raise AlignmentError(f"no pronunciation for {', '.join(unknown)} (not in the CMU "
                                 f"dictionary and festival gave none)")
        for w in missing:
            self._added[w] = prons[w]
            for dec in self._decoders.values():
                dec.decoder.add_word(w, prons[w], True)

    def align(self, samples: np.ndarray, text: str, rate: int = SAMPLE_RATE) -> List[Phone]:
        """Align `text` to 16 kHz mono float32 `samples`. Raises AlignmentError on any failure."""
        if rate != SAMPLE_RATE:
            raise AlignmentError(f"align needs {SAMPLE_RATE} Hz audio, got {rate} Hz: resample first")
        x = np.asarray(samples, np.float32)
        if x.ndim != 1 or x.size < int(0.05 * SAMPLE_RATE):
            raise AlignmentError(f"audio must be mono and at least 50 ms long, got shape {x.shape}")
        if not np.isfinite(x).all():
            raise AlignmentError("audio contains NaN or infinite samples")
        words = normalize_words(text)
        if not words:
            raise AlignmentError(f"transcript {text!r} has no words to align")
        self._ensure_words(words)
        pad = np.zeros(int(PAD_SECONDS * SAMPLE_RATE), np.float32)
        peak = float(np.max(np.abs(x))) or 1.0
        scale = 1.0 / peak if peak > 1.0 else 1.0
        raw = pcm16(np.concatenate([pad, x * scale, pad]))
        problems = []
        for attempt in range(len(ATTEMPTS)):
            fd = self._get(attempt)
            d = fd.decoder
            try:
                d.set_align_text(" ".join(words))
                fd.decode(raw)
                seg = d.seg() if d.hyp() is not None else None
                if seg is None:
                    problems.append(f"attempt {attempt + 1}: the word pass found no path")
                    continue
                got = [_base(s.word) for s in seg if not s.word.startswith(("<", "[", "+"))]
                if got != words:
                    problems.append(f"attempt {attempt + 1}: word pass matched {len(got)} of "
                                    f"{len(words)} words")
                    continue
                d.set_alignment()
                fd.decode(raw, fresh=False)      # the state pass from the word pass's mean
                got_phones = self._phones(d.get_alignment(), len(x) / SAMPLE_RATE)
            except RuntimeError as ex:   # pocketsphinx reports search failures this way
                problems.append(f"attempt {attempt + 1}: {ex}")
                continue
            lost, inside = got_phones.lost, got_phones.inside
            if sum(t for _, t in lost) > LOST_MAX_S:
                problems.append(f"attempt {attempt + 1}: {len(lost)} phones "
                                f"({' '.join(n for n, _ in lost[:6])}) fell in the padding "
                                f"outside the audio")
                continue
            # every word must keep at least one phone inside the audio (not only in the padding)
            if inside != words:
                problems.append(f"attempt {attempt + 1}: only {len(inside)} of {len(words)} words "
                                f"have phones inside the audio (the rest fell in the padding)")
                continue
            return got_phones.phones
        raise AlignmentError(f"could not align {len(words)} words ({' '.join(words[:8])}"
                             f"{' ...' if len(words) > 8 else ''}): " + "; ".join(problems))

    @staticmethod
    def _phones(alignment, total_s: float) -> _StatePhones:
        """A pocketsphinx state alignment (words of phones, frames from the padded start) ->
        _StatePhones; a phone is lost when under half a frame of it lies inside the audio."""
        out: List[Phone] = []
        inside: List[str] = []
        lost: List[Tuple[str, float]] = []
        for w in alignment:
            name = w.name
            filler = name.startswith(("<", "[", "+"))
            kept = False
            for p in w:
                a0 = p.start * FRAME_SECONDS - PAD_SECONDS
                b0 = (p.start + p.duration) * FRAME_SECONDS - PAD_SECONDS
                a, b = max(a0, 0.0), min(b0, total_s)
                if b - a < 0.5 * FRAME_SECONDS:
                    if not filler and p.name not in ("SIL", "sil"):
                        lost.append((p.name, b0 - a0))
                    continue
                if not filler and not kept:
                    inside.append(_base(name))
                    kept = True
                label = "SIL" if filler or p.name in ("SIL", "sil") else p.name
                if out and label == "SIL" and out[-1].label == "SIL":
                    out[-1] = Phone("SIL", out[-1].start, b, "arpabet")
                    continue
                out.append(Phone(label, a, b, "arpabet", None if label == "SIL" else _base(name)))
        if out and out[-1].end < total_s:
            if out[-1].label == "SIL":
                out[-1] = Phone("SIL", out[-1].start, total_s, "arpabet")
            else:
                out.append(Phone("SIL", out[-1].end, total_s, "arpabet"))
        return _StatePhones(out, inside, lost)


_default: Optional[Aligner] = None


def align(samples: np.ndarray, text: str, rate: int = SAMPLE_RATE) -> List[Phone]:
    """Forced alignment with a process-wide Aligner. See Aligner.align."""
    global _default
    if _default is None:
        _default = Aligner()
    return _default.align(samples, text, rate)
