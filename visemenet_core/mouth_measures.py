"""The real-speech kit's three lip-sync measures (issue 13), against a forced alignment.

Truth is a phone alignment (ARPAbet phones from pocketsphinx, seconds); a prediction is either
dense JALI curves (T, >= 20) at 100 fps or a Hanna-Barbera mouth per 10 ms frame (a Rhubarb
export). Frame t covers [t/100, (t+1)/100) s; the truth phone of frame t is the phone holding
its centre.

- shape agreement: a frame's dominant viseme (argmax of the 20 visemes; 'rest' X when all are
  below REST_SHOW) may show as one of a few mouths A-H/X (VISEME_MOUTHS); the frame agrees when
  any predicted frame within +-SLACK_FRAMES shows a mouth the truth phone accepts
  (PHONE_MOUTHS, Rhubarb's own rules). Scored over speech frames (not silence).
- lip closure: each aligned M/B/P is hit when MBP >= CLOSED somewhere from CLOSURE_SLACK_S
  before the phone to CLOSURE_SLACK_S after it (a mouth prediction: shape A there).
- rest in pauses: in each silence >= PAUSE_MIN_S, its first and last PAUSE_EDGE_S excluded, the
  fraction of frames where every viseme is below REST_MAX (a mouth prediction: X).
Counts pool over utterances (MouthCounts.add), so a speaker's score is over all its frames.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from .keys.poses import true_runs
from .phones import Phone
from .schema import DENSE_FPS, N_VISEMES, SILENCE_PHONES, VISEMES

MOUTHS = "ABCDEFGHX"
REST_SHOW = 0.15          # all visemes below this: the frame shows the rest mouth X
REST_MAX = 0.2            # rest in pauses: every viseme below this
CLOSED = 0.5              # MBP at or above this closes the lips
SLACK_FRAMES = 4          # +-40 ms
CLOSURE_SLACK_S = 0.03
PAUSE_MIN_S = 0.3
PAUSE_EDGE_S = 0.1

# dominant viseme -> the mouths it may show as (the kit's table)
VISEME_MOUTHS: Dict[str, str] = {
    "Ah": "CD", "Aa": "D", "Eh": "C", "Ee": "B", "Ih": "BC", "Oh": "E", "Uh": "EF", "U": "F",
    "Eu": "EF", "Schwa": "BC", "R": "BE", "S": "B", "ShChZh": "BF", "Th": "B", "JY": "B",
    "LNTD": "BH", "GK": "BC", "MBP": "A", "FV": "G", "WA_PEDAL": "F",
}
assert tuple(VISEME_MOUTHS) == VISEMES
# ARPAbet phone -> the mouths it accepts (Rhubarb's rules; diphthongs: their parts)
PHONE_MOUTHS: Dict[str, str] = {
    "AA": "D", "AE": "CD", "AH": "CD", "AO": "E", "EH": "C", "IY": "B", "IH": "BC",
    "UW": "F", "UH": "F", "W": "F", "ER": "EB", "M": "A", "B": "A", "P": "A", "F": "G", "V": "G",
    "L": "HBC", "R": "BCE", "HH": MOUTHS,
    **{p: "BF" for p in ("S", "Z", "SH", "ZH", "CH", "JH", "TH", "DH")},
    **{p: "BC" for p in ("T", "D", "N", "K", "G", "NG", "Y")},
    "AW": "D" + "F", "AY": "D" + "BC", "EY": "C" + "BC", "OW": "E" + "F", "OY": "E" + "BC",
}
CLOSURE_PHONES = frozenset({"M", "B", "P"})
_BIT = {m: 1 << i for i, m in enumerate(MOUTHS)}
_PHONE_BITS = {p: sum(_BIT[m] for m in set(ms)) for p, ms in PHONE_MOUTHS.items()}
_VISEME_BITS = np.array([sum(_BIT[m] for m in VISEME_MOUTHS[v]) for v in VISEMES], np.int64)
REST_BIT = _BIT["X"]
CLOSED_BIT = _BIT["A"]


def mask(mouths: str) -> int:
    """Bit mask of a string of mouth letters."""
    return sum(_BIT[m] for m in set(mouths))


def phone_key(label: str) -> str:
    """ARPAbet key of a phone label ('AH0' -> 'AH'); '' for silence."""
    if label in SILENCE_PHONES or label.strip() in SILENCE_PHONES:
        return ""
    return "".join(ch for ch in label.upper() if ch.isalpha())


@dataclass
class MouthCounts:
    """Pooled counts of the three measures (add utterances with `add`)."""
    shape_ok: int = 0        # speech frames whose mouth agrees (within the slack)
    shape_n: int = 0         # speech frames scored
    closure_hit: int = 0     # aligned M/B/P where the lips close
    closure_n: int = 0       # aligned M/B/P
    rest_ok: int = 0         # pause frames at rest
    rest_n: int = 0          # pause frames scored
    false_closure: int = 0   # closure runs (>= CLOSED) that overlap no M/B/P (+- slack)
    closure_runs: int = 0    # closure runs in the prediction

    def add(self, o: "MouthCounts") -> "MouthCounts":
        for k in self.__dataclass_fields__:
            setattr(self, k, getattr(self, k) + getattr(o, k))
        return self

    def scores(self) -> Dict[str, Optional[float]]:
        """The measures as shares (4 decimals; None when nothing was scored): shape, closure
        (of the aligned M/B/P), rest (of the pause frames), false_closure (of the closure runs);
        and the counts behind them (ints): frames (scored speech frames), bilabials,
        closed_bilabials, pause_frames."""
        r = lambda a, b: (round(a / b, 4) if b else None)
        return {"shape": r(self.shape_ok, self.shape_n), "closure": r(self.closure_hit, self.closure_n),
                "rest": r(self.rest_ok, self.rest_n),
                "false_closure": r(self.false_closure, self.closure_runs),
                "frames": self.shape_n, "bilabials": self.closure_n,
                "closed_bilabials": self.closure_hit, "pause_frames": self.rest_n}


def dominant(dense: np.ndarray) -> np.ndarray:
    """(T, >= 20) curves -> (T,) int64: each frame's dominant viseme (index into VISEMES), -1
    where every viseme is below REST_SHOW (the frame shows the rest mouth X)."""
    v = np.asarray(dense, np.float64)[:, :N_VISEMES]
    if not len(v):
        return np.zeros(0, np.int64)
    return np.where(v.max(axis=1) < REST_SHOW, -1, np.argmax(v, axis=1)).astype(np.int64)


def dominant_names(dense: np.ndarray) -> List[str]:
    """dominant() as names: a viseme of VISEMES per frame, "X" for rest."""
    return ["X" if k < 0 else VISEMES[k] for k in dominant(dense)]


def mouth_track(dense: np.ndarray) -> np.ndarray:
    """(T, >= 20) curves -> (T,) bit masks of the mouths each frame's dominant viseme shows."""
    d = dominant(dense)
    return np.where(d < 0, REST_BIT, _VISEME_BITS[d]).astype(np.int64)


