"""Known text -> phone labels on real speech in any espeak-ng language, without an acoustic model.

The one job of this module: align a transcript to a real recording when no aligner of that
language exists here (pocketsphinx has en-us only). Route "espeak_dtw" (issue 13):

1. render the text with espeak-ng in the utterance's language (tts/espeak.py: audio plus the exact
   start of every phoneme, IPA), resampled to 16 kHz (align's reference "espeak", the route's;
   "festival" renders with festival's diphone voices of the language instead: measured and not
   used, see FESTIVAL_VOICES). The speaking rate is matched to the recording
   in a second rendering (see `align`) so that the warp stays near the diagonal; the
   voice and 4 of its variants (VARIANTS, other speakers of the same phones) are each warped and
   every boundary is the median of the 5 (measured on English: median boundary error 25 -> 22 ms,
   lip closure 0.84 -> 0.87 against one rendering);
2. features of both (visemenet_core.features, 10 ms frames): MFCC 1..12 with per-utterance mean
   and variance removed over the speech frames (the channel and the speaker's vocal tract differ
   between espeak and the recording, CMVN removes the constant part), their deltas (weight
   DELTA_WEIGHT), and log energy placed between the utterance's pause threshold and its speech
   level (weight ENERGY_WEIGHT; speech vs pause). Labelling is offline, so the whole utterance's
   statistics are used, not channel_norm's causal running CMN (which starts from a training prior
   and lags for the first second: fine for streaming, worse for a short prompt);
3. dynamic time warping on the speech spans (plus DTW_MARGIN frames of pause each side), numpy
   only: symmetric steps (diagonal weight 2), a Sakoe-Chiba band around the line between the two
   ends, one row at a time with the horizontal recursion solved by a prefix-minimum
   (np.minimum.accumulate), then a backtrack;
4. every espeak phone boundary is carried through the warping path onto the recording (between
   the last recorded frame the path gives the reference frame before the boundary and the first it
   gives the frame after), each phone keeps at least MIN_PHONE_S; quiet runs of MIN_PAUSE_S the
   text did not mark become pauses (add_pauses), espeak pauses over sounding audio are given to
   their neighbours (absorb_sounding_pauses);
5. each stop is moved onto the energy dip of its closure where one lies beside its warped span
   (training/stop_closures.py): the warp often gives a silent closure to the phone before. The
   references keep espeak's own stop times (a stop from its release): moved onto their closures
   before the warp too, the closures took in pauses the speaker made before a stop (measured on
   English, bench/dtw_route.py: rest in pauses 0.904 -> 0.872, for shape 0.906 -> 0.910).

Times: seconds in every Phone; DTW works on 10 ms feature frames, frame t centred at
0.01 t + 0.0125 s (features.py), and the mapping uses that centre on both sides.

Phones come out twice: `ipa` (espeak's own IPA phones with the warped times, phone_set "ipa")
and `phones` (ARPAbet, phone_set "arpabet", pauses "SIL"), the labels realspeech.py stores and the
kit's measures (mouth_measures.phone_key / PHONE_MOUTHS) are defined on.

IPA -> ARPAbet (IPA_ARPABET), one rule: the ARPAbet phone whose schema phoneme group
(schema.GROUP_IPA) is the IPA segment's own group, so the animator gives the same visemes from
the ARPAbet label as from the IPA; within the group the phonetically nearest. Choices:
  * monophthongs e, o (it/fr/ru) -> EH, AO (not the diphthongs EY, OW); a, ä, ɒ, ɐ -> AA;
  * front rounded ø, œ, ɵ, ɞ -> ER (group Eu, mouth E); y, ʏ -> UW (rounded close: mouth F);
  * unrounded back ɤ -> AH, ɯ -> IH (their group Uh has no ARPAbet member: nearest mouth);
  * r-coloured schwa ɚ -> ER, as the CMU dictionary spells it (pocketsphinx's gold says ER);
  * nasal vowels drop the nasalisation (French ɑ̃ -> AA); palatalisation ʲ and length ː dropped;
  * affricates ts, dz -> S, Z (group S); ɕ ʂ ç -> SH, ʑ ʐ ʝ -> ZH, tɕ -> CH, dʑ -> JH;
  * palatal ʎ, ɲ -> Y (group JY); flaps/taps ɾ -> D; c, ɟ -> T, D; velar/uvular x, χ, q -> K;
    ɣ, ɢ -> G; ɴ -> NG; glottal/pharyngeal ʔ, ħ, ʕ, ɦ -> HH;
  * uvular/trilled r (ʁ, ʀ, r) -> R; ɱ -> V, ɸ -> F, β -> W (group WA_PEDAL: lenited b has no
    closure, a B label would demand one);
  * diphthongs aɪ aʊ eɪ oʊ ɔɪ əʊ -> AY AW EY OW OY OW; any other multi-segment phone is split
    into equal parts, one ARPAbet phone per segment.
"""
from __future__ import annotations

from typing import Callable, Dict, List, NamedTuple, Optional, Sequence, Tuple

