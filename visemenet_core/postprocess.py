"""Network outputs -> dense Animation curves (100 fps).

1. Activation: a control is on where its activation probability exceeds its threshold (found by
   grid search on the hold-out at training time); a 5-frame median removes flicker and active
   runs shorter than MIN_RUN (6) frames are dropped (4 on the MBP/FV closure channels: a real lip
   contact can be that short).
2. Values: rig values clipped to [0, 1], smoothed with a 7-frame Hann window (70 ms), and gated
   by the activation mask softened with a 15-frame Hann window (ramps instead of steps: fewer keys
   and no pops).
   MIN_RUN and MASK_SMOOTH first came from a grid on the TTS training hold-out (6/11 -> 10/21:
   activation F1 72.5% -> 73.7%, keys at 24 fps 166 -> 151 per second). On real voices a 60-90 ms
   S or T is a real mouth that 10 frames dropped (the mouth then showed the vowel before it, or
   rest): 10/21 -> 6/15 raised real-speech shape agreement on the dev set 0.906 -> 0.912 (issue
   13, the packaged p7h; the training speakers tie, 0.948 -> 0.949) and kept the held-out TTS
   voices at 74.6 / 79.0 (precision / recall; on p7, 6/21 fell to 72.3 precision, 4/11 to 78.2
   recall).
   VALUE_SMOOTH 15 -> 7 (issue 13, gold-labelled real speech, bench/tune_post.py): a 150 ms window
   let a short vowel's neighbours outweigh it, so it showed the wrong mouth; shape agreement on
   the training speakers 0.903 -> 0.914 (dev set 0.863 -> 0.875). 5 frames scored 0.001 more
   for 2% more keys.
3. Closures: on MBP/FV and their co-articulation controls the unsmoothed gated value wins where it
   is larger, and a closure whose peak reaches 0.7 is snapped to full contact, so short lip
   closures are never smoothed away. A snapped MBP / lips_MMM segment is shaped (v / peak) **
   CLOSURE_SHARPEN: full contact at its peak, the lips parting within a few frames instead of
   sharing the neighbouring vowels' frames (its shoulders had the mouth shut for 140 ms around a
   60 ms bilabial, hiding the vowels either side).
4. Closure events: where the MBP activation reaches CLOSURE_EVENT_ACT and its product with the
   phoneme-group stage's MBP posterior reaches CLOSURE_EVENT_JOINT (a soft AND of the two
   stages), the lips close fully (MBP and lips_MMM at 1 for 3-5 frames around the most confident
   frame, with 20 ms ramps), even when the activation stays under its threshold. On real voices
   the network is unsure of short closures (peaks of 0.45-0.8 against a threshold of 0.72, fitted
   on TTS), and the two stages agree on a bilabial far more often than on the nasals and stops the
   activation alone confuses with it. Tuned on gold-labelled real speech (bench/tune_post.py):
   the short events and sharpened snaps raised shape on the training speakers 0.914 -> 0.928; the
   joint gate (before: activation >= 0.6 and group posterior >= 0.2) raised lip closure there
   0.947 -> 0.952 and on the dev set 0.879 -> 0.914, for false closures 0.39 -> 0.42 and
   0.45 -> 0.47 (the training speakers' closures saturate; the dev set chose among the gates
   that tie there).
4b. Closures the audio shows (round 30): where the frame level is given, a frame at least DIP_DB
   quieter than the loudest frame within DIP_WINDOW frames on each side (level_dips: a stop's
   silence or a nasal's murmur between two louder sounds) makes an event from DIP_ACT activation
   and DIP_JOINT joint evidence: a lower joint gate than step 4's, with an activation gate of its
   own (0.5, above the packaged model's 0.4). The cold-voiced MFA clip's "corpus" has its P's
   closure 19 dB under the vowels with the group stage split between LNTD, Th and MBP (joint
   0.08 under the packaged gate 0.10). Gold-labelled real speech, the packaged ai1dp: dev lip
   closure 194 -> 195 of 197 (the MFA author 24 -> 25 of 27), false closures 0.616 -> 0.617,
   shape 0.9145 -> 0.9148; training speakers shape 0.9449 -> 0.9448, false closures 0.562 ->
   0.568; looser gates (activation 0.3-0.4, joint 0.03-0.07, docs/model.md round 30) added up to
   6 Debian bilabials for up to 0.07 more false closures.
4c. A closure the clip's trim cut off (round 33): in the clip's first LEAD_FRAMES frames an event
   takes step 4b's weaker gates (DIP_ACT activation, DIP_JOINT joint evidence) whatever the
   level. A recording trimmed tight to its first sound (game dialogue lines, IVR prompts: the
   held-out Italian voice's "Prego ...", "Premere ...") starts at a P's release: the closure's
   silence lay before the clip, so the network hears only the end of the evidence (MBP
   activation 0.4-0.7 at frames 0-1 where a bilabial after a pause peaks at 0.9-1.0). On the
   held-out Italian voice 38 of its 80 missed bilabials (of 1,371) were the first phone of the
   clip; the step (the packaged stM2br's gates, 0.4 / 0.07) closed 22 of them: lip closure
   0.942 -> 0.958, false closures 0.703 -> 0.701, shape 0.8423 -> 0.8424; the English dev and
   training speakers keep every closure and their shape and rest (false closures 0.621 -> 0.623
   and 0.557 -> 0.561). 3, 5 and 8 frames close the same bilabials; 3 keeps the step to the
   clip's first 30 ms.
5. Pauses: where the phoneme-group stage's silence posterior (a 90 ms moving mean) is at least
   PAUSE_SIL_P for PAUSE_MIN_RUN frames or more (200 ms; PAUSE_MIN_RUN_EDGE, 100 ms, where the run
   opens or closes the clip), every rig control is faded to 0 from PAUSE_LAG frames after the
   run starts to PAUSE_LEAD frames before it ends (to the edge where the pause opens or closes
   the clip), over PAUSE_RAMP-frame linear ramps.
   The activation mask alone let a word's last mouth linger 100-200 ms into a pause (its
   smoothing, the activation's own tail); a lip closure before a plosive that follows the pause
   keeps its PAUSE_LEAD frames. Tuned on gold-labelled real speech (issue 13, the packaged p7h):
   rest in pauses on the training speakers 0.988 -> 0.996, on the dev set 0.907 -> 0.949, shape
   -0.0004 and -0.0005; the unsmoothed posterior >= 0.5 reached only 0.933 on the dev set (a
   breath after a phrase leaves it hovering at 0.4-0.7).
   PAUSE_SIL_P 0.4 -> 0.2 and PAUSE_LEAD 5 -> 8 (round 10, the packaged r2s01,
   bench/tune_pause.py): the pauses the network failed on sit at 0.2-0.4 (a breath, a sniff) or
   near 0 (a cough, applause: no threshold reaches those). Rest in pauses on the English dev set
   0.944 -> 0.958, the held-out Italian voice 0.937 -> 0.966, the Debian training voices
   0.897 -> 0.986; the training speakers' rest was saturated (0.9955 both). Shape -0.0013 (dev),
   -0.0009 (training speakers), -0.0004 (Italian). At lead 5 the lower threshold cost a lip
   closure on the dev set (a bilabial right after a pause), at 8 none. The cost falls on word
   ends whose fading tail the network half hears as silence: the Common Voice clip 22058266's
   final S loses 4 of its 83 frames (shape 0.904 -> 0.855), p258 0.900 -> 0.898; a longer lag
   kept them and gave the rest back (lag 6: rest 0.950, shape 0.913).
   A word's fading tail (round 11): where the frame level is given (to_dense's `level`, the
   features' log energy), the rest's ramp starts no sooner than the first frame from PAUSE_LAG on
   whose level is within PAUSE_TAIL_DB of the pause's own level (the median of its frames past
   PAUSE_LAG_MAX, or its 25th percentile in a pause too short for PAUSE_TAIL_MIN of those), and
   no later than PAUSE_LAG_MAX frames after the run starts. The network's silence posterior
   rises while a final S or F is still sounding (the Common Voice clip 22058266: its mean reaches
   0.2 at 1.32 s and the S sounds to 1.43 s; the capped hold keeps the S whole to 1.36 s, at rest
   from 1.39 s, within the kit's +-40 ms of its end); the level, not the posterior, says when the
   sound has died. bench/tune_pause.py
   --tail off 4:7, the packaged r2s01: shape on the dev set 0.9119 -> 0.9124 and 12 of 14
   speakers at 0.90 (10 before: 22058266 0.855 -> 0.904, p258 0.898 -> 0.900), rest
   0.9577 -> 0.9551 (a few frames where the aligner ends a word before its sound does: Common
   Voice 22058267's S, JFK); training speakers' shape 0.9478 -> 0.9481, rest 0.9955 both; the
   Italian voice 0.7553 -> 0.7554, rest 0.9656 -> 0.9643; the Debian training voices' rest
   0.986 -> 0.972 (4 frames of one Russian voice, where the silver truth's pause starts while
   the vowel still sounds).
6. JA/LI: clipped to [0, 1] and smoothed with a 25-frame Hann window (the targets' own smoothing).
"""
from __future__ import annotations