def mouths_from_cues(cues: Sequence[Tuple[float, float, str]], n_frames: int,
                     fps: float = DENSE_FPS) -> np.ndarray:
    """[(start_s, end_s, mouth letter)] (a Rhubarb export) -> (n_frames,) bit masks."""
    out = np.full(n_frames, REST_BIT, np.int64)
    centres = (np.arange(n_frames) + 0.5) / fps
    for s, e, m in cues:
        out[(centres >= s) & (centres < e)] = _BIT[m]
    return out


def truth_track(phones: Sequence[Phone], n_frames: int, fps: float = DENSE_FPS) -> List[str]:
    """ARPAbet key of the phone at each frame's centre ('' for silence or no phone)."""
    out = [""] * n_frames
    for p in phones:
        a = max(int(np.ceil(p.start * fps - 0.5 - 1e-9)), 0)
        b = min(int(np.ceil(p.end * fps - 0.5 - 1e-9)), n_frames)
        key = phone_key(p.label)
        for t in range(a, b):
            out[t] = key
    return out


def pause_spans(truth: Sequence[str], fps: float) -> List[Tuple[int, int]]:
    """(first, end) frames of the silent runs of a truth track (truth_track) of at least
    PAUSE_MIN_S: the pauses the rest measure scores."""
    out, t, n = [], 0, len(truth)
    while t < n:
        if truth[t]:
            t += 1
            continue
        u = t
        while u < n and not truth[u]:
            u += 1
        if (u - t) / fps >= PAUSE_MIN_S - 1e-9:
            out.append((t, u))
        t = u
    return out


