"""Real pause noises: what the training speakers' own pauses hold, cut out to go into TTS pauses.

Three rounds of synthetic pause noises (augment.mouth_noise: breaths, smacks, sniffs, coughs,
applause) were each learnt on synthetic pauses and did not move the dev set's failing ones (a
cold speaker's sniffs and cough, a breath heard as a velar; docs/model.md rounds 7-9). This bank
holds the real thing: the audio of every pause of a `corpus label-real` folder's training split
(never its dev speakers) that has an event in it, at its level against its own speaker's speech.
The corpus builder puts them into the pauses of the TTS training utterances (build.make_plan).

`bank(label_dir)` -> tuple of PauseClip, the same for the same folder (file order; cached per
process). A clip is a pause (augment.pauses: at least 0.3 s, from the route's phones) minus
TRIM_S at either end, where the alignment's boundary may still hold speech; kept only when one
20 ms frame of it is EVENT_DB above its quietest tenth (a breath, a click, a cough, a rustle),
since bare room tone is what the noise floor and the additive noises already give, and none is
louder than SPEECH_DB against the speaker's speech.
"""
from __future__ import annotations

import functools
import hashlib
from typing import NamedTuple, Tuple

import numpy as np

from ...audio import SAMPLE_RATE

SPLIT = "realspeech_train"          # the only split a bank is cut from (speaker-disjoint from dev)
ROUTES = ("transcript", "recognised")   # routes whose pauses come from a forced alignment
TRIM_S = 0.08                        # cut from each end of a pause: alignment boundary slack
MIN_CLIP_S = 0.12                    # shorter remains are dropped
EVENT_DB = 10.0                      # a 20 ms frame this far above the clip's 10th percentile
SPEECH_DB = -12.0                    # ... and none above this against the speech's RMS: louder
                                     # is speech the route missed (recognised LibriSpeech
                                     # test-other pauses reach +5 dB), not a noise
MAX_CLIP_S = 1.5                     # longer pauses are cut into clips of at most this


class PauseClip(NamedTuple):
    """One real pause's audio, for augment.add_mouth_noises."""
    samples: np.ndarray   # (n,) float32 16 kHz, scaled by 1 / its utterance's speech RMS
                          # (augment.active_rms), so speech at unit RMS is its natural level
    source: str           # "file start-end" (seconds in the label line's audio)
    peak: int             # sample index (in samples) of the centre of its loudest 20 ms frame:
                          # a cut shorter than the clip keeps it (augment.add_mouth_noises)


FRAME = int(0.02 * SAMPLE_RATE)      # samples per frame of the event test


def _frame_db(x: np.ndarray, n: int = FRAME) -> np.ndarray:
    m = len(x) // n
    p = np.mean(x[:m * n].astype(np.float64).reshape(m, n) ** 2, axis=1)
    return 10 * np.log10(p + 1e-12)


def is_noise_event(e: np.ndarray) -> bool:
    """Whether a clip (scaled to its speech at unit RMS), given as its 20 ms frames' levels
    (_frame_db), holds more than steady room tone, a frame EVENT_DB over its 10th percentile, and
    nothing as loud as speech (SPEECH_DB)."""
    return (len(e) >= 3 and float(e.max() - np.percentile(e, 10)) >= EVENT_DB
            and float(e.max()) <= SPEECH_DB)


@functools.lru_cache(maxsize=4)
def bank(label_dir: str) -> Tuple[PauseClip, ...]:
    """Every pause clip with an event of label_dir's training split (module docstring)."""
    from ...audio import load
    from .augment import active_rms, pauses
    from .realspeech import audio_path, phones_of, read_labels
    clips = []
    for ln in read_labels(label_dir, SPLIT):
        if ln.get("route") not in ROUTES or not ln.get("phones"):
            continue
        x = load(audio_path(ln)).samples
        ref = active_rms(x)
        for a, b in pauses(phones_of(ln["phones"]), len(x) / SAMPLE_RATE):
            a, b = a + TRIM_S, b - TRIM_S
            while b - a >= MIN_CLIP_S:
                e = min(b, a + MAX_CLIP_S)
                clip = (x[int(a * SAMPLE_RATE):int(e * SAMPLE_RATE)] / ref).astype(np.float32)
                e_db = _frame_db(clip)
                if is_noise_event(e_db):
                    peak = int(np.argmax(e_db)) * FRAME + FRAME // 2
                    clips.append(PauseClip(clip, f"{ln['file']} {a:.2f}-{e:.2f}", peak))
                a = e
    if not clips:
        raise ValueError(f"{label_dir}: no pause with a sound in it in the {SPLIT} split (run "
                         f"`visemenet corpus label-real --out {label_dir}` first)")
    return tuple(clips)


def fingerprint(clips: Tuple[PauseClip, ...]) -> str:
    """sha256 of the clips' sources, in order: the same bank cuts the same clips (a corpus
    resumes only with the bank it started with)."""
    return hashlib.sha256("\n".join(c.source for c in clips).encode()).hexdigest()
