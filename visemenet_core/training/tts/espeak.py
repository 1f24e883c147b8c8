"""espeak-ng through its C library (ctypes): audio plus exact phoneme start times.

The library reports a PHONEME event per phone with `audio_position` (ms from the start of the
synthesis); a phone ends where the next one (or the audio) starts. Phone names are IPA (the
library's espeakINITIALIZE_PHONEME_IPA option), so every language maps through schema's IPA
table (phone_set="ipa"). Language-switch pseudo-phonemes such as "(en)" are dropped.

One library instance per process (the library is global state): a module-level lock serialises
calls in threads; corpus workers are separate processes, each with its own instance.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os
import pickle
import re
import threading
import unicodedata
from typing import List, Optional, Tuple

import numpy as np

from ...phones import Phone
from .. import stop_closures

AUDIO_OUTPUT_SYNCHRONOUS = 0x02
INIT_PHONEME_EVENTS = 0x0001
INIT_PHONEME_IPA = 0x0002
INIT_DONT_EXIT = 0x8000
EV_LIST_TERMINATED, EV_WORD, EV_SENTENCE, EV_MARK, EV_PLAY, EV_END, EV_MSG_TERMINATED, EV_PHONEME = range(8)
PARAM_RATE, PARAM_VOLUME, PARAM_PITCH, PARAM_RANGE = 1, 2, 3, 4
CHARS_UTF8 = 1
POS_CHARACTER = 1

DEFAULT_RATE_WPM = 175       # espeak-ng's default speaking rate
MIN_RATE_WPM, MAX_RATE_WPM = 80, 450
DEFAULT_PITCH = 50           # 0..99
# Phonemes whose IPA name espeak-ng 1.51 lacks: the event then carries its mnemonic or "??".
# Found by synthesising 300 fortune sentences per voice (tests/test_phone_coverage.py checks).
_IPA_FIX = {'u"': "ʉ", "a:": "aː", "ɪ^": "ɪ", "i^": "i", "u^": "u"}
_UNKNOWN_IPA = {"de": "ʊɐ"}          # German "UR" (Frankfurt, Kurt)
# Per-language names that are a real IPA symbol for another sound: espeak-ng 1.51 has no IPA
# spelling for the phoneme "y" of two tables and emits the mnemonic, which is IPA for the front
# *rounded* vowel of German "über". Labelled as it stood, each taught a rounded mouth (Eu; UW in
# the DTW route) on an unrounded vowel:
# - Russian ы, close central [ɨ] ("ты", "мы", and "жи", "ши", "ци");
# - Brazilian Portuguese unstressed final e, [ɪ] ("que", "se", "acontece": most sentences).
# German keeps "y": its ü is rounded. Found by listing every corpus language's phone names.
_LANGUAGE_IPA_FIX = {"ru": {"y": "ɨ"}, "pt": {"y": "ɪ"}}
_LANG_SWITCH = re.compile(r"^\(.*\)$")
# Pause symbols the IPA event stream uses ("_" pauses, empty names at clause ends).
_PAUSE = {"", "_", "_:", "_!", "_;", "_^_", " ", "||", "|"}


class EspeakError(RuntimeError):
    """espeak-ng library missing, voice unknown or synthesis failed (message says which)."""


class _Id(ctypes.Union):
    _fields_ = [("number", ctypes.c_int), ("name", ctypes.c_char_p), ("string", ctypes.c_char * 8)]


class _Event(ctypes.Structure):
    _fields_ = [("type", ctypes.c_int), ("unique_identifier", ctypes.c_uint),
                ("text_position", ctypes.c_int), ("length", ctypes.c_int),
                ("audio_position", ctypes.c_int), ("sample", ctypes.c_int),
                ("user_data", ctypes.c_void_p), ("id", _Id)]


_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(ctypes.c_short), ctypes.c_int,
                             ctypes.POINTER(_Event))
_lock = threading.Lock()
_state = {"lib": None, "rate": None, "cb": None, "pid": None}
_buf: dict = {"wav": [], "events": []}


def _on_synth(wav, n, events):
    if n > 0 and wav:
        _buf["wav"].append(np.ctypeslib.as_array(wav, shape=(n,)).copy())
    i = 0
    while True:
        ev = events[i]
        if ev.type == EV_LIST_TERMINATED:
            break
        if ev.type == EV_PHONEME:
            name = bytes(ev.id.string).split(b"\0", 1)[0].decode("utf-8", "replace")
            _buf["events"].append((ev.audio_position, name))
        elif ev.type == EV_WORD:
            # text_position is 1-based, in characters of the UTF-8 input
            _buf["events"].append((ev.audio_position, (ev.text_position - 1, ev.length)))
        i += 1
    return 0


def _library_path() -> str:
    for cand in ("libespeak-ng.so.1", ctypes.util.find_library("espeak-ng")):
        if cand:
            try:
                ctypes.CDLL(cand)
                return cand
            except OSError:
                continue
    try:  # the PyPI wheel ships its own library and data
        import espeakng_loader  # type: ignore
        return espeakng_loader.get_library_path()
    except ImportError:
        pass
    raise EspeakError("libespeak-ng not found: install the Debian package libespeak-ng1 "
                      "(or pip install espeakng-loader)")


def _lib():
    if _state["lib"] is not None and _state["pid"] == os.getpid():
        return _state["lib"]
    lib = ctypes.CDLL(_library_path())
    lib.espeak_Initialize.restype = ctypes.c_int
    lib.espeak_Initialize.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_char_p, ctypes.c_int]
    data = None
    try:
        import espeakng_loader  # type: ignore
        if _library_path() == espeakng_loader.get_library_path():
            data = espeakng_loader.get_data_path().encode()
    except ImportError:
        pass
    rate = lib.espeak_Initialize(AUDIO_OUTPUT_SYNCHRONOUS, 0, data,
                                 INIT_PHONEME_EVENTS | INIT_PHONEME_IPA | INIT_DONT_EXIT)
    if rate <= 0:
        raise EspeakError(f"espeak_Initialize failed (returned {rate})")
    cb = _CALLBACK(_on_synth)
    lib.espeak_SetSynthCallback(cb)
    lib.espeak_SetVoiceByName.argtypes = [ctypes.c_char_p]
    lib.espeak_SetParameter.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.c_int]
    lib.espeak_Synth.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_uint, ctypes.c_int,
                                 ctypes.c_uint, ctypes.c_uint, ctypes.c_void_p, ctypes.c_void_p]
    _state.update(lib=lib, rate=rate, cb=cb, pid=os.getpid())
    return lib


def _synth_raw(lib, text: str, voice: str, rate_wpm: int, pitch: int,
               pitch_range: Optional[int]):
    """(int16 samples, events) or an error string; runs in the calling process."""
    if lib.espeak_SetVoiceByName(voice.encode()) != 0:
        return (f"espeak-ng: unknown voice {voice!r} (see `espeak-ng --voices` and the variants "
                f"in espeak-ng-data/voices/!v)")
    lib.espeak_SetParameter(PARAM_RATE, int(np.clip(rate_wpm, MIN_RATE_WPM, MAX_RATE_WPM)), 0)
    lib.espeak_SetParameter(PARAM_PITCH, int(np.clip(pitch, 0, 99)), 0)
    if pitch_range is not None:
        lib.espeak_SetParameter(PARAM_RANGE, int(np.clip(pitch_range, 0, 99)), 0)
    _buf["wav"], _buf["events"] = [], []
    raw = text.encode("utf-8") + b"\0"
    err = lib.espeak_Synth(raw, len(raw), 0, POS_CHARACTER, 0, CHARS_UTF8, None, None)
    lib.espeak_Synchronize()
    if err != 0:
        return f"espeak-ng: espeak_Synth failed with code {err} for voice {voice!r}"
    wav = np.concatenate(_buf["wav"]) if _buf["wav"] else np.zeros(0, np.int16)
    return wav, list(_buf["events"])


def _synth_isolated(lib, *args):
    """Synthesise in a forked child. The library keeps state from one sentence to the next
    (measured: a German sentence before an English one changes the English audio by ~10 ms),
    so for a corpus that must not depend on the order of work every sentence starts from the
    same freshly initialised state: the parent only initialises, each child speaks once."""
    rfd, wfd = os.pipe()
    pid = os.fork()
    if pid == 0:          # child: speak, send, leave without running the parent's exit handlers
        code = 0
        try:
            os.close(rfd)
            res = _synth_raw(lib, *args)
            data = pickle.dumps(res if isinstance(res, str) else (res[0].tobytes(), res[1]))
            with os.fdopen(wfd, "wb") as f:
                f.write(data)
        except BaseException:
            code = 1
        os._exit(code)
    os.close(wfd)
    with os.fdopen(rfd, "rb") as f:
        data = f.read()
    _, status = os.waitpid(pid, 0)
    if status != 0 or not data:
        return f"espeak-ng: synthesis process failed (status {status}) for voice {args[1]!r}"
    res = pickle.loads(data)
    if isinstance(res, str):
        return res
    return np.frombuffer(res[0], np.int16), res[1]


def synthesize(text: str, voice: str = "en-us", rate_wpm: int = DEFAULT_RATE_WPM,
               pitch: int = DEFAULT_PITCH, pitch_range: Optional[int] = None,
               isolate: bool = True,
               stops_at_closure: bool = True) -> Tuple[np.ndarray, int, List[Phone]]:
    """Speak `text` with espeak-ng voice `voice` ("en-us", "de", "en+f3" ...).

    rate_wpm: words per minute (80..450); pitch: 0..99 (50 = voice default).
    isolate: speak in a forked child (~5 ms more) so the result does not depend on earlier calls.
    Returns (float32 samples in [-1, 1], sample rate in Hz, IPA phones with times in seconds).
    stops_at_closure: each stop starts at its closure (stop_closures.snap_phones), not at its
    release where the library's event puts it: the closure's silence belongs to the stop, as a
    forced aligner says. False: the library's own times (the espeak_dtw route's references).
    """
    if not text or not text.strip():
        raise EspeakError("espeak-ng: empty text")
    with _lock:
        lib = _lib()
        args = (text, voice, rate_wpm, pitch, pitch_range)
        res = _synth_isolated(lib, *args) if isolate and hasattr(os, "fork") else \
            _synth_raw(lib, *args)
        sr = int(_state["rate"])
    if isinstance(res, str):
        raise EspeakError(res)
    wav, events = res
    x = wav.astype(np.float32) / 32768.0
    lang = voice.split("+")[0].split("-")[0]
    phones = absorb_sounding_pauses(_events_to_phones(events, len(x) / sr, text, lang), x, sr)
    return x, sr, (stop_closures.snap_phones(phones, x, sr) if stops_at_closure else phones)


SOUNDING_PAUSE_DB = -25.0     # a "pause" this close to the speech level is not a pause


def absorb_sounding_pauses(phones: List[Phone], x: np.ndarray, sr: int) -> List[Phone]:
    """Remove internal pauses the audio does not have.

    espeak-ng emits short pause phonemes ("_", ~40 ms) at many word boundaries where the audio
    goes on at full level (measured: 18% of espeak silence frames were within 10 dB of the vowel
    level, against 1-2% for festival/flite). An internal pause whose RMS is within 25 dB of the
    utterance's speech level is split between its neighbours at its midpoint.
    """
    if len(phones) < 3 or len(x) == 0:
        return phones
    n = max(1, int(0.02 * sr))
    m = len(x) // n
    if m == 0:
        return phones
    p = np.mean(x[:m * n].astype(np.float64).reshape(m, n) ** 2, axis=1)
    speech = p[p > p.max() * 1e-4]
    ref = float(np.mean(speech)) if len(speech) else 0.0
    if ref <= 0:
        return phones
    out = list(phones)
    k = 1
    while k < len(out) - 1:
        ph = out[k]
        if ph.label == "sil" and out[k - 1].label != "sil" and out[k + 1].label != "sil":
            a, b = int(ph.start * sr), int(ph.end * sr)
            seg = x[a:b].astype(np.float64)
            level = 10 * np.log10(np.mean(seg ** 2) / ref + 1e-12) if len(seg) else -99.0
            if level > SOUNDING_PAUSE_DB:
                mid = 0.5 * (ph.start + ph.end)
                prev, nxt = out[k - 1], out[k + 1]
                out[k - 1] = Phone(prev.label, prev.start, mid, prev.phone_set, prev.word)
                out[k + 1] = Phone(nxt.label, mid, nxt.end, nxt.phone_set, nxt.word)
                del out[k]
                continue
        k += 1
    return out


def _modifier_only(label: str) -> bool:
    """True for an event name made only of diacritics/modifier letters (no segment of its own)."""
    return all(unicodedata.combining(c) or unicodedata.category(c) in ("Lm", "Sk", "Mn")
               or c in "ːˑ'" for c in label)


def fix_ipa(name: str, language: str = "") -> str:
    """Repair event names espeak-ng gives without a proper IPA spelling (language: the voice's
    language code, "ru" for "ru+m2")."""
    fixed = _LANGUAGE_IPA_FIX.get(language, {}).get(name)
    if fixed:
        return fixed
    if name in _IPA_FIX:
        return _IPA_FIX[name]
    if "?" in name:
        return _UNKNOWN_IPA.get(language, "ə")
    return name


def _events_to_phones(events, total_s: float, text: str = "", language: str = "") -> List[Phone]:
    """(audio_position ms, IPA name | (char offset, length) of a word start) events -> Phones."""
    marks = []           # (start_s, label, word text)
    word = None
    for pos, name in events:
        if isinstance(name, tuple):
            word = text[name[0]:name[0] + name[1]] or None
            continue
        if _LANG_SWITCH.match(name):
            continue
        label = "sil" if name.strip() in _PAUSE else fix_ipa(name, language)
        if label != "sil" and _modifier_only(label):
            # e.g. Polish palatalisation "ʲ" comes as its own event: it belongs to the phone before
            if marks and marks[-1][1] != "sil":
                marks[-1] = (marks[-1][0], marks[-1][1] + label, marks[-1][2])
            continue
        marks.append((pos / 1000.0, label, word))
    # A phone whose event has the same time as the next one (espeak-ng: /l/ before a fricative,
    # "bells") is realised in the transition out of the phone before: give it that phone's last
    # third instead of dropping it.
    for k in range(1, len(marks) - 1):
        (s0, l0, _), (s1, l1, w1), (s2, _, _) = marks[k - 1], marks[k], marks[k + 1]
        if s2 - s1 <= 0 and s1 > s0 and l0 != "sil" and l1 != "sil":
            marks[k] = (s0 + (s1 - s0) * 2.0 / 3.0, l1, w1)
    phones: List[Phone] = []
    t0 = 0.0
    for k, (start, label, w) in enumerate(marks):
        end = marks[k + 1][0] if k + 1 < len(marks) else total_s
        start = max(start, t0)
        end = min(max(end, start), total_s)
        if end - start <= 0:
            continue
        if phones and phones[-1].label == "sil" and label == "sil":
            phones[-1] = Phone("sil", phones[-1].start, end, "ipa")
        else:
            phones.append(Phone(label, start, end, "ipa", None if label == "sil" else w))
        t0 = end
    if phones and phones[0].start > 0:
        phones.insert(0, Phone("sil", 0.0, phones[0].start, "ipa"))
    if phones and phones[-1].end < total_s:
        phones.append(Phone("sil", phones[-1].end, total_s, "ipa"))
    return phones
