"""Co-articulation rules in the spirit of JALI (Edwards et al., SIGGRAPH 2016).

A phone alignment becomes a list of viseme Events (one per phoneme-group segment); each rule is a
small function Events -> Events; `render` turns the events into dense 100 fps curves.

Viseme profile of one event (times in seconds):
    0 at apex_start - onset  --smoothstep-->  amp at apex_start  ==sustain==  amp at apex_end
      --smoothstep-->  0 at apex_end + decay
Apex: a short phone peaks at its midpoint; a long one reaches the shape within 50 ms of its start
and holds it until 50 ms before its end. Onset defaults to 120 ms (the anticipation JALI uses).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import List, Sequence

import numpy as np

from ..phones import Segment
from ..schema import (CLOSURE, LIP_HEAVY, N_CHANNELS, OBSTRUENT_NASAL, SILENCE_GROUP, TONGUE_ONLY,
                     VISEMES, VOWELS, coartic_for)

ONSET_S = 0.12            # anticipation before the apex
DECAY_S = 0.12            # release after the apex
LIP_HEAVY_ONSET_S = 0.18  # lip-heavy visemes start earlier ...
LIP_HEAVY_DECAY_S = 0.18  # ... and end later
APEX_MARGIN_S = 0.05      # a long phone reaches its shape this soon after it starts
PAUSE_S = 0.15            # a silence at least this long is a pause: the face returns to rest
MERGE_GAP_S = 0.02        # identical visemes closer than this merge into one
SHORT_S = 0.08            # obstruents/nasals shorter than this move the jaw less
JAW_CLOSE = 0.5           # how far a consonant closes the jaw the vowels opened ...
JAW_CLOSE_SHORT = 0.15    # ... and a very short obstruent or nasal
NEIGHBOUR_LIP_AMP = 0.5   # a consonant's own lip shape when a lip-heavy neighbour takes over
TONGUE_ONLY_AMP = 0.5     # tongue-only visemes keep only a hint of their own viseme shape
CLOSURE_ONSET_S = 0.07    # lips close and open fast: a bilabial/labiodental ramps over 70 ms
PAUSE_SETTLE_S = 0.08     # in a pause the face is at rest this soon after the last phone ...
                          # ... and leaves rest no earlier than this before the next one
FOCUS = 0.6               # at a consonant's middle the other visemes give way by this much, so
                          # the consonant's own mouth shows there (vowels still lead on the lips
                          # around it; co-articulation controls are untouched)


@dataclass(frozen=True)
class Event:
    viseme: int           # index into VISEMES
    start: float          # phone interval (s)
    end: float
    amp: float = 1.0      # apex value of the viseme curve
    coartic_amp: float = 1.0   # apex value of the co-articulation controls it drives
    jaw: float = 1.0      # JA field: a vowel's jaw opening, or how far a consonant closes the jaw
    onset: float = ONSET_S
    decay: float = DECAY_S
    apex_start: float = -1.0   # filled by `place_apex`
    apex_end: float = -1.0
    jaw_apex: tuple = ()  # the apex before lip rules extend it: the jaw follows the phone itself

    @property
    def name(self) -> str:
        return VISEMES[self.viseme]

    @property
    def duration(self) -> float:
        return self.end - self.start

    @property
    def left(self) -> float:
        return self.apex_start - self.onset

    @property
    def right(self) -> float:
        return self.apex_end + self.decay


def events_from_segments(segs: Sequence[Segment]) -> List[Event]:
    """Non-silence segments become events with default timing; vowels move the jaw most."""
    out = []
    for s in segs:
        if s.group == SILENCE_GROUP:
            continue
        name = VISEMES[s.group]
        out.append(Event(s.group, s.start, s.end, jaw=1.0 if name in VOWELS else JAW_CLOSE))
    return out


def pauses(segs: Sequence[Segment], t_end: float) -> List[tuple]:
    """(start, end) of silences at least PAUSE_S long, including leading/trailing silence."""
    speech = sorted((s.start, s.end) for s in segs if s.group != SILENCE_GROUP)
    out, t = [], 0.0
    for a, b in speech:
        if a - t >= PAUSE_S:
            out.append((t, a))
        t = max(t, b)
    if t_end - t >= PAUSE_S:
        out.append((t, t_end))
    return out


# --- rules ---------------------------------------------------------------------------------------
def merge_identical(events: List[Event]) -> List[Event]:
    """Adjacent identical visemes merge into one event (no dip between, e.g. "bus stop": S S)."""
    out: List[Event] = []
    for e in events:
        if out and out[-1].viseme == e.viseme and e.start - out[-1].end <= MERGE_GAP_S:
            p = out[-1]
            out[-1] = replace(p, end=e.end, amp=max(p.amp, e.amp), jaw=max(p.jaw, e.jaw))
        else:
            out.append(e)
    return out


def place_apex(events: List[Event]) -> List[Event]:
    """Default viseme profile: apex at the midpoint of short phones, sustained on long ones."""
    out = []
    for e in events:
        m = min(APEX_MARGIN_S, 0.25 * e.duration)
        a0, a1 = e.start + m, e.end - m
        if a1 - a0 < 0.02:
            mid = 0.5 * (e.start + e.end)
            a0 = a1 = mid
        out.append(replace(e, apex_start=a0, apex_end=a1, jaw_apex=(a0, a1)))
    return out


def _touch(a: Event, b: Event) -> bool:
    """a and b (in time order) are neighbours: no pause between them (rules never cross a pause)."""
    return b.start - a.end < PAUSE_S


def _is_consonant(e: Event) -> bool:
    return e.name not in VOWELS


def lip_heavy(events: List[Event]) -> List[Event]:
    """Lip-heavy visemes (U, Oh, WA_PEDAL, ShChZh, R, Eu) start early and end late, and take over
    the lip shape of neighbouring consonants that are not bilabial/labiodental closures: the
    neighbour's own viseme is damped and the lip-heavy profile extends over it ("sue", "shoe")."""
    out = list(events)
    for i, e in enumerate(events):
        if e.name not in LIP_HEAVY:
            continue
        left_t = e.apex_start - LIP_HEAVY_ONSET_S
        right_t = e.apex_end + LIP_HEAVY_DECAY_S
        for j in (i - 1, i + 1):
            if 0 <= j < len(events) and _touch(*sorted((e, events[j]), key=lambda v: v.start)):
                n = events[j]
                if _is_consonant(n) and n.name not in CLOSURE and n.name not in LIP_HEAVY:
                    out[j] = replace(out[j], amp=min(out[j].amp, NEIGHBOUR_LIP_AMP))
                    if j < i:
                        left_t = min(left_t, n.start)
                    else:
                        right_t = max(right_t, n.end)
        out[i] = replace(out[i], onset=out[i].apex_start - left_t, decay=right_t - out[i].apex_end)
    return out


