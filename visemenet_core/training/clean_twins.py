"""Clean twins: the unaugmented copy of an augmented training utterance, frame for frame.

A real-speech corpus build (`visemenet corpus build --real-labels`: corpus/rs7, rs7s1, rs7s2, one
per --seed; the asterisk voices' real_train split likewise) writes every training recording
clean and once more through an augmentation (corpus/augment.py: noise, reverb, a band limit or
the telephone channel, mouth noises in the pauses, gain, pitch, tempo), so each degraded real
copy has its clean twin stacked beside it. `visemenet train --distil-clean` feeds the teacher
that clean copy while the student hears the degraded one: the student is taught what the teacher
shows on the clean recording, not what the teacher makes of the noise (the install guard refuses
candidates for the bilabials they lose under white noise and the telephone band, docs/model.md
round 28).

A twin is a clean line (empty augmentation) of the same recording (manifest prompt and voice) with
the same number of frames. A tempo copy has none, even at a length that happens to match: its
phones have moved. A pitch copy (sox keeps the length) has one: the teacher hears the recording
at its own pitch, the mouth is the same.
"""
from __future__ import annotations

from typing import Dict, NamedTuple, Sequence

import numpy as np


class Recording(NamedTuple):
    """What makes two manifest lines copies of one recording, frame for frame."""
    prompt: str     # the manifest's prompt (the source file, or the text a TTS voice read)
    voice: str      # the manifest's voice
    n_frames: int   # 10 ms frames: copies of one length are time-aligned (no tempo or pitch change)


def recording_of(line: Dict) -> Recording:
    """The Recording of one manifest line."""
    return Recording(str(line.get("prompt") or line.get("text") or ""), str(line.get("voice", "")),
                     int(line["n_frames"]))


def is_clean(line: Dict) -> bool:
    """Whether a manifest line's audio went through no augmentation."""
    return not line.get("augmentation")


def twin_indices(lines: Sequence[Dict]) -> np.ndarray:
    """Manifest lines of the stacked utterances, in stack order -> (n,) int64: for each augmented
    line, the index of the first clean line of the same Recording; -1 for a clean line (the
    teacher hears it as the student does), a tempo copy, and an augmented line with no clean
    copy stacked."""
    first_clean: Dict[Recording, int] = {}
    for i, ln in enumerate(lines):
        if is_clean(ln):
            first_clean.setdefault(recording_of(ln), i)
    out = np.full(len(lines), -1, np.int64)
    for i, ln in enumerate(lines):
        if not is_clean(ln) and "tempo" not in ln["augmentation"]:
            out[i] = first_clean.get(recording_of(ln), -1)
    return out
