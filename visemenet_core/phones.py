"""Phone alignments: phones with start/end times (seconds), in any phone set the schema maps."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, List, Optional, Sequence

import numpy as np

from .schema import DENSE_FPS, SILENCE_GROUP, phone_to_groups


@dataclass(frozen=True)
class Phone:
    label: str                 # phone symbol in `phone_set`
    start: float               # seconds
    end: float                 # seconds
    phone_set: str = "ipa"     # one of schema.PHONE_SETS
    word: Optional[str] = None

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def groups(self):
        return phone_to_groups(self.label, self.phone_set)


@dataclass(frozen=True)
class Segment:
    """One phoneme-group interval after diphthongs are split (seconds)."""
    group: int
    start: float
    end: float
    phone: str = ""

    @property
    def duration(self) -> float:
        return self.end - self.start


def from_end_times(ends: Iterable[tuple], engine: str, total_s: Optional[float] = None,
                   pause: str = "pau") -> List[Phone]:
    """(label, end_time_s) pairs in order, each phone starting where the previous ended -> Phones.

    TTS engines report phone end times; times past the audio (total_s) are clipped, zero-length
    phones dropped, and a final pause added when the audio runs on after the last phone."""
    phones: List[Phone] = []
    t0 = 0.0
    for label, end in ends:
        if total_s is not None:
            end = min(end, total_s)
        if end > t0:
            phones.append(Phone(label, t0, end, engine))
            t0 = end
    if total_s is not None and phones and phones[-1].end < total_s:
        phones.append(Phone(pause, phones[-1].end, total_s, engine))
    return phones


def segments(phones: Iterable[Phone]) -> List[Segment]:
    """Phones -> phoneme-group segments. Two-part phones (diphthongs) split 60/40 in time."""
    out: List[Segment] = []
    for p in phones:
        if p.end <= p.start:
            continue
        gs = p.groups
        if len(gs) == 1:
            out.append(Segment(gs[0], p.start, p.end, p.label))
            continue
        # first part 60%, the rest share 40%
        cuts = [p.start, p.start + 0.6 * p.duration]
        rest = len(gs) - 1
        for k in range(1, rest):
            cuts.append(cuts[1] + 0.4 * p.duration * k / rest)
        cuts.append(p.end)
        out.extend(Segment(g, a, b, p.label) for g, a, b in zip(gs, cuts[:-1], cuts[1:]))
    return out


def group_track(phones: Sequence[Phone], n_frames: int, fps: float = DENSE_FPS) -> np.ndarray:
    """Phoneme-group index per dense frame (frame t at t/fps seconds; silence where no phone)."""
    track = np.full(n_frames, SILENCE_GROUP, np.int64)
    for s in segments(phones):
        a = int(np.ceil(s.start * fps - 1e-9))
        b = int(np.ceil(s.end * fps - 1e-9))
        track[max(a, 0):min(b, n_frames)] = s.group
    return track