def tongue_only(events: List[Event]) -> List[Event]:
    """Tongue-only visemes (LNTD, GK, Th, S, JY) leave the lips to their neighbours: their own
    viseme is damped, the neighbouring vowels hold their shape through them (each up to the
    consonant's middle when both sides are vowels, all the way otherwise), and the tongue
    co-articulation control gets the full value."""
    out = list(events)
    for i, e in enumerate(events):
        if e.name not in TONGUE_ONLY:
            continue
        out[i] = replace(out[i], amp=min(out[i].amp, TONGUE_ONLY_AMP), coartic_amp=1.0)
        prev_v = i > 0 and events[i - 1].name in VOWELS and _touch(events[i - 1], e)
        next_v = i + 1 < len(events) and events[i + 1].name in VOWELS and _touch(e, events[i + 1])
        mid = 0.5 * (e.start + e.end)
        if prev_v:
            p = out[i - 1]
            out[i - 1] = replace(p, apex_end=max(p.apex_end, mid if next_v else e.end))
        if next_v:
            n = out[i + 1]
            out[i + 1] = replace(n, apex_start=min(n.apex_start, mid if prev_v else e.start))
    return out


def closures(events: List[Event]) -> List[Event]:
    """Bilabials (MBP) and labiodentals (FV) always reach full closure/contact, however short:
    amplitude 1 and an apex plateau inside the phone that covers at least one 10 ms frame."""
    out = []
    for e in events:
        if e.name in CLOSURE:
            m = min(0.03, 0.25 * e.duration)
            a0, a1 = e.start + m, e.end - m
            if a1 - a0 < 0.011:
                mid = 0.5 * (e.start + e.end)
                a0, a1 = mid - 0.0055, mid + 0.0055
            e = replace(e, amp=1.0, coartic_amp=1.0, apex_start=a0, apex_end=a1,
                        onset=min(e.onset, CLOSURE_ONSET_S), decay=min(e.decay, CLOSURE_ONSET_S))
        out.append(e)
    return out


def short_obstruent_jaw(events: List[Event]) -> List[Event]:
    """Very short obstruents and nasals (< 80 ms) move the jaw less than long ones."""
    return [replace(e, jaw=min(e.jaw, JAW_CLOSE_SHORT)) if e.name in OBSTRUENT_NASAL and e.duration < SHORT_S
            else e for e in events]