import numpy as np

from ... import features
from ...audio import SAMPLE_RATE, resample
from ...keys.poses import true_runs
from ...phones import Phone
from ...schema import SILENCE_PHONES, PhoneSetError, ipa_segments, to_ipa
from .. import stop_closures
from ..stop_closures import energy_of

ROUTE = "espeak_dtw"
FPS = 100
# espeak-ng voice per language code (the manifest's / package's language)
VOICES: Dict[str, str] = {"en": "en-us", "fr": "fr", "it": "it", "ru": "ru", "es": "es-419",
                          "de": "de", "pt": "pt-br", "pl": "pl", "ja": "ja", "zh": "cmn"}
SPEECH_DB = 35.0          # frames more than this under the speech level are pause-like, and ...
PAUSE_SPLIT = 0.35        # ... so are those this share of the way from the quiet to the loud level
MIN_PAUSE_S = 0.25        # a quiet run this long is a pause the text did not mark (see add_pauses)
REF_PAD_S = 0.15          # pause padded around the espeak rendering (it starts at once)
DTW_MARGIN = 10           # frames of pause kept each side of the speech span
BAND_FRACTION = 0.2       # Sakoe-Chiba half-width: this share of the longer side ...
BAND_MIN = 25             # ... and at least this many frames
MIN_PHONE_S = 0.01        # every phone keeps at least one frame
NOISE_DBFS = -70.0        # noise floor added to the espeak rendering (its pauses are digital zero)
ENERGY_WEIGHT = 4.0       # weight of the relative log energy among the CMVN'd cepstra
DELTA_WEIGHT = 2.0        # weight of the cepstral deltas
DEFAULT_WPM = 175
VARIANTS: Tuple[str, ...] = ("+f3", "+m3", "+m7", "+f4")   # more espeak voice variants: median of 5 warps
RATE_RANGE = (100, 320)     # espeak rates the reference rendering may use (wpm)
# the renderings the warp can use (align's reference, REFERENCES below): espeak-ng (any VOICES
# language; the default) or festival's diphone voices, cut from real speakers (FESTIVAL_VOICES:
# the languages they read).
# Measured on English (bench/dtw_route.py --reference): festival shape 0.912 against 0.906, closure
# 0.904 / 0.882, but rest 0.881 / 0.904 and the silver ceiling no higher (0.912 / 0.915): not the
# default (docs/corpus.md, "Festival's diphone voices as the reference")
FESTIVAL_VOICES: Dict[str, Tuple[str, ...]] = {"en": ("kal_diphone", "ked_diphone"),
                                               "it": ("lp_diphone", "pc_diphone")}
STRETCH_RANGE = (0.5, 2.0)  # festival Duration_Stretch the reference rendering may use

IPA_ARPABET: Dict[str, str] = {
    # vowels
    "ɑ": "AA", "a": "AA", "ɒ": "AA", "ä": "AA", "ɐ": "AA", "æ": "AE", "ɶ": "AE",
    "ɛ": "EH", "e": "EH", "i": "IY", "ɪ": "IH", "ɨ": "IH", "ɘ": "IH", "o": "AO", "ɔ": "AO",
    "ɤ": "AH", "ɯ": "IH", "u": "UW", "ʊ": "UH", "ʉ": "UW", "ɜ": "ER", "ɝ": "ER", "ɚ": "ER",
    "ø": "ER", "œ": "ER", "ɵ": "ER", "ɞ": "ER", "y": "UW", "ʏ": "UW", "ə": "AH", "ʌ": "AH",
    # consonants
    "ɹ": "R", "r": "R", "ʁ": "R", "ɻ": "R", "ʀ": "R", "ɽ": "R",
    "s": "S", "z": "Z", "ts": "S", "dz": "Z",
    "ʃ": "SH", "ʒ": "ZH", "tʃ": "CH", "dʒ": "JH", "ɕ": "SH", "ʑ": "ZH", "ʂ": "SH", "ʐ": "ZH",
    "tɕ": "CH", "dʑ": "JH", "ç": "SH", "ʝ": "ZH", "tʂ": "CH", "dʐ": "JH",
    "θ": "TH", "ð": "DH", "j": "Y", "ʎ": "Y", "ɲ": "Y",
    "l": "L", "n": "N", "t": "T", "d": "D", "ɫ": "L", "ɾ": "D", "ɬ": "L", "ɮ": "L", "ʈ": "T",
    "ɖ": "D", "ɳ": "N", "ɭ": "L", "c": "T", "ɟ": "D",
    "k": "K", "g": "G", "ŋ": "NG", "x": "K", "ɣ": "G", "q": "K", "ɢ": "G", "χ": "K", "h": "HH",
    "ɦ": "HH", "ʔ": "HH", "ħ": "HH", "ʕ": "HH", "ɴ": "NG",
    "m": "M", "b": "B", "p": "P", "f": "F", "v": "V", "ɱ": "V", "ʋ": "V", "ɸ": "F", "pf": "F",
    "w": "W", "ʍ": "W", "ɥ": "W", "β": "W",
}
DIPHTHONGS: Dict[Tuple[str, ...], str] = {
    ("a", "ɪ"): "AY", ("a", "ʊ"): "AW", ("e", "ɪ"): "EY", ("ɛ", "ɪ"): "EY", ("o", "ʊ"): "OW",
    ("ə", "ʊ"): "OW", ("ɔ", "ɪ"): "OY", ("ɑ", "ɪ"): "AY", ("ɑ", "ʊ"): "AW",
}


