"""A stop's silent closure belongs to the stop: phone boundaries moved onto the closure in the audio.

The one job of this module: where a stop (p b t d k g, their palatal/retroflex kin, the affricates)
follows a sounding phone, find the quiet stretch of its closure in the audio and start the stop
there. Two label sources need it (issue 13):

* espeak-ng's phoneme events start a stop at its release. The closure's silence before it is
  reported as the end of the phone before: measured against pocketsphinx's alignment of the same
  renderings (en-us, 6 sentences), espeak's stops start a median 45 ms late, festival's and flite's
  -9 to +8 ms. The kit's truth (forced alignment) counts the closure as the stop, and a lip closure
  the lips make during the silence, so every espeak-voiced bilabial taught the network to close
  its lips 45 ms after the audio does. `tts/espeak.py` applies `snap_phones` to its renderings
  (the TTS corpus; not the espeak_dtw route's references, which keep the library's times).
* the espeak_dtw route (corpus/dtw_align.py) warps boundaries with cepstral DTW, which is least sure
  in a closure (a silent frame looks like any other), and often gives the closure to the phone
  before (an Italian "proprio": the P's closure labelled L, the P 10 ms after it). It applies
  `snap` to the warped boundaries on the real recording.

Times are seconds; energies are features.compute's frame log energy (c0, nats of power) on 16 kHz
audio, 10 ms frames, frame t's window [0.01 t, 0.01 t + 0.025) s.
"""
from __future__ import annotations

from typing import List, Sequence

import numpy as np

from .. import features
from ..audio import SAMPLE_RATE, resample
from ..phones import Phone
from ..schema import SILENCE_PHONES, PhoneSetError, ipa_segments

FPS = SAMPLE_RATE / features.HOP          # feature frames per second (100)
CENTRE_S = features.WIN / 2 / SAMPLE_RATE  # frame t is centred at t / FPS + CENTRE_S (12.5 ms)
SEARCH_S = 0.04       # a stop's closure is looked for this far beyond its span, either side ...
DIP_DB = 6.0          # ... as an energy dip at least this deep under both its sides ...
SIDE_S = 0.12         # ... (each side: the loudest frame within this of the dip's minimum) ...
BURST_S = 0.02        # ... and the stop ends this long after the closure's last frame (the release)
MIN_PHONE_S = 0.01    # no phone is squeezed under this (one 10 ms frame) per ARPAbet segment
# IPA stops and affricates with a silent (or murmured) closure: the ones corpus/dtw_align maps to
# P B T D K G CH JH. Not the flap ɾ (no closure), the glottal stop, nor ts/dz (group S).
STOP_IPA = frozenset("p b t d k g c ɟ q ɢ ʈ ɖ tʃ dʒ tɕ dʑ tʂ dʐ".split())


def is_stop(label: str) -> bool:
    """True for an IPA phone label (palatalised, aspirated, long ... alike) of a closure stop."""
    if label in SILENCE_PHONES or label.strip() in SILENCE_PHONES:
        return False
    try:
        segs = ipa_segments(label)
    except PhoneSetError:
        return False
    return len(segs) == 1 and segs[0] in STOP_IPA


def _segments(label: str) -> int:
    """ARPAbet phones a label becomes (corpus/dtw_align splits diphthongs and clusters): the share
    of MIN_PHONE_S a neighbour must keep."""
    try:
        return max(1, len(ipa_segments(label)))
    except PhoneSetError:
        return 1


def frame_energy(x: np.ndarray) -> np.ndarray:
    """(T,) float64 frame log energy c0 of 16 kHz audio x (features.compute's column 0, 10 ms
    frames): what `snap`, and corpus/dtw_align's level decisions, read. Computed once per signal."""
    return energy_of(features.compute(np.asarray(x, np.float32)))


def energy_of(feats: np.ndarray) -> np.ndarray:
    """frame_energy from features.compute's (T, 65) output, for a caller that has them already."""
    return np.asarray(feats)[:, 0].astype(np.float64)


def snap(labels: Sequence[str], bounds: np.ndarray, c0: np.ndarray) -> np.ndarray:
    """Stops moved onto their closures. labels: K IPA labels ("sil" for a pause); bounds: K + 1
    boundaries in seconds; c0: the 16 kHz recording's frame energy (`frame_energy`). Returns the
    new K + 1 boundaries (the labels do not change).

    Each internal stop is moved, except the second of a cluster (it shares the first's closure)
    and one beside a pause (its closure cannot be told from the pause):
    1. the frame energy over its span, widened by SEARCH_S each side, has a minimum;
    2. that minimum must lie at least DIP_DB under the quieter of the loudest frames within SIDE_S
       either side of it (a real dip, not a slope; a closure lasts 40-150 ms);
    3. the closure is the frames around it under the dip's midpoint (halfway in log energy to that
       quieter side). A 25 ms frame that overlaps the vowel beside a closure is nearly as loud as
       the vowel, so these are the frames inside the closure;
    4. the stop starts where the first one's window starts and ends BURST_S after the last one's
       window ends. The neighbours give way, each keeping MIN_PHONE_S per ARPAbet segment; a stop
       whose neighbours leave no room keeps its span."""
    b = np.array(bounds, np.float64)
    c0 = np.asarray(c0, np.float64)
    dip = DIP_DB * np.log(10.0) / 10.0                       # dB -> nats of power
    reach = int(round(SIDE_S * FPS))
    for k in range(1, len(labels) - 1):
        if not is_stop(labels[k]) or is_stop(labels[k - 1]) or "sil" in (labels[k - 1], labels[k + 1]):
            continue
        lo = max(int(np.floor((b[k] - SEARCH_S - CENTRE_S) * FPS)), 0)      # frame centres
        hi = min(int(np.ceil((b[k + 1] + SEARCH_S - CENTRE_S) * FPS)) + 1, len(c0))
        if hi - lo < 3:
            continue
        m = lo + int(np.argmin(c0[lo:hi]))
        side = min(c0[max(m - reach, 0):m + 1].max(), c0[m:m + reach + 1].max())
        if side - c0[m] < dip:
            continue
        quiet = c0 <= 0.5 * (c0[m] + side)
        a, e = m, m + 1
        while a > max(m - reach, 0) and quiet[a - 1]:
            a -= 1
        while e < min(m + reach + 1, len(c0)) and quiet[e]:
            e += 1
        start = max(a / FPS, b[k - 1] + MIN_PHONE_S * _segments(labels[k - 1]))
        end = min((e - 1) / FPS + features.WIN / SAMPLE_RATE + BURST_S,
                  b[k + 2] - MIN_PHONE_S * _segments(labels[k + 1]))
        if end - start >= MIN_PHONE_S:
            b[k], b[k + 1] = start, end
    return b


def snap_phones(phones: Sequence[Phone], x: np.ndarray, sr: int) -> List[Phone]:
    """`snap` on a contiguous Phone list (IPA, seconds; pauses labelled "sil") of audio x at sr Hz;
    each phone keeps its label, phone set and word."""
    phones = list(phones)
    if len(phones) < 3:
        return phones
    x16 = resample(np.asarray(x, np.float32), sr, SAMPLE_RATE) if sr != SAMPLE_RATE else x
    bounds = np.array([p.start for p in phones] + [phones[-1].end], np.float64)
    nb = snap([p.label for p in phones], bounds, frame_energy(x16))
    return [Phone(p.label, float(nb[k]), float(nb[k + 1]), p.phone_set, p.word)
            for k, p in enumerate(phones)]
