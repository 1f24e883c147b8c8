"""Procedural JALI animator: a phone alignment (+ the audio, for JA/LI) -> Animation at 100 fps.

Used three ways: the training targets of the network, the transcript mode (`visemenet align`), and
the reference the network is evaluated against. Deterministic: same input, same output.
"""
from __future__ import annotations

from typing import Optional, Sequence

import numpy as np

from . import coarticulation as co
from . import jali_field
from ..result import Animation
from ..features import n_frames as count_frames
from ..phones import Phone, group_track, segments
from ..schema import ACTIVE_THRESHOLD, CHANNELS, DENSE_FPS, N_RIG, SILENCE_GROUP


def speech_envelope(segs, n_frames: int, fps: float = DENSE_FPS) -> np.ndarray:
    """1 while someone speaks, easing to 0 over 100 ms around pauses (for the LI field)."""
    ev = [co.Event(0, s.start, s.end, onset=0.1, decay=0.1, apex_start=s.start, apex_end=s.end)
          for s in segs if s.group != SILENCE_GROUP]
    env = np.zeros(n_frames)
    t = np.arange(n_frames) / fps
    for e in ev:
        np.maximum(env, co.profile(e, t), out=env)
    return env


def animate(phones: Sequence[Phone], samples: Optional[np.ndarray] = None, rate: int = 16000,
            n_frames: Optional[int] = None, source: Optional[str] = None) -> Animation:
    """Phones (seconds) -> Animation with dense (T, 31), activations (T, 29), phoneme_groups (T,).

    T = features.n_frames(len(samples)) when audio is given, so targets line up with features;
    otherwise n_frames, or the end of the last phone plus 0.3 s.
    """
    phones = list(phones)
    if n_frames is None:
        if samples is not None:
            n_frames = count_frames(len(samples))
        else:
            end = max((p.end for p in phones), default=0.0)
            n_frames = int(np.ceil((end + 0.3) * DENSE_FPS))
    segs = segments(phones)
    t_end = n_frames / DENSE_FPS
    events = co.apply_rules(segs, t_end)
    rig, jaw = co.render(events, n_frames)
    speech = speech_envelope(segs, n_frames)
    rig[:, N_RIG:] = jali_field.compute(samples, jaw, speech, rate)
    dense = rig.astype(np.float32)
    act = (dense[:, :N_RIG] > ACTIVE_THRESHOLD).astype(np.float32)
    return Animation(dense=dense, channels=CHANNELS, fps=DENSE_FPS, source=source,
                     duration=(len(samples) / rate) if samples is not None else t_end,
                     activations=act, phoneme_groups=group_track(phones, n_frames),
                     meta={"mode": "procedural"})