class DtwError(ValueError):
    """The text could not be rendered or warped onto the audio (the message says why)."""


class DtwAlignment(NamedTuple):
    phones: List[Phone]       # ARPAbet (phone_set "arpabet", pauses "SIL"), seconds on the recording
    ipa: List[Phone]          # the reference's IPA phones with the warped times (phone_set "ipa")
    cost: float               # mean local feature distance per path step (outlier measure)
    rate_wpm: int             # speaking rate of the reference rendering, espeak words per
                              # minute (festival: DEFAULT_WPM / its Duration_Stretch)
    path: np.ndarray          # (K, 2) int: (recorded frame, reference frame), 10 ms frames


# ---------------------------------------------------------------------------------------------
# phone labels
def ipa_to_arpabet(label: str) -> Tuple[str, ...]:
    """One espeak IPA phone -> ARPAbet phones (() for a pause; see the module docstring)."""
    if label in SILENCE_PHONES or label.strip() in SILENCE_PHONES:
        return ()
    try:
        segs = ipa_segments(label)
    except PhoneSetError as ex:
        raise DtwError(f"{ex}: add the segment to schema.GROUP_IPA and dtw_align.IPA_ARPABET") from None
    segs = tuple(s for k, s in enumerate(segs) if k == 0 or s != segs[k - 1])
    if segs in DIPHTHONGS:
        return (DIPHTHONGS[segs],)
    missing = [s for s in segs if s not in IPA_ARPABET]
    if missing:
        raise DtwError(f"IPA segment {missing[0]!r} of {label!r} has no ARPAbet phone in "
                       f"dtw_align.IPA_ARPABET: add the nearest one")
    out = tuple(IPA_ARPABET[s] for s in segs)
    return tuple(p for k, p in enumerate(out) if k == 0 or p != out[k - 1])


def to_arpabet(ipa: Sequence[Phone]) -> List[Phone]:
    """IPA phones -> ARPAbet phones with the same times (multi-segment phones split evenly;
    adjacent pauses merged into one "SIL")."""
    out: List[Phone] = []
    for p in ipa:
        labels = ipa_to_arpabet(p.label) or ("SIL",)
        step = (p.end - p.start) / len(labels)
        for k, lab in enumerate(labels):
            a, b = p.start + k * step, (p.end if k == len(labels) - 1 else p.start + (k + 1) * step)
            if lab == "SIL" and out and out[-1].label == "SIL":
                out[-1] = Phone("SIL", out[-1].start, b, "arpabet")
            else:
                out.append(Phone(lab, a, b, "arpabet", None if lab == "SIL" else p.word))
    return out


# ---------------------------------------------------------------------------------------------
# features and the speech span
class Levels(NamedTuple):
    """Per-utterance energy levels of natural-log frame energy c0 (features [:, 0])."""
    loud: float               # 99th percentile: the speech level
    quiet: float              # 5th percentile: the pause / noise-floor level (when it has pauses)
    threshold: float          # frames under this are pause-like (see levels)


def levels(c0: np.ndarray) -> Levels:
    """Speech and pause levels of one utterance: the pause threshold sits PAUSE_SPLIT of the way
    from the quiet to the loud level, and never lower than SPEECH_DB under the loud level."""
    c0 = np.asarray(c0, np.float64)
    loud, quiet = float(np.percentile(c0, 99)), float(np.percentile(c0, 5))
    thr = max(quiet + PAUSE_SPLIT * (loud - quiet), loud - SPEECH_DB * np.log(10) / 10.0)
    return Levels(loud, quiet, thr)


def _smooth(c0: np.ndarray, k: int = 3) -> np.ndarray:
    return np.convolve(c0, np.ones(k) / k, mode="same") if len(c0) >= k else c0


def _median(c0: np.ndarray, k: int) -> np.ndarray:
    if len(c0) < k:
        return c0
    h = k // 2
    return np.median(np.lib.stride_tricks.sliding_window_view(np.pad(c0, h, mode="edge"), k), axis=1)


def speech_span(c0: np.ndarray) -> Tuple[int, int]:
    """(first, last + 1) 10 ms frame of speech, given the frame energy c0
    (stop_closures.frame_energy): 9-frame running median of the energy above the utterance's pause
    threshold (`levels`; noise bursts in a pause do not count); (0, 0) when there is none."""
    idx = np.flatnonzero(_median(c0, 9) > levels(c0).threshold)
    return (int(idx[0]), int(idx[-1]) + 1) if len(idx) else (0, 0)