def shape_frames(truth: Sequence[str], mouths: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """(scored, agrees), both (T,) bool: the speech frames of a truth track (truth_track), and
    those where a frame within +-SLACK_FRAMES shows a mouth (bit masks) the phone accepts."""
    T, k = len(mouths), SLACK_FRAMES
    padded = np.concatenate([np.zeros(k, np.int64), np.asarray(mouths, np.int64), np.zeros(k, np.int64)])
    near = np.zeros(T, np.int64)
    for d in range(2 * k + 1):
        near |= padded[d:d + T]
    scored = np.zeros(T, bool)
    ok = np.zeros(T, bool)
    for t, key in enumerate(truth):
        if not key:
            continue
        if key not in PHONE_MOUTHS:
            raise ValueError(f"phone {key!r} has no mouth rule in mouth_measures.PHONE_MOUTHS")
        scored[t] = True
        ok[t] = bool(near[t] & _PHONE_BITS[key])
    return scored, ok


def _bilabial_spans(phones: Sequence[Phone], n_frames: int, fps: float) -> List[Tuple[int, int]]:
    """[a, b) frame spans in which each aligned M/B/P's closure counts (CLOSURE_SLACK_S either side)."""
    slack = CLOSURE_SLACK_S * fps
    return [(max(int(np.floor(p.start * fps - slack)), 0), min(int(np.ceil(p.end * fps + slack)), n_frames))
            for p in phones if phone_key(p.label) in CLOSURE_PHONES]


def _count_closures(c: "MouthCounts", closed: np.ndarray, spans: List[Tuple[int, int]]) -> None:
    """Adds lip closure (a span is hit when the lips close in it) and false closures (closed runs
    that meet no span) of closed (T,) bool against bilabial spans [a, b) to c."""
    for a, b in spans:
        c.closure_n += 1
        c.closure_hit += bool(b > a and closed[a:b].any())
    runs = list(zip(*true_runs(closed)))
    c.closure_runs += len(runs)
    c.false_closure += len(_false_runs(runs, spans))


def measure_closures_at_frames(bilabial: np.ndarray, dense: np.ndarray, fps: float = DENSE_FPS) -> MouthCounts:
    """Lip closure and false closures (the other counts stay 0) of dense curves (T, >= 20) against
    a per-frame truth instead of a phone alignment: bilabial (T,) bool, True at the frames of an
    M/B/P (e.g. a built corpus's phoneme-group track == MBP, whose phones are not stored). Each
    run of bilabial frames is one M/B/P, widened by CLOSURE_SLACK_S either side, as
    measure_curves widens an aligned phone (two bilabials with no frame between count as one)."""
    closed = _closed(dense)
    T = len(closed)
    slack = int(round(CLOSURE_SLACK_S * fps))
    spans = [(max(a - slack, 0), min(b + slack, T)) for a, b in zip(*true_runs(np.asarray(bilabial, bool)))]
    c = MouthCounts()
    _count_closures(c, closed, spans)
    return c


def _false_runs(runs, spans) -> List[Tuple[int, int]]:
    """The closure runs [t, u) that meet no bilabial span."""
    return [(t, u) for t, u in runs if not any(a < u and t < b for a, b in spans)]


def _closed(dense: np.ndarray) -> np.ndarray:
    """(T,) bool: the lips are closed in dense curves (T, >= N_VISEMES): MBP >= CLOSED."""
    return np.asarray(dense)[:, VISEMES.index("MBP")] >= CLOSED


def false_closure_phones(phones: Sequence[Phone], dense: np.ndarray, fps: float = DENSE_FPS) -> List[str]:
    """The truth phone (phone_key; "" in a pause) at the middle frame of each false closure run of
    dense curves (T, >= N_VISEMES) at fps, as measure_curves counts them: where the lips close
    on no M/B/P."""
    closed = _closed(dense)
    truth = truth_track(phones, len(closed), fps)
    runs = _false_runs(list(zip(*true_runs(closed))), _bilabial_spans(phones, len(closed), fps))
    return [truth[(t + u - 1) // 2] for t, u in runs]


def measure(phones: Sequence[Phone], mouths: np.ndarray, closed: np.ndarray, rest: np.ndarray,
            fps: float = DENSE_FPS) -> MouthCounts:
    """The three measures of one utterance.

    phones: the truth alignment (ARPAbet). mouths: (T,) bit masks (mouth_track / mouths_from_cues).
    closed: (T,) bool, lips closed (MBP >= CLOSED, or mouth A). rest: (T,) bool, the frame is at
    rest (every viseme < REST_MAX, or mouth X). Frames are 1/fps s."""
    T = len(mouths)
    truth = truth_track(phones, T, fps)
    c = MouthCounts()
    scored, ok = shape_frames(truth, mouths)
    c.shape_n, c.shape_ok = int(scored.sum()), int(ok.sum())
    # lip closure per aligned bilabial; false closures: closure runs that meet no bilabial span
    _count_closures(c, closed, _bilabial_spans(phones, T, fps))
    # rest in pauses
    edge = int(round(PAUSE_EDGE_S * fps))
    for a, b in pause_spans(truth, fps):
        a2, b2 = a + edge, b - edge
        if b2 > a2:
            c.rest_n += b2 - a2
            c.rest_ok += int(rest[a2:b2].sum())
    return c


def measure_curves(phones: Sequence[Phone], dense: np.ndarray, fps: float = DENSE_FPS) -> MouthCounts:
    """The three measures of dense curves (T, >= 20) against a phone alignment."""
    v = np.asarray(dense, np.float64)[:, :N_VISEMES]
    return measure(phones, mouth_track(v), _closed(v), v.max(axis=1, initial=0.0) < REST_MAX, fps)


def measure_mouths(phones: Sequence[Phone], mouths: np.ndarray, fps: float = DENSE_FPS) -> MouthCounts:
    """The three measures of a mouth track (one Hanna-Barbera shape per frame, e.g. an export)."""
    return measure(phones, mouths, mouths == CLOSED_BIT, mouths == REST_BIT, fps)