from typing import Dict, NamedTuple, Optional

import numpy as np

from .keys.poses import true_runs
from .schema import CHANNEL_INDEX, N_CHANNELS, N_RIG, PHONEME_GROUPS

CLOSURE_CHANNELS = [CHANNEL_INDEX[c] for c in ("MBP", "FV", "lips_MMM", "lips_FFF")]
SNAP_PEAK = 0.7
MIN_RUN = 6          # frames: shorter activations are flicker ...
MIN_RUN_CLOSURE = 4  # ... except on the closure channels: a real M/B/P contact can last 40 ms
                     # (bench/tune_post.py, training speakers' gold labels: 6 -> 4 raised lip
                     # closure 0.809 -> 0.833 for false closures 0.283 -> 0.309)
VALUE_SMOOTH = 7     # Hann window (frames) on rig values (see 2.)
MASK_SMOOTH = 15     # Hann window (frames) softening the activation mask
JALI_SMOOTH = 25     # Hann window (frames) on JA/LI
CLOSURE_EVENT_ACT = 0.3     # MBP activation probability at least ...
CLOSURE_EVENT_JOINT = 0.12  # ... and activation x MBP phoneme-group posterior, at the same frame
CLOSURE_EVENT_HOLD = 1      # frames at full contact either side of the event's centre: at least ...
CLOSURE_EVENT_HOLD_MAX = 2  # ... and at most (a long run of evidence is one closure, not a held one)
CLOSURE_EVENT_RAMP = 2      # frames of the linear ramp in and out
CLOSURE_SHARPEN = 3.0       # exponent of a snapped MBP / lips_MMM segment's shape (step 3)
DIP_DB = 6.5        # step 4b: a frame this much quieter (dB) than the loudest frame within ...
DIP_WINDOW = 8      # ... this many frames on each side is a closure the audio shows; there ...
DIP_ACT = 0.5       # ... an MBP activation of at least this ...
DIP_JOINT = 0.07    # ... and activation x MBP group posterior of at least this make an event
LEAD_FRAMES = 3     # step 4c: the clip's first frames, where step 4b's gates hold without a dip
EVENT_CHANNELS = [CHANNEL_INDEX[c] for c in ("MBP", "lips_MMM")]
PAUSE_SMOOTH = 9     # step 5: frames of the moving mean of the silence posterior ...
PAUSE_SIL_P = 0.2    # ... at least this (a breath or a sniff leaves it hovering at 0.2-0.7) ...
PAUSE_MIN_RUN = 20   # ... for this many frames: a pause, not a weak consonant heard as silence ...
PAUSE_MIN_RUN_EDGE = 10  # ... or this many where the run opens or closes the clip (no speech
                         # beyond it: a clip cut 170 ms after its last phone kept that phone's
                         # mouth at 0.2 until 80 ms from its end)