def pause_runs(c0: np.ndarray, total_s: float, min_s: float = None) -> List[Tuple[float, float]]:
    """(start_s, end_s) of the runs of at least `min_s` (default MIN_PAUSE_S) whose 5-frame median
    frame energy (c0, stop_closures.frame_energy) is under the utterance's pause threshold; frame
    t spans [0.01 t, 0.01 (t + 1)); no run ends after total_s (the recording's length, seconds)."""
    min_s = MIN_PAUSE_S if min_s is None else min_s
    if len(c0) < 5:
        return []
    quiet = _median(c0, 5) < levels(c0).threshold
    return [(t / FPS, min(u / FPS, total_s)) for t, u in zip(*true_runs(quiet))
            if (u - t) / FPS >= min_s - 1e-9]


def dtw_features(f: np.ndarray) -> np.ndarray:
    """(T, 25) float64 per 10 ms frame from f = features.compute of 16 kHz audio (column 0 the
    log energy, 1..12 MFCC): MFCC 1..12 (CMVN over the speech frames), their deltas (+-2 frames),
    and ENERGY_WEIGHT x the log energy placed between the pause threshold (0) and the speech
    level (1) of the utterance (`levels`), clipped to [-1, 1]."""
    f = np.asarray(f, np.float64)
    c0, cep = f[:, 0], f[:, 1:13]
    lv = levels(c0)
    speech = _smooth(c0) > lv.threshold
    ref = cep[speech] if speech.sum() >= 5 else cep
    cep = (cep - ref.mean(axis=0)) / (ref.std(axis=0) + 1e-6)
    pad = np.pad(cep, ((2, 2), (0, 0)), mode="edge")
    delta = (2 * (pad[4:] - pad[:-4]) + (pad[3:-1] - pad[1:-3])) / 10.0
    energy = np.clip((c0 - lv.threshold) / max(lv.loud - lv.threshold, 1e-6), -1.0, 1.0)
    return np.concatenate([cep, DELTA_WEIGHT * delta, ENERGY_WEIGHT * energy[:, None]], axis=1)


# ---------------------------------------------------------------------------------------------
# dynamic time warping
def band_limits(n: int, m: int, band: Optional[int] = None) -> Tuple[np.ndarray, np.ndarray]:
    """Per row i of an (n, m) grid, the allowed columns [lo_i, hi_i): a Sakoe-Chiba band of
    half-width `band` (default max(BAND_MIN, BAND_FRACTION * max(n, m))) around the line from
    (0, 0) to (n - 1, m - 1); rows overlap so a monotone connected path always exists."""
    w = int(band if band is not None else max(BAND_MIN, BAND_FRACTION * max(n, m)))
    centre = np.arange(n) * ((m - 1) / max(n - 1, 1))
    step = (m - 1) / max(n - 1, 1)
    w = max(w, int(np.ceil(step)) + 1)
    lo = np.clip(np.floor(centre - w), 0, m - 1).astype(int)
    hi = np.clip(np.ceil(centre + w) + 1, 1, m).astype(int)
    return lo, hi