def pause_rest(events: List[Event], pause_spans: Sequence[tuple]) -> List[Event]:
    """At a pause every viseme is at rest PAUSE_SETTLE_S after the last phone (or at the pause's
    middle, if sooner) and the next one starts no earlier than PAUSE_SETTLE_S before its phone:
    the mouth rests through silence instead of drifting."""
    out = []
    for e in events:
        onset, decay = e.onset, e.decay
        for a, b in pause_spans:
            mid = 0.5 * (a + b)
            if b <= e.start + 1e-9:            # pause before the event
                onset = min(onset, max(e.apex_start - max(mid, b - PAUSE_SETTLE_S), 0.0))
            if a >= e.end - 1e-9:              # pause after the event
                decay = min(decay, max(min(mid, a + PAUSE_SETTLE_S) - e.apex_end, 0.0))
        out.append(replace(e, onset=onset, decay=decay))
    return out


def apply_rules(segs: Sequence[Segment], t_end: float) -> List[Event]:
    """All rules in order. Pauses are applied last so no extension crosses a pause."""
    ev = events_from_segments(segs)
    ev = merge_identical(ev)
    ev = place_apex(ev)
    ev = closures(ev)
    ev = short_obstruent_jaw(ev)
    ev = lip_heavy(ev)
    ev = tongue_only(ev)
    ev = pause_rest(ev, pauses(segs, t_end))
    return ev


# --- rendering -----------------------------------------------------------------------------------
def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def profile(e: Event, t: np.ndarray) -> np.ndarray:
    """Unit-height profile of an event at times t (s)."""
    up = _smoothstep((t - e.left) / e.onset) if e.onset > 0 else (t >= e.apex_start).astype(float)
    down = _smoothstep((e.right - t) / e.decay) if e.decay > 0 else (t <= e.apex_end).astype(float)
    return np.where(t < e.apex_start, up, np.where(t > e.apex_end, down, 1.0))


def _focus_consonants(rig: np.ndarray, events: Sequence[Event], n_frames: int, fps: float) -> None:
    """At each consonant's middle the other visemes give way by FOCUS (in place): its own mouth
    shows there, inside the phone, while the neighbours' shapes still lead around it."""
    n_vis = len(VISEMES)
    keep = np.ones((n_frames, n_vis))
    for e in events:
        if e.name in VOWELS or e.name in CLOSURE:
            continue
        a = max(int(np.floor(e.start * fps)), 0)
        b = min(int(np.ceil(e.end * fps)) + 1, n_frames)
        if b <= a:
            continue
        t = np.arange(a, b) / fps
        half = 0.5 * e.duration
        w = FOCUS * _smoothstep((half - np.abs(t - 0.5 * (e.start + e.end))) / max(0.5 * half, 1e-3))
        others = [i for i in range(n_vis) if i != e.viseme]
        keep[a:b, others] = np.minimum(keep[a:b, others], 1.0 - w[:, None])
    rig[:, :n_vis] *= keep


def render(events: Sequence[Event], n_frames: int, fps: float = 100.0):
    """Events -> (rig (n_frames, 31) with JA/LI columns left 0, jaw envelope (n_frames,)).
    Jaw envelope = vowel opening * (1 - consonant closing)."""
    rig = np.zeros((n_frames, N_CHANNELS), np.float64)
    jaw_open = np.zeros(n_frames, np.float64)
    jaw_close = np.zeros(n_frames, np.float64)
    for e in events:
        a = max(int(np.floor(e.left * fps)), 0)
        b = min(int(np.ceil(e.right * fps)) + 1, n_frames)
        if b <= a:
            continue
        t = np.arange(a, b) / fps
        p = profile(e, t)
        np.maximum(rig[a:b, e.viseme], e.amp * p, out=rig[a:b, e.viseme])
        for ch, gain in coartic_for(e.name):
            np.maximum(rig[a:b, ch], gain * e.coartic_amp * p, out=rig[a:b, ch])
        j0, j1 = e.jaw_apex or (e.apex_start, e.apex_end)
        je = replace(e, apex_start=max(e.apex_start, j0), apex_end=min(e.apex_end, j1),
                     onset=min(ONSET_S, e.onset), decay=min(DECAY_S, e.decay))
        env = jaw_open if e.name in VOWELS else jaw_close
        np.maximum(env[a:b], e.jaw * profile(je, t), out=env[a:b])
    # While the lips are closed (MBP) or tucked (FV), the vowel shapes give way.
    closure = np.maximum(rig[:, VISEMES.index("MBP")], rig[:, VISEMES.index("FV")])
    for v in VOWELS:
        rig[:, VISEMES.index(v)] *= 1.0 - 0.8 * closure
    _focus_consonants(rig, events, n_frames, fps)
    jaw = jaw_open * (1.0 - jaw_close)
    return np.clip(rig, 0.0, 1.0), np.clip(jaw, 0.0, 1.0)