PAUSE_LAG = 2        # frames after the pause starts before the mouth is at rest ...
PAUSE_LEAD = 8       # ... and before it ends when the mouth may move again (a lip closure
                     # before a plosive after the pause keeps these)
PAUSE_RAMP = 2       # frames of the linear fade either side
PAUSE_TAIL_DB = 4.0  # with the level given: the rest also waits while the frame level is more
                     # than this above the pause's own level (a word's fading tail) ...
PAUSE_LAG_MAX = 7    # ... but no longer than this many frames after the pause starts
PAUSE_TAIL_MIN = 5   # frames past PAUSE_LAG_MAX that give the pause's own level (their median)
SILENCE = PHONEME_GROUPS.index("sil")


class ClosureSettings(NamedTuple):
    """The closure steps' settings (bench/tune_post.py grids them; defaults are the tuned ones)."""
    min_run: int = MIN_RUN_CLOSURE          # frames: shortest activation run kept on a closure channel
    snap_peak: float = SNAP_PEAK            # a closure segment peaking here is raised to full contact
    sharpen: float = CLOSURE_SHARPEN        # exponent of a snapped MBP / lips_MMM segment (step 3)
    event_act: float = CLOSURE_EVENT_ACT    # step 4: MBP activation probability at least ...
    event_joint: float = CLOSURE_EVENT_JOINT  # ... and activation x MBP group posterior
    event_hold_max: int = CLOSURE_EVENT_HOLD_MAX  # frames at full contact either side, at most
    event_ramp: int = CLOSURE_EVENT_RAMP    # frames of the ramp in and out
    dip_db: float = DIP_DB                  # step 4b: depth (dB) of the level dip in which a
                                            # lower joint gate holds; 0: no dip events
    dip_window: int = DIP_WINDOW            # frames each side where a louder frame must lie
    dip_act: float = DIP_ACT                # MBP activation at least, inside a dip ...
    dip_joint: float = DIP_JOINT            # ... and activation x group posterior at least
    lead_frames: int = LEAD_FRAMES          # step 4c: the clip's first frames where the dip gates
                                            # hold without a dip (a trim cut the closure off);
                                            # 0: no lead events