def dtw_path(a: np.ndarray, b: np.ndarray, band: Optional[int] = None) -> Tuple[np.ndarray, float]:
    """Warp feature rows a (n, d) onto b (m, d) (Euclidean local distance, symmetric steps:
    diagonal 2x, vertical and horizontal 1x, both ends fixed). Returns (path (K, 2) int of
    (row of a, row of b) from (0, 0) to (n - 1, m - 1), accumulated cost / (n + m))."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    n, m = len(a), len(b)
    if n == 0 or m == 0:
        raise DtwError("dtw_path: an empty feature sequence (no audio?)")
    dist = np.sqrt(np.maximum((a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T, 0.0))
    lo, hi = band_limits(n, m, band)
    D = np.full((n, m), np.inf)
    c = dist[0, lo[0]:hi[0]]
    D[0, lo[0]:hi[0]] = np.cumsum(c) if lo[0] == 0 else np.inf
    for i in range(1, n):
        l, h = lo[i], hi[i]
        c = dist[i, l:h]
        prev = D[i - 1]
        up = prev[l:h] + c
        diag = (np.concatenate([[np.inf], prev[:h - 1]]) if l == 0 else prev[l - 1:h - 1]) + 2.0 * c
        enter = np.minimum(up, diag)
        # horizontal steps inside the row: D[j] = min(enter[j], D[j-1] + c[j])
        #   = S[j] + min_{k <= j} (enter[k] - S[k]),  S = cumsum(c)
        s = np.cumsum(c)
        D[i, l:h] = np.minimum.accumulate(enter - s) + s
    total = D[n - 1, m - 1]
    if not np.isfinite(total):
        raise DtwError(f"dtw_path: no path inside the band ({n} x {m} frames): widen the band")
    # backtrack
    i, j = n - 1, m - 1
    path = [(i, j)]
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            dd = D[i - 1, j - 1] + dist[i, j]        # diagonal (2c) vs 1c steps: compare D + step
            du = D[i - 1, j]
            dl = D[i, j - 1]
            k = int(np.argmin((dd, du, dl)))
            if k == 0:
                i, j = i - 1, j - 1
            elif k == 1:
                i -= 1
            else:
                j -= 1
        path.append((i, j))
    return np.array(path[::-1], int), float(total / (n + m))


def warp_function(path: np.ndarray, n: int, m: int):
    """The monotone map (reference frame coordinate u -> recorded frame coordinate) a path
    defines: the boundary between reference frames j and j + 1 goes between the last recorded
    frame matched to j and the first matched to j + 1; linear in between; u = -0.5 -> -0.5,
    u = m - 0.5 -> n - 0.5. Frame coordinates: frame t has its centre at t."""
    i, j = path[:, 0], path[:, 1]
    lo = np.full(m, np.inf)
    hi = np.full(m, -np.inf)
    np.minimum.at(lo, j, i)
    np.maximum.at(hi, j, i)
    knots_u = np.concatenate([[-0.5], np.arange(m - 1) + 0.5, [m - 0.5]])
    knots_v = np.concatenate([[-0.5], (hi[:-1] + lo[1:]) / 2.0, [n - 0.5]])
    knots_v = np.maximum.accumulate(knots_v)
    return lambda u: np.interp(u, knots_u, knots_v)


# ---------------------------------------------------------------------------------------------
# the route
def _frame_coord(t_s):
    return (np.asarray(t_s, np.float64) - 0.0125) * FPS


def _seconds(u):
    return np.asarray(u, np.float64) / FPS + 0.0125


def _enforce_min(bounds: np.ndarray, total_s: float) -> np.ndarray:
    """Boundaries b_0 = 0 <= ... <= b_K = total with every gap >= MIN_PHONE_S where possible."""
    b = np.array(bounds, np.float64)
    b[0], b[-1] = 0.0, total_s
    d = min(MIN_PHONE_S, total_s / max(len(b) - 1, 1))
    for k in range(1, len(b)):
        b[k] = max(b[k], b[k - 1] + d)
    b[-1] = total_s
    for k in range(len(b) - 2, -1, -1):
        b[k] = min(b[k], b[k + 1] - d)
    b[0] = 0.0
    return b


_CLOSURE_STOPS = frozenset({"P", "B", "T", "D", "K", "G", "CH", "JH"})


def _merge_sil(labels: List[str], bounds: np.ndarray) -> Tuple[List[str], np.ndarray]:
    keep_l, keep_b = [labels[0]], [bounds[0]]
    for k in range(1, len(labels)):
        if labels[k] == "sil" and keep_l[-1] == "sil":
            continue
        keep_l.append(labels[k])
        keep_b.append(bounds[k])
    return keep_l, np.array(keep_b + [bounds[-1]], np.float64)


def add_pauses(labels: List[str], bounds: np.ndarray, runs: Sequence[Tuple[float, float]],
               total_s: float) -> Tuple[List[str], np.ndarray]:
    """Pauses the speaker made where the text has none (espeak pauses only at punctuation).

    labels: K IPA labels ("sil" for pauses); bounds: K + 1 boundaries (s). For each quiet run
    [s, e) (pause_runs) boundaries inside it move to its nearer edge; the phone then spanning
    the run becomes "sil" there when it is a pause already, or is cut at the run, keeping the side
    that holds more of it, with a "sil" inserted; not when that phone is a stop or affricate (a
    long closure, e.g. an Italian geminate, is silent but belongs to its consonant)."""
    labels, b = list(labels), np.array(bounds, np.float64)
    for s, e in runs:
        mid = 0.5 * (s + e)
        inside = (b > s) & (b < e)
        b = np.where(inside & (b < mid), s, np.where(inside, e, b))
        k = int(np.searchsorted(b, s, side="right")) - 1          # phone k spans [b_k <= s, b_k+1 >= e]
        k = min(max(k, 0), len(labels) - 1)
        if not (b[k] <= s and b[k + 1] >= e):
            continue
        if labels[k] == "sil":
            continue
        arpa = ipa_to_arpabet(labels[k])
        if arpa and arpa[0] in _CLOSURE_STOPS:
            continue
        last = k == len(labels) - 1
        if s - b[k] >= b[k + 1] - e:        # keep the part before the pause; the next phone starts at e
            tail = [b[k + 1]] if last else [e]
            b = np.concatenate([b[:k + 1], [s], tail, b[k + 2:]])
            labels = labels[:k + 1] + ["sil"] + labels[k + 1:]
        else:                               # keep the part after it; the phone before ends at s
            head = [b[0]] if k == 0 else [s]
            b = np.concatenate([b[:k], head, [e], b[k + 1:]])
            labels = labels[:k] + ["sil"] + labels[k:]
    labels, b = _merge_sil(labels, b)
    return labels, _enforce_min(b, total_s)


def absorb_sounding_pauses(labels: List[str], bounds: np.ndarray,
                           c0: np.ndarray) -> Tuple[List[str], np.ndarray]:
    """An internal "sil" (a comma espeak paused at) where more than half of the recording's frames
    are above its pause threshold (the speaker went on) is split between its neighbours.
    c0: the recording's frame energy (stop_closures.frame_energy)."""
    loud = _smooth(c0) > levels(c0).threshold
    labels, b = list(labels), np.array(bounds, np.float64)
    k = 1
    while k < len(labels) - 1:
        if labels[k] == "sil" and labels[k - 1] != "sil" and labels[k + 1] != "sil":
            a, z = int(round(b[k] * FPS)), int(round(b[k + 1] * FPS))
            if z > a and loud[a:z].mean() > 0.5:
                m = 0.5 * (b[k] + b[k + 1])
                b = np.concatenate([b[:k], [m], b[k + 2:]])
                labels.pop(k)
                continue
        k += 1
    return labels, b


def _warp_bounds(x: np.ndarray, fa: np.ndarray, span: Tuple[int, int], ref: np.ndarray,
                 phones: Sequence[Phone], band: Optional[int],
                 ref_feats: Optional[np.ndarray] = None) -> Tuple[np.ndarray, float, np.ndarray]:
    """(K + 1 boundaries in s on the recording, cost, path) for one reference rendering
    (ref_feats: its features.compute, when the caller has them)."""
    fb = dtw_features(features.compute(ref) if ref_feats is None else ref_feats)
    sp = [p for p in phones if ipa_to_arpabet(p.label)]
    ea, eb = int(np.floor(_frame_coord(sp[0].start))), int(np.ceil(_frame_coord(sp[-1].end))) + 1
    ra, rb = max(span[0] - DTW_MARGIN, 0), min(span[1] + DTW_MARGIN, len(fa))
    ea, eb = max(ea - DTW_MARGIN, 0), min(eb + DTW_MARGIN, len(fb))
    path, cost = dtw_path(fa[ra:rb], fb[ea:eb], band)
    warp = warp_function(path, rb - ra, eb - ea)
    total = len(x) / SAMPLE_RATE
    bounds = [0.0] + [float(_seconds(warp(_frame_coord(p.end) - ea) + ra)) for p in phones[:-1]] + [total]
    return np.clip(bounds, 0.0, total), cost, path + np.array([ra, ea])


def _same_labels(a: Sequence[Phone], b: Sequence[Phone]) -> bool:
    """The two renderings speak the same phones (zero-length ones not counted)."""
    return [p.label for p in a if p.end > p.start] == [p.label for p in b if p.end > p.start]


def align_to_reference(x: np.ndarray, ref: np.ndarray, ref_phones: Sequence[Phone],
                       rate_wpm: int = DEFAULT_WPM, band: Optional[int] = None,
                       more_refs: Sequence[Tuple[np.ndarray, Sequence[Phone]]] = (),
                       x_feats: Optional[np.ndarray] = None,
                       ref_feats: Optional[np.ndarray] = None) -> DtwAlignment:
    """Carry the phones of a reference rendering `ref` (16 kHz, phones in seconds on it, IPA)
    onto the recording `x` (16 kHz) through the DTW path between their features.
    x_feats / ref_feats: features.compute of x / ref when the caller has them (else computed).
    more_refs: further renderings of the same phones (other voices or variants); each is
    warped on its own and every boundary is the median over all references (cost: the mean;
    path: the first reference's). A rendering whose phone labels differ is refused."""
    x = np.asarray(x, np.float32)
    if len(x) < features.WIN:
        raise DtwError(f"recording of {len(x) / SAMPLE_RATE:.3f} s is too short to align")
    phones = [p for p in ref_phones if p.end > p.start]
    if not phones or all(p.label == "sil" or p.label in SILENCE_PHONES for p in phones):
        raise DtwError("the reference has no phones (empty text?)")
    # once: the warp's features and every level decision below read it
    f = features.compute(x) if x_feats is None else x_feats
    c0 = energy_of(f)
    span = speech_span(c0)
    if span[1] - span[0] < 3:
        raise DtwError("no speech found in the recording (all frames under its pause threshold)")
    fa = dtw_features(f)
    runs = [_warp_bounds(x, fa, span, ref, phones, band, ref_feats)]
    for y, ph in more_refs:
        ph = [p for p in ph if p.end > p.start]
        if not _same_labels(ph, phones):
            raise DtwError("more_refs: a rendering with other phones than the first")
        runs.append(_warp_bounds(x, fa, span, y, ph, band))
    total = len(x) / SAMPLE_RATE
    bounds = _enforce_min(np.median(np.array([r[0] for r in runs]), axis=0), total)
    cost = float(np.mean([r[1] for r in runs]))
    labels = ["sil" if not ipa_to_arpabet(p.label) else p.label for p in phones]
    labels, bounds = add_pauses(labels, bounds, pause_runs(c0, total), total)
    labels, bounds = absorb_sounding_pauses(labels, bounds, c0)
    bounds = stop_closures.snap(labels, bounds, c0)
    ipa = [Phone(lab, float(bounds[k]), float(bounds[k + 1]), "ipa") for k, lab in enumerate(labels)]
    return DtwAlignment(to_arpabet(ipa), ipa, cost, int(rate_wpm), runs[0][2])