DEFAULT_CLOSURES = ClosureSettings()
MBP_GROUP = PHONEME_GROUPS.index("MBP")


def _hann(y: np.ndarray, n: int) -> np.ndarray:
    """Hann smoothing along axis 0 with edge padding; y (T, C)."""
    if n <= 1 or len(y) == 0:
        return y
    w = (np.hanning(n + 2)[1:-1]).astype(np.float32)
    w = w / w.sum()
    yp = np.pad(np.asarray(y, np.float32), ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
    out = np.zeros(y.shape, np.float32)      # float32: an hour of curves stays ~45 MB a copy
    for k in range(n):
        out += w[k] * yp[k:k + len(y)]
    return out


def _median5(b: np.ndarray) -> np.ndarray:
    """5-frame median of a boolean (T, C) array (= majority vote)."""
    p = np.pad(b.astype(np.int8), ((2, 2), (0, 0)), mode="edge")
    s = sum(p[k:k + len(b)] for k in range(5))
    return s >= 3


def _drop_short_runs(b: np.ndarray, n) -> np.ndarray:
    """Remove True runs shorter than n frames (an int, or one per column) per column of a
    boolean (T, C) array."""
    out = b.copy()
    n = np.broadcast_to(np.asarray(n), (b.shape[1],))
    for c in range(b.shape[1]):
        for a, e in zip(*true_runs(b[:, c])):
            if e - a < n[c]:
                out[a:e, c] = False
    return out


def _snap_closures(v: np.ndarray, snap_peak: float = SNAP_PEAK, sharpen: float = 1.0) -> np.ndarray:
    """Segments of a closure channel whose peak is >= snap_peak get their peak raised to 1, shaped
    (v / peak) ** sharpen."""
    on = v > 0.05
    if not on.any():
        return v
    out = v.copy()
    for a, b in zip(*true_runs(on)):
        peak = v[a:b].max()
        if peak >= snap_peak:
            out[a:b] = np.clip(v[a:b] / peak, 0, 1) ** sharpen
    return out


def _plateau(lo: int, hi: int, ramp: int, T: int):
    """A pulse at 1 over frames [lo, hi), falling linearly to 0 over `ramp` frames either side
    (ramp + 1 steps), clipped to a clip of T frames: (w0, w1, float32 values over [w0, w1));
    the pulse is 0 outside that window."""
    w0, w1 = max(lo - ramp - 1, 0), min(hi + ramp + 1, T)
    t = np.arange(w0, w1)
    dist = np.maximum(lo - t, t - (hi - 1))            # <= 0 inside
    return w0, w1, np.clip(1.0 - dist / float(ramp + 1), 0.0, 1.0).astype(np.float32)


def group_posteriors(group_logits: np.ndarray) -> np.ndarray:
    """(T, 21) phoneme-group logits -> (T, 21) float64 posteriors (softmax per frame), as steps 4
    and 5 read them (MBP_GROUP, SILENCE)."""
    z = np.asarray(group_logits, np.float64)
    e = np.exp(z - z.max(axis=1, keepdims=True))
    return e / e.sum(axis=1, keepdims=True)


def _check_level(level: Optional[np.ndarray], T: int) -> None:
    """Raise ValueError unless level is None or (T,) finite numbers (features.level of the frames)."""
    if level is None:
        return
    if np.shape(level) != (T,):
        raise ValueError(f"level must be ({T},): one log energy per frame, got "
                         f"{np.shape(level)}; pass features.level(feats) of the same frames")
    if not np.isfinite(level).all():
        raise ValueError("level has a frame that is not a finite number; pass features.level(feats) "
                         "of the same frames (it floors silence at a finite log energy)")


def level_dips(level: np.ndarray, depth_db: float, window: int) -> np.ndarray:
    """(T,) log frame energy in nats (features.level) -> (T,) bool: frames at least depth_db
    quieter than the loudest frame among the `window` frames before them and, too, than the
    loudest among the `window` after them (a closure's silence or murmur between two louder
    sounds). A silence longer than 2 * window + 1 frames has frames with no louder one on one
    side, so only its edges can be dips; a shorter gap between two words is a dip over its whole
    length. Relative levels only: the clip's gain does not move it."""
    lev = np.asarray(level, np.float64)
    T = len(lev)
    before = np.full(T, -np.inf)
    after = np.full(T, -np.inf)
    for s in range(1, min(window, T - 1) + 1):
        np.maximum(before[s:], lev[:-s], out=before[s:])
        np.maximum(after[:-s], lev[s:], out=after[:-s])
    depth = depth_db * np.log(10.0) / 10.0                 # dB -> nats of power
    return (before - lev >= depth) & (after - lev >= depth)


def closure_events(prob_mbp: np.ndarray, group_logits: np.ndarray,
                   settings: ClosureSettings = DEFAULT_CLOSURES,
                   level: Optional[np.ndarray] = None) -> np.ndarray:
    """(T,) MBP activation probabilities and (T, 21) phoneme-group logits -> (T,) float32 closure
    track: 1 over each event (frames where both stages point to a bilabial, see step 4; with
    `level`, (T,) log frame energy in nats, also the weaker evidence inside a level dip, step
    4b; the weaker evidence in the clip's first settings.lead_frames frames too, step 4c), held
    CLOSURE_EVENT_HOLD to settings.event_hold_max frames either side of its most confident
    frame (half the run of evidence, within those bounds), ramped over settings.event_ramp
    frames either side; 0 elsewhere."""
    T = len(prob_mbp)
    track = np.zeros(T, np.float32)
    if T == 0:
        return track
    group = group_posteriors(group_logits)[:, MBP_GROUP]
    joint = prob_mbp * group
    on = (prob_mbp >= settings.event_act) & (joint >= settings.event_joint)
    weak = (prob_mbp >= settings.dip_act) & (joint >= settings.dip_joint)
    if level is not None and settings.dip_db > 0:
        on |= level_dips(level, settings.dip_db, settings.dip_window) & weak
    n = min(settings.lead_frames, T)        # step 4c: the clip starts at a release
    on[:n] |= weak[:n]
    for a, b in zip(*true_runs(on)):
        centre = a + int(np.argmax(joint[a:b]))
        half = min(max(CLOSURE_EVENT_HOLD, (b - a) // 2), settings.event_hold_max)
        w0, w1, pulse = _plateau(centre - half, centre + half + 1, settings.event_ramp, T)
        np.maximum(track[w0:w1], pulse, out=track[w0:w1])   # the pulse is 0 outside [w0, w1)
    return track


def pause_gate(group_logits: np.ndarray, level: Optional[np.ndarray] = None) -> np.ndarray:
    """(T, 21) phoneme-group logits -> (T,) float32 in [0, 1]: 0 inside each pause (step 5: a run
    of at least PAUSE_MIN_RUN frames (PAUSE_MIN_RUN_EDGE at the clip's start or end) where the
    silence posterior's PAUSE_SMOOTH-frame moving mean is >= PAUSE_SIL_P, less PAUSE_LAG frames
    at its start and PAUSE_LEAD at its end, none at the clip's own start or end), ramping to 1
    over PAUSE_RAMP frames either side; 1 elsewhere. Frames are the network's 10 ms frames.
    level: optional (T,) log frame energy in nats (features.level of the same frames);
    with it a pause's rest also waits out the word's fading tail (_tail_end). Raises ValueError
    when level is not (T,) finite numbers."""
    T = len(group_logits)
    _check_level(level, T)
    keep = np.ones(T, np.float32)
    if T == 0:
        return keep
    post = group_posteriors(group_logits)[:, SILENCE]
    k = PAUSE_SMOOTH // 2
    mean = np.convolve(np.pad(post, (k, PAUSE_SMOOTH - 1 - k), mode="edge"),
                       np.full(PAUSE_SMOOTH, 1.0 / PAUSE_SMOOTH), mode="valid")
    silent = mean >= PAUSE_SIL_P
    for a, b in zip(*true_runs(silent)):
        # at rest over [lo, hi); a pause that opens or closes the clip rests to its edge
        min_run = PAUSE_MIN_RUN_EDGE if a == 0 or b == T else PAUSE_MIN_RUN
        if b - a < min_run:
            continue
        lo = a if a == 0 else a + PAUSE_LAG
        if a > 0 and level is not None:
            lo = _tail_end(level[a:b], PAUSE_LAG, PAUSE_LAG_MAX) + a
        hi = T if b == T else b - PAUSE_LEAD
        if hi <= lo:
            continue
        w0, w1, pulse = _plateau(lo, hi, PAUSE_RAMP, T)
        np.minimum(keep[w0:w1], 1.0 - pulse, out=keep[w0:w1])
    return keep


def _tail_end(level: np.ndarray, lag: int, lag_max: int) -> int:
    """A pause's frames' log energies (nats) -> the frame, counted from the pause's start, where
    its rest begins: the first from `lag` on whose level is within PAUSE_TAIL_DB of the pause's
    own level (the median of its frames from lag_max on, which no tail reaches, or its 25th
    percentile when fewer than PAUSE_TAIL_MIN frames lie there), and at most lag_max (or the
    pause's length, if that is between lag and lag_max)."""
    rest = level[lag_max:]
    own = np.median(rest) if len(rest) >= PAUSE_TAIL_MIN else np.percentile(level, 25)
    quiet = own + PAUSE_TAIL_DB * np.log(10.0) / 10.0     # dB -> nats of power
    t, stop = lag, min(lag_max, len(level))
    while t < stop and level[t] > quiet:
        t += 1
    return t


def _field(out, key: str) -> Optional[np.ndarray]:
    """out[key] of an EngineOutputs or a dict, None when absent or not computed."""
    try:
        return out[key]
    except KeyError:
        return None


def model_dense(out: Dict[str, np.ndarray], model, level: Optional[np.ndarray] = None) -> np.ndarray:
    """to_dense with the settings a model file carries (model_io.Model: its thresholds and its
    closure gates), as shipped: one place that reads them, so the pipeline and the bench tools
    cannot drift apart."""
    return to_dense(out, model.thresholds, model.closures, level=level)


def to_dense(out: Dict[str, np.ndarray], thresholds: np.ndarray,
             closures: ClosureSettings = DEFAULT_CLOSURES,
             level: Optional[np.ndarray] = None) -> np.ndarray:
    """Engine outputs (a: (T,29) probabilities, v: (T,29), j: (T,2), z: (T,21) group logits,
    optional: without it steps 4 and 5 are skipped) -> dense (T, 31) in [0, 1], 100 fps.
    level: optional (T,) log frame energy in nats of the same frames (features.level, before
    any channel normalisation); step 4b then finds closures in its dips (closure_events) and
    step 5 keeps a word's fading tail (pause_gate). Raises ValueError when level is not (T,)
    finite numbers."""
    prob, val, jl = out["a"], out["v"], out["j"]
    _check_level(level, len(prob))      # before step 4b reads it (pause_gate checks it too)
    min_run = np.full(N_RIG, MIN_RUN)
    min_run[CLOSURE_CHANNELS] = closures.min_run
    active = _drop_short_runs(_median5(prob > thresholds[None, :]), min_run)
    vals = np.clip(val, 0.0, 1.0)
    gated = vals * active
    dense = np.zeros((len(prob), N_CHANNELS), np.float32)
    dense[:, :N_RIG] = _hann(vals, VALUE_SMOOTH)
    dense[:, :N_RIG] *= _hann(active.astype(np.float32), MASK_SMOOTH)
    for c in CLOSURE_CHANNELS:
        sharpen = closures.sharpen if c in EVENT_CHANNELS else 1.0
        dense[:, c] = _snap_closures(np.maximum(dense[:, c], gated[:, c]), closures.snap_peak,
                                     sharpen)
    groups = _field(out, "z")
    if groups is not None:
        events = closure_events(prob[:, CHANNEL_INDEX["MBP"]], groups, closures, level)
        for c in EVENT_CHANNELS:
            dense[:, c] = np.maximum(dense[:, c], events)
        dense[:, :N_RIG] *= pause_gate(groups, level)[:, None]
    dense[:, N_RIG:] = _hann(np.clip(jl, 0.0, 1.0), JALI_SMOOTH)
    return np.clip(dense, 0.0, 1.0).astype(np.float32)