def _language_code(language: str) -> str:
    """"en-US", "it_IT", "it" -> "en", "it", "it": the keys of VOICES and FESTIVAL_VOICES."""
    return language.split("-")[0].split("_")[0].lower()


def voice_for(language: str) -> str:
    lang = _language_code(language)
    if lang not in VOICES:
        raise DtwError(f"no espeak-ng voice for language {language!r}: add it to dtw_align.VOICES "
                       f"(see `espeak-ng --voices`)")
    return VOICES[lang]


def _as_reference(y: np.ndarray, sr: int,
                  phones: Sequence[Phone]) -> Tuple[np.ndarray, List[Phone]]:
    """A TTS rendering made a reference: 16 kHz float32 with REF_PAD_S of pause each side and a
    NOISE_DBFS floor (its pauses are digital zero), IPA phones in seconds, starting and ending
    with "sil" (any phone set's pauses become "sil")."""
    y = resample(y, sr, SAMPLE_RATE)
    pad = int(REF_PAD_S * SAMPLE_RATE)
    y = np.concatenate([np.zeros(pad, np.float32), y, np.zeros(pad, np.float32)])
    noise = np.random.default_rng(len(y)).standard_normal(len(y)).astype(np.float32)
    y = y + noise * np.float32(10 ** (NOISE_DBFS / 20.0))
    try:
        shifted = [Phone("sil" if p.label in SILENCE_PHONES else to_ipa(p.label, p.phone_set),
                         p.start + REF_PAD_S, p.end + REF_PAD_S, "ipa", p.word) for p in phones]
    except PhoneSetError as ex:
        raise DtwError(f"{ex}: add it to the phone set's table in schema.py") from None
    total = len(y) / SAMPLE_RATE
    return y, ([Phone("sil", 0.0, REF_PAD_S, "ipa")] + shifted
               + [Phone("sil", shifted[-1].end, total, "ipa")] if shifted else [])


def render(text: str, language: str, rate_wpm: int = DEFAULT_WPM,
           variant: str = "") -> Tuple[np.ndarray, List[Phone]]:
    """espeak-ng rendering of `text` in `language` (a reference, as _as_reference)."""
    from ..tts import espeak
    try:
        y, sr, phones = espeak.synthesize(text, voice_for(language) + variant, rate_wpm=int(rate_wpm),
                                          stops_at_closure=False)
    except espeak.EspeakError as ex:
        raise DtwError(str(ex)) from None
    return _as_reference(y, sr, phones)


def render_festival(text: str, voice: str, stretch: float = 1.0) -> Tuple[np.ndarray, List[Phone]]:
    """festival rendering of `text` by `voice` at Duration_Stretch `stretch` (>1 slower; a
    reference, as _as_reference)."""
    from ..tts import festival
    try:
        (y, sr, phones), = festival.synthesize_batch([text], voice, stretch)
    except festival.FestivalError as ex:
        raise DtwError(str(ex)) from None
    return _as_reference(y, sr, phones)


def _speech_seconds(phones: Sequence[Phone]) -> float:
    sp = [p for p in phones if ipa_to_arpabet(p.label)]
    return sp[-1].end - sp[0].start if sp else 0.0


def speech_frames(c0: np.ndarray) -> int:
    """Number of 10 ms frames above the utterance's pause threshold (speech, pauses excluded),
    given its frame energy c0 (stop_closures.frame_energy)."""
    return int((_smooth(c0) > levels(c0).threshold).sum())


class _Speech(NamedTuple):
    span: int       # frames from the first to the last speech frame of the recording
    frames: int     # its speech frames (pauses excluded)


def _length_ratio(fy: np.ndarray, speech: _Speech) -> float:
    """How much longer a rendering speaks than the recording, from the rendering's features fy
    (features.compute): the geometric mean of two estimates, each fragile alone: the ratio of the
    speech spans (long pauses count) and of the speech frames (pauses excluded; a loud burst
    raising the threshold counts). 0 when the rendering has no speech frames."""
    cy = energy_of(fy)
    ya, yb = speech_span(cy)
    return float(np.sqrt(max(yb - ya, 0) / speech.span * speech_frames(cy) / speech.frames))


class _References(NamedTuple):
    rate_wpm: int                                  # DtwAlignment.rate_wpm
    renderings: List[Tuple[np.ndarray, List[Phone]]]   # (16 kHz audio, IPA phones), same labels
    first_feats: Optional[np.ndarray]              # features.compute of the first, when known


def _espeak_references(text: str, language: str, speech: _Speech) -> _References:
    """espeak at the recording's rate, its voice then the VARIANTS that speak the same phones."""
    y, phones = render(text, language, DEFAULT_WPM)
    if _speech_seconds(phones) <= 0:
        raise DtwError(f"espeak-ng spoke no phones for {text!r}")
    fy = features.compute(y)
    rate = int(np.clip(round(DEFAULT_WPM * _length_ratio(fy, speech)), *RATE_RANGE))
    if abs(rate - DEFAULT_WPM) > 5:
        y, phones = render(text, language, rate)
        fy = None                     # a new rendering: align_to_reference computes its own
    refs = [(y, phones)] + [render(text, language, rate, v) for v in VARIANTS]
    return _References(rate, [r for r in refs if _same_labels(r[1], phones)], fy)


def _festival_references(text: str, language: str, speech: _Speech) -> _References:
    """Each of the language's FESTIVAL_VOICES stretched to the recording's length; the voices
    whose phones differ from the first's (another lexicon) are left out."""
    lang = _language_code(language)
    if lang not in FESTIVAL_VOICES:
        raise DtwError(f"no festival reference voice for language {language!r}: add one to "
                       f"dtw_align.FESTIVAL_VOICES, or use reference 'espeak'")
    refs, stretches = [], []
    for voice in FESTIVAL_VOICES[lang]:
        y, phones = render_festival(text, voice)
        if _speech_seconds(phones) <= 0:
            raise DtwError(f"festival {voice} spoke no phones for {text!r}")
        ratio = _length_ratio(features.compute(y), speech)
        if ratio <= 0:
            raise DtwError(f"festival {voice}: no speech found in its rendering of {text!r}")
        stretch = float(np.clip(1.0 / ratio, *STRETCH_RANGE))
        if abs(stretch - 1.0) > 0.03:
            y, phones = render_festival(text, voice, stretch)
        refs.append((y, phones))
        stretches.append(stretch)
    return _References(int(round(DEFAULT_WPM / stretches[0])),
                       [r for r in refs if _same_labels(r[1], refs[0][1])], None)


def align(x: np.ndarray, text: str, language: str, band: Optional[int] = None,
          reference: str = "espeak") -> DtwAlignment:
    """Phones of `text` on the 16 kHz recording `x` (route "espeak_dtw" with the default
    reference): render with the reference (REFERENCES), match the speaking rate
    (_length_ratio), warp each rendering and take the median boundary. Raises DtwError when the
    text, voice or audio cannot be aligned."""
    if reference not in REFERENCES:
        raise DtwError(f"unknown DTW reference {reference!r}; known: {', '.join(REFERENCES)}")
    find = REFERENCES[reference]
    x = np.asarray(x, np.float32)
    fx = features.compute(x)          # once: the rate estimate and the warp read it
    cx = energy_of(fx)
    ra, rb = speech_span(cx)
    speech = _Speech(rb - ra, speech_frames(cx))
    if speech.span < 3 or speech.frames < 3:
        raise DtwError("no speech found in the recording")
    refs = find(text, language, speech)
    (y, phones), more = refs.renderings[0], refs.renderings[1:]
    return align_to_reference(x, y, phones, refs.rate_wpm, band, more, x_feats=fx,
                              ref_feats=refs.first_feats)


# reference name -> the function that renders it (see the comment at FESTIVAL_VOICES)
REFERENCES: Dict[str, Callable[[str, str, _Speech], _References]] = {
    "espeak": _espeak_references, "festival": _festival_references}


# ---------------------------------------------------------------------------------------------
# measuring a route against a known alignment
def boundary_errors(pred: Sequence[Phone], gold: Sequence[Phone]) -> np.ndarray:
    """|start difference| (s) of the phones the two ARPAbet sequences share, matched by an edit
    alignment of their labels (pauses excluded; substitutions do not count as matches)."""
    from ...mouth_measures import phone_key
    p = [q for q in pred if phone_key(q.label)]
    g = [q for q in gold if phone_key(q.label)]
    n, m = len(p), len(g)
    if not n or not m:
        return np.zeros(0)
    pk = [phone_key(q.label) for q in p]
    gk = [phone_key(q.label) for q in g]
    cost = np.zeros((n + 1, m + 1))
    cost[:, 0] = np.arange(n + 1)
    cost[0, :] = np.arange(m + 1)
    for i in range(1, n + 1):
        sub = cost[i - 1, :-1] + np.array([0.0 if pk[i - 1] == k else 1.0 for k in gk])
        row = np.minimum(sub, cost[i - 1, 1:] + 1.0)
        # left steps: row[j] = min(row[j], row[j-1] + 1)  ->  prefix minimum of row - j, plus j
        full = np.concatenate([[cost[i, 0]], row])
        ar = np.arange(m + 1)
        cost[i] = np.minimum.accumulate(full - ar) + ar
    out, i, j = [], n, m
    while i > 0 and j > 0:
        if pk[i - 1] == gk[j - 1] and cost[i, j] == cost[i - 1, j - 1]:
            out.append(abs(p[i - 1].start - g[j - 1].start))
            i, j = i - 1, j - 1
        elif cost[i, j] == cost[i - 1, j - 1] + 1:
            i, j = i - 1, j - 1
        elif cost[i, j] == cost[i - 1, j] + 1:
            i -= 1
        else:
            j -= 1
    return np.array(out[::-1])
