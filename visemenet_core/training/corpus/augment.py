"""Augmentations of 16 kHz speech, each drawn per utterance and recorded in the manifest.

Order (a real recording chain): tempo/pitch (sox, done by the builder since it moves the phone
times) -> gain to a target speech level -> mouth noises in the pauses (breaths, lip smacks,
sniffs) -> room reverb -> additive noise at an SNR -> telephone band or low-pass -> noise
floor/dither -> clip to [-1, 1].
Mouth noises: real voices breathe, smack and sniff between phrases, and a network trained on
clean pauses hears them as speech (synthetic breaths took the packaged model's rest in pauses
from 0.99 to 0.57; docs/model.md round 7). They go into
the pauses only, so the targets (rest) stay true; they are not in the "clean" signal the JA/LI
targets are computed from.
Reverb keeps the direct sound at its original time (the impulse response is cut before its
direct-path peak), so phone times stay exact; the reverberant tail past the end is cut.
"""
from __future__ import annotations

import zlib
from typing import Dict, List, Tuple

import numpy as np

from ...audio import SAMPLE_RATE, resample
from ... import mouth_measures
from ...schema import DENSE_FPS
from . import pause_bank

# probabilities and ranges (what docs/corpus.md describes)
P_TEMPO, TEMPO_RANGE = 0.25, (0.85, 1.15)
P_PITCH, PITCH_CENTS = 0.25, (-300.0, 300.0)
P_REVERB, RT60_RANGE = 0.30, (0.15, 0.9)          # seconds
P_NOISE, SNR_RANGE_DB = 0.45, (0.0, 30.0)
NOISE_KINDS = ("white", "pink", "brown", "speech_shaped", "hum")
P_PHONE = 0.15
P_LOWPASS, LOWPASS_HZ = 0.3, (3200.0, 5500.0)   # wideband real speech only (draw's `source`):
                                     # archival and broadcast recordings and low-bitrate codecs
                                     # cut the band at 3-6 kHz (the dev set's 1961 JFK clip: -20 dB
                                     # at 4-5 kHz against 3-4 kHz), which the 16 kHz recordings of
                                     # the real-speech training split never showed the network
LOWPASS_ORDER = 8                    # Butterworth, run forwards and backwards (zero phase: the
                                     # phone times stay exact), so 16th order in effect
SOURCES = ("tts", "telephone", "wideband")
P_QUIET, P_LOUD = 0.12, 0.12
LEVEL_NORMAL_DB = (-30.0, -16.0)     # speech RMS (active frames) in dBFS
LEVEL_QUIET_DB = (-48.0, -36.0)
LEVEL_LOUD_DB = (-13.0, -8.0)        # may clip: loud renderings are allowed to saturate
FLOOR_DB = (-80.0, -58.0)            # noise floor RMS in dBFS, always added
P_MOUTH_NOISES = 0.6                 # utterances whose pauses get mouth noises ...
P_NOISE_PER_PAUSE = 0.7              # ... and then each pause (`pauses`) gets one
# what real pauses carry: the speaker's breaths, lip smacks, sniffs and coughs, and an audience
# (crowd: applause and rustle). The dev set's failing pauses hold a cough and crowd noise (round 8);
# its cough is suppressed behind closed lips (energy under 300 Hz only, the audio of a bilabial
# closure), which the open cough does not teach (round 9)
MOUTH_NOISES = ("breath", "smack", "sniff", "cough", "crowd", "closed_cough")
PAUSE_MARGIN_S = 0.06                # a noise keeps this far from the speech either side
P_REAL_NOISE = 0.5                   # with a pause bank (build --pause-bank): a noisy pause's
                                     # share that gets a real pause clip (pause_bank) instead
REAL_JITTER_DB = 6.0                 # a real clip at its own level against its speech, +- this
REAL_FADE_S = 0.005                  # raised-cosine fade at both ends of a real clip's cut: a
                                     # step in the room tone would be a cue of its own
# per kind: duration (s) and level of the noise's own RMS against the speech's active RMS (dB)
NOISE_SPAN_S = {"breath": (0.15, 0.5), "smack": (0.004, 0.02), "sniff": (0.1, 0.35),
                "cough": (0.2, 0.6), "crowd": (0.3, 1.5), "closed_cough": (0.15, 0.8)}
NOISE_LEVEL_DB = {"breath": (-30.0, -8.0), "smack": (-22.0, -2.0), "sniff": (-30.0, -8.0),
                  "cough": (-12.0, 6.0), "crowd": (-30.0, -6.0), "closed_cough": (-26.0, -4.0)}


def draw(rng: np.random.Generator, source: str = "tts") -> Dict:
    """Draw one utterance's augmentation parameters (a JSON-able dict). source (SOURCES): "tts"
    (a synthetic rendering), "telephone" (the asterisk prompts, already 8 kHz telephone band: no
    band-limiting again) or "wideband" (real 16 kHz recordings: the telephone band as TTS gets
    it, or else a low-pass at a random cutoff, drawn last so TTS draws stay those of earlier builds)."""
    if source not in SOURCES:
        raise ValueError(f"augmentation source {source!r}: use one of {', '.join(SOURCES)}")
    a: Dict = {}
    if rng.random() < P_TEMPO:
        a["tempo"] = round(float(np.exp(rng.uniform(*np.log(TEMPO_RANGE)))), 4)
    if rng.random() < P_PITCH:
        a["pitch_cents"] = round(float(rng.uniform(*PITCH_CENTS)), 1)
    u = rng.random()
    kind = "quiet" if u < P_QUIET else "loud" if u < P_QUIET + P_LOUD else "normal"
    rng_db = {"quiet": LEVEL_QUIET_DB, "loud": LEVEL_LOUD_DB, "normal": LEVEL_NORMAL_DB}[kind]
    a["gain"] = {"kind": kind, "level_dbfs": round(float(rng.uniform(*rng_db)), 2)}
    if rng.random() < P_REVERB:
        a["reverb"] = {"rt60_s": round(float(rng.uniform(*RT60_RANGE)), 3),
                       "room_m": [round(float(v), 2) for v in rng.uniform([3, 3, 2.4], [12, 9, 4.5])],
                       "seed": int(rng.integers(2 ** 31))}
    if rng.random() < P_NOISE:
        a["noise"] = {"kind": str(rng.choice(NOISE_KINDS)),
                      "snr_db": round(float(rng.uniform(*SNR_RANGE_DB)), 2),
                      "seed": int(rng.integers(2 ** 31))}
    if source != "telephone" and rng.random() < P_PHONE:
        a["telephone"] = {"codec": str(rng.choice(["linear", "mulaw"]))}
    a["floor_dbfs"] = round(float(rng.uniform(*FLOOR_DB)), 2)
    a["floor_seed"] = int(rng.integers(2 ** 31))
    # drawn last, so that the draws above are those of builds before mouth noises existed
    if rng.random() < P_MOUTH_NOISES:
        a["mouth_noises"] = {"per_pause": P_NOISE_PER_PAUSE, "seed": int(rng.integers(2 ** 31))}
    if source == "wideband" and "telephone" not in a and rng.random() < P_LOWPASS:
        a["lowpass"] = {"hz": round(float(rng.uniform(*LOWPASS_HZ)), 1)}
    return a


# draw_degraded: the rooms and handsets of the install guard's degradations
DEGRADED_SNR_DB = (8.0, 25.0)        # noise this far below the speech's active RMS
DEGRADED_KINDS = ("white", "pink", "speech_shaped", "brown")
P_DEGRADED_PHONE = 0.5               # share of the copies through the telephone band ...
P_DEGRADED_BOTH = 0.3                # ... and of those, the share that also gets noise


def draw_degraded(rng: np.random.Generator) -> Dict:
    """One augmentation that always degrades the speech as the install guard does
    (training/cli.DEGRADATIONS): noise of DEGRADED_KINDS at DEGRADED_SNR_DB below the speech, the
    telephone band (linear or mu-law), or both; a normal level and the noise floor as `draw`, no
    tempo, pitch, reverb or mouth noises (their targets are `draw`'s copies' job). Why: a continued
    run on `draw`'s copies (a fifth of them noisy at 0-30 dB, 8% band-limited) loses lip closures
    on the noisy dev set (docs/model.md round 24)."""
    a: Dict = {"gain": {"kind": "normal", "level_dbfs": round(float(rng.uniform(*LEVEL_NORMAL_DB)), 2)}}
    phone = rng.random() < P_DEGRADED_PHONE
    if not phone or rng.random() < P_DEGRADED_BOTH:
        a["noise"] = {"kind": str(rng.choice(DEGRADED_KINDS)),
                      "snr_db": round(float(rng.uniform(*DEGRADED_SNR_DB)), 2),
                      "seed": int(rng.integers(2 ** 31))}
    if phone:
        a["telephone"] = {"codec": str(rng.choice(["linear", "mulaw"]))}
    a["floor_dbfs"] = round(float(rng.uniform(*FLOOR_DB)), 2)
    a["floor_seed"] = int(rng.integers(2 ** 31))
    return a


def pauses(phones, duration: float) -> List[Tuple[float, float]]:
    """(start, end) seconds of the pauses the rest measure scores (mouth_measures.pause_spans:
    silence phones and gaps between phones, at least PAUSE_MIN_S) in a clip of `duration` s."""
    n = int(np.ceil(duration * DENSE_FPS - 1e-9))
    spans = mouth_measures.pause_spans(mouth_measures.truth_track(phones, n), DENSE_FPS)
    return [(a / DENSE_FPS, b / DENSE_FPS) for a, b in spans]


def mouth_noise(kind: str, n: int, rng: np.random.Generator, rate: int = SAMPLE_RATE) -> np.ndarray:
    """One unit-RMS mouth noise of n samples:
    breath  noise through three broad vocal-tract resonances (F1 400-900, F2 1000-2000, F3
            2200-3200 Hz) plus 0-150% of formant-free turbulence (low-passed at 2-7 kHz), all
            above 200 Hz, a slow rise and fall;
    smack   one or two lip clicks: decaying 1-4 kHz resonances, a few ms each;
    sniff   nasal inhale: noise above ~1.5 kHz with a resonance at 2.5-5 kHz, rising then cut off;
    cough   one or two bursts: a 5-15 ms attack, then an exponential decay, of noise (partly
            voiced: a 120-300 Hz pulse train at up to 60%) through three broad resonances;
    crowd   applause: 100-800 hand claps a second (2-6 ms bursts of 0.6-4 kHz noise) over a
            low rustle (brown noise above 300 Hz), faded in and out over 50 ms;
    closed_cough  a cough behind closed lips: one to three bursts of noise and a 100-250 Hz pulse
            train (30-100% of it voiced) through one low resonance (150-350 Hz), low-passed at
            300-500 Hz, so nothing reaches the upper bands (dev set: cold_corpus3, 17.5-17.9 s)."""
    from scipy.signal import butter, sosfilt
    t = np.arange(n) / rate
    if kind in _BURSTS:
        y = _BURSTS[kind](n, rng, rate)
    elif kind == "smack":
        y = np.zeros(n)
        for k in range(int(rng.integers(1, 3))):
            at = int(rng.integers(0, max(n // 2, 1))) if k else 0
            m = n - at
            tt = np.arange(m) / rate
            f = rng.uniform(1000, 4000, 2)
            y[at:] += sum(np.sin(2 * np.pi * fi * tt + rng.uniform(0, 6.3)) for fi in f) \
                * np.exp(-tt / rng.uniform(0.001, 0.004))
    else:
        w = rng.standard_normal(n)
        if kind == "breath":
            y = _resonances(w, ((400, 900, 300, 600), (1000, 2000, 300, 600), (2200, 3200, 300, 600)),
                            rng, rate)
            # plus turbulence with no formants (0-150%): the dev set's breaths are flat to 8 kHz
            broad = sosfilt(butter(1, rng.uniform(2000, 7000), btype="lowpass", fs=rate, output="sos"),
                            rng.standard_normal(n))
            y = _unit_rms(y) + rng.uniform(0.0, 1.5) * _unit_rms(broad)
            y = sosfilt(butter(2, 200, btype="highpass", fs=rate, output="sos"), y)
            rise = rng.uniform(0.3, 0.6)
            env = np.where(t < rise * t[-1], np.sin(0.5 * np.pi * t / max(rise * t[-1], 1e-9)),
                           np.cos(0.5 * np.pi * (t - rise * t[-1]) / max((1 - rise) * t[-1], 1e-9)))
        elif kind == "sniff":
            y = _resonances(w, ((2500, 5000, 500, 1500),), rng, rate)
            y = y + 0.3 * sosfilt(butter(2, 1500, btype="highpass", fs=rate, output="sos"), w)
            env = np.minimum(t / max(0.8 * t[-1], 1e-9), 1.0) * np.minimum((t[-1] - t) / 0.01, 1.0)
        else:
            raise ValueError(f"unknown mouth noise {kind!r}; known: {', '.join(MOUTH_NOISES)}")
        y = y * env
    return _unit_rms(np.asarray(y, np.float64)).astype(np.float32)


def _unit_rms(v: np.ndarray) -> np.ndarray:
    return v / (np.sqrt(np.mean(v ** 2)) + 1e-12)


def _resonances(w: np.ndarray, bands, rng: np.random.Generator, rate: int) -> np.ndarray:
    """w through one two-pole resonance per (lo, hi, bw_lo, bw_hi) band, centre and bandwidth
    (Hz) drawn in its ranges, summed."""
    from scipy.signal import lfilter
    y = np.zeros(len(w))
    for lo, hi, bw_lo, bw_hi in bands:
        f0, r = rng.uniform(lo, hi), np.exp(-np.pi * rng.uniform(bw_lo, bw_hi) / rate)
        y += lfilter([1 - r], [1, -2 * r * np.cos(2 * np.pi * f0 / rate), r * r], w)
    return y


def _pulses(n: int, rng: np.random.Generator, rate: int, f0_range) -> np.ndarray:
    """Glottal pulses at an f0 drawn in f0_range (Hz) with 3% jitter, unit power (as white noise)."""
    pulses, period = np.zeros(n), rate / rng.uniform(*f0_range)
    at = 0.0
    while at < n:
        pulses[int(at)] = np.sqrt(period)
        at += period * (1 + 0.03 * rng.standard_normal())
    return pulses


def _burst_envelope(t: np.ndarray, starts, rng: np.random.Generator) -> np.ndarray:
    """Bursts from each start (s): a 5-15 ms attack, then an exponential decay over 25-50% of the
    time left; overlapping bursts take the louder."""
    env = np.zeros(len(t))
    for s0 in starts:
        u = t - s0
        attack, tau = rng.uniform(0.005, 0.015), rng.uniform(0.25, 0.5) * (t[-1] - s0 + 1e-3)
        burst = np.minimum(u / attack, 1.0) * np.exp(-np.maximum(u - attack, 0) / tau)
        env = np.maximum(env, np.where(u < 0, 0.0, burst))
    return env


def _cough(n: int, rng: np.random.Generator, rate: int) -> np.ndarray:
    from scipy.signal import butter, sosfilt
    t = np.arange(n) / rate
    pulses = _pulses(n, rng, rate, (120, 300))       # the voiced part
    src = rng.standard_normal(n) + rng.uniform(0, 0.6) * pulses
    y = _resonances(src, ((500, 900, 200, 400), (1200, 2200, 300, 600), (2400, 3500, 400, 800)),
                    rng, rate)
    y = sosfilt(butter(2, 150, btype="highpass", fs=rate, output="sos"), y)
    starts = [0.0] + ([rng.uniform(0.4, 0.6) * t[-1]] if t[-1] > 0.35 else [])
    return y * _burst_envelope(t, starts, rng)


def _closed_cough(n: int, rng: np.random.Generator, rate: int) -> np.ndarray:
    from scipy.signal import butter, sosfilt
    t = np.arange(n) / rate
    voiced, pulses = rng.uniform(0.3, 1.0), _pulses(n, rng, rate, (100, 250))
    src = (1 - voiced) * rng.standard_normal(n) + voiced * pulses
    y = _resonances(src, ((150, 350, 80, 200),), rng, rate)
    y = sosfilt(butter(4, rng.uniform(300, 500), btype="lowpass", fs=rate, output="sos"), y)
    y = sosfilt(butter(2, 60, btype="highpass", fs=rate, output="sos"), y)
    starts = np.sort(np.r_[0.0, rng.uniform(0.2, 0.7, int(rng.integers(0, 3))) * t[-1]])
    return y * _burst_envelope(t, starts, rng)


def _crowd(n: int, rng: np.random.Generator, rate: int) -> np.ndarray:
    from scipy.signal import butter, sosfilt
    bands = [butter(2, [lo, 2 * lo], btype="bandpass", fs=rate, output="sos")
             for lo in (600, 800, 1100, 1500, 2000)]   # one octave each, 0.6-4 kHz
    y = np.zeros(n)
    claps = rng.poisson(rng.uniform(100, 800) * n / rate)
    for at in rng.integers(0, n, claps):
        m = min(int(rng.uniform(0.002, 0.006) * rate), n - at)
        burst = sosfilt(bands[rng.integers(len(bands))], rng.standard_normal(m))
        y[at:at + m] += burst * np.exp(-np.arange(m) / (0.3 * m + 1)) * rng.uniform(0.3, 1.0)
    rustle = sosfilt(butter(1, 300, btype="highpass", fs=rate, output="sos"),
                     np.cumsum(rng.standard_normal(n)))     # brown noise above 300 Hz
    y = _unit_rms(y) + rng.uniform(0.1, 0.5) * _unit_rms(rustle)
    fade = np.minimum(1.0, np.minimum(np.arange(n), n - 1 - np.arange(n)) / (0.05 * rate))
    return y * fade


_BURSTS = {"cough": _cough, "crowd": _crowd, "closed_cough": _closed_cough}   # mouth_noise's
# kinds that are built by a function of their own


def add_mouth_noises(y: np.ndarray, speech_rms: float, spans, m: Dict, kinds=MOUTH_NOISES,
                     rate: int = SAMPLE_RATE) -> np.ndarray:
    """y (float64 copy) with a mouth noise of one of `kinds` in each pause span (seconds) that
    draws one (m["per_pause"]), PAUSE_MARGIN_S clear of the speech either side, its RMS
    NOISE_LEVEL_DB against speech_rms; `m` is draw()'s "mouth_noises" entry. When m names a
    pause bank (m["bank"]: a label-real folder, pause_bank.bank), m["real_share"] of those
    pauses get one of its real clips instead (cut to the room around its loudest frame, faded over
    REAL_FADE_S), at the clip's own level against its speech, +- REAL_JITTER_DB."""
    rng = np.random.default_rng(m["seed"])
    y = np.array(y, np.float64)
    clips = pause_bank.bank(m["bank"]) if m.get("bank") else ()
    for a, b in spans:
        room = b - a - 2 * PAUSE_MARGIN_S
        if room <= 0 or rng.random() >= m["per_pause"]:
            continue
        if clips and rng.random() < m["real_share"]:
            c = clips[int(rng.integers(len(clips)))]
            n = min(len(c.samples), int(room * rate))
            # the cut keeps the clip's event: its loudest frame lies inside
            lo, hi = max(0, c.peak - n + 1), min(c.peak, len(c.samples) - n)
            off = int(rng.integers(lo, max(lo, hi) + 1))
            at = int(round((a + PAUSE_MARGIN_S) * rate + rng.uniform(0, room * rate - n)))
            n = min(n, len(y) - at)
            if n >= 2:
                gain = speech_rms * 10 ** (rng.uniform(-REAL_JITTER_DB, REAL_JITTER_DB) / 20.0)
                y[at:at + n] += c.samples[off:off + n] * _fade(n, int(REAL_FADE_S * rate)) * gain
            continue
        kind = str(rng.choice(kinds))
        dur = min(rng.uniform(*NOISE_SPAN_S[kind]), room)
        at = int(round((a + PAUSE_MARGIN_S + rng.uniform(0, room - dur)) * rate))
        n = min(max(int(dur * rate), 2), len(y) - at)
        if n < 2:
            continue
        level = speech_rms * 10 ** (rng.uniform(*NOISE_LEVEL_DB[kind]) / 20.0)
        y[at:at + n] += mouth_noise(kind, n, rng, rate) * level
    return y


def _fade(n: int, k: int) -> np.ndarray:
    """(n,) ones with raised-cosine ramps of k samples (at most n // 2) at both ends."""
    k = min(k, n // 2)
    w = np.ones(n)
    if k:
        r = 0.5 - 0.5 * np.cos(np.pi * (np.arange(k) + 0.5) / k)
        w[:k], w[n - k:] = r, r[::-1]
    return w


def active_rms(x: np.ndarray, rate: int = SAMPLE_RATE) -> float:
    """RMS over the louder frames (speech, not pauses): mean power of frames above -40 dB of the peak."""
    n = int(0.02 * rate)
    m = len(x) // n
    if m == 0:
        return float(np.sqrt(np.mean(x.astype(np.float64) ** 2)) + 1e-12)
    p = np.mean(x[:m * n].astype(np.float64).reshape(m, n) ** 2, axis=1)
    act = p[p > p.max() * 1e-4]
    return float(np.sqrt(act.mean()) + 1e-12)


def set_level(x: np.ndarray, level_dbfs: float) -> np.ndarray:
    return (x * (10 ** (level_dbfs / 20.0) / active_rms(x))).astype(np.float32)


def room_ir(rt60_s: float, room_m, seed: int, rate: int = SAMPLE_RATE) -> np.ndarray:
    """Impulse response: image-source early reflections (pyroomacoustics, when installed) plus an
    exponentially decaying noise tail with the requested RT60. Normalised, direct path at index 0."""
    rng = np.random.default_rng(seed)
    dims = np.asarray(room_m, float)
    early = None
    try:
        import pyroomacoustics as pra
        absorb, max_order = pra.inverse_sabine(rt60_s, dims)
        room = pra.ShoeBox(dims, fs=rate, materials=pra.Material(absorb), max_order=min(max_order, 8))
        room.add_source(dims * rng.uniform(0.2, 0.8, 3))
        room.add_microphone(dims * rng.uniform(0.2, 0.8, 3))
        room.compute_rir()
        early = np.asarray(room.rir[0][0], np.float64)
        early = early[int(np.argmax(np.abs(early))):]
    except ImportError:
        pass
    except ValueError:     # pyroomacoustics: "room may be too large for required RT60"
        early = None
    n = int(rt60_s * rate)
    t = np.arange(n) / rate
    tail = rng.standard_normal(n) * np.exp(-6.9078 * t / rt60_s)     # -60 dB at rt60
    onset = int(0.005 * rate)
    tail[:onset] *= np.linspace(0, 1, onset)
    if early is None:
        early = np.zeros(1)
        early[0] = 1.0
    # direct-to-reverberant balance: tail energy comparable to the early part's
    tail *= np.sqrt(np.sum(early ** 2) / (np.sum(tail ** 2) + 1e-12)) * 0.7
    h = np.zeros(max(len(early), n))
    h[:len(early)] += early
    h[:n] += tail
    h[0] = max(abs(h[0]), np.max(np.abs(h[1:])) if len(h) > 1 else 0) * np.sign(h[0] or 1.0)
    return (h / np.sqrt(np.sum(h ** 2))).astype(np.float32)


def make_noise(kind: str, n: int, rng: np.random.Generator, ref: np.ndarray,
               rate: int = SAMPLE_RATE) -> np.ndarray:
    """Unit-RMS noise of a kind: white, pink (1/f), brown (1/f^2), speech_shaped (the long-term
    spectrum of `ref`), hum (50/60 Hz mains with harmonics plus a little white noise)."""
    if kind == "hum":
        f0 = rng.choice([50.0, 60.0])
        t = np.arange(n) / rate
        y = sum(rng.uniform(0.2, 1.0) / k * np.sin(2 * np.pi * f0 * k * t + rng.uniform(0, 6.3))
                for k in range(1, 8)) + 0.05 * rng.standard_normal(n)
    else:
        w = rng.standard_normal(n)
        if kind == "white":
            y = w
        else:
            spec = np.fft.rfft(w)
            f = np.fft.rfftfreq(n, 1.0 / rate)
            if kind == "pink":
                spec[1:] /= np.sqrt(f[1:])
            elif kind == "brown":
                spec[1:] /= np.maximum(f[1:], 20.0)
            elif kind == "speech_shaped":
                mag = np.abs(np.fft.rfft(ref.astype(np.float64), n))
                k = max(1, len(mag) // 200)
                mag = np.convolve(mag, np.ones(k) / k, mode="same")   # smooth: spectral envelope
                spec *= mag
            else:
                raise ValueError(f"unknown noise kind {kind!r}; known: {', '.join(NOISE_KINDS)}")
            spec[0] = 0
            y = np.fft.irfft(spec, n)
    return _unit_rms(np.asarray(y, np.float64)).astype(np.float32)


def telephone(x: np.ndarray, codec: str = "linear") -> np.ndarray:
    """8 kHz telephone channel and back: 300-3400 Hz band, optional mu-law quantisation."""
    from scipy.signal import butter, sosfilt
    y = resample(x, SAMPLE_RATE, 8000)
    sos = butter(4, [300, 3400], btype="bandpass", fs=8000, output="sos")
    y = sosfilt(sos, y).astype(np.float32)
    if codec == "mulaw":
        mu = 255.0
        c = np.sign(y) * np.log1p(mu * np.minimum(np.abs(y), 1.0)) / np.log1p(mu)
        c = np.round(c * 127) / 127
        y = (np.sign(c) * np.expm1(np.abs(c) * np.log1p(mu)) / mu).astype(np.float32)
    z = resample(y, 8000, SAMPLE_RATE)
    out = np.zeros_like(x)
    out[:min(len(x), len(z))] = z[:len(x)]
    return out


def lowpass(x: np.ndarray, hz: float) -> np.ndarray:
    """16 kHz speech band-limited at `hz` (Butterworth LOWPASS_ORDER, zero phase), same length."""
    from scipy.signal import butter, sosfiltfilt
    sos = butter(LOWPASS_ORDER, hz, btype="lowpass", fs=SAMPLE_RATE, output="sos")
    return sosfiltfilt(sos, np.asarray(x, np.float64)).astype(np.float32)


def add_noise(y: np.ndarray, kind: str, snr_db: float, rng: np.random.Generator,
              ref: np.ndarray) -> np.ndarray:
    """y (float64, 16 kHz) plus make_noise(kind) (its spectrum from `ref` for speech_shaped) at
    snr_db below y's active RMS (active_rms: the speech, not its pauses)."""
    noise = make_noise(kind, len(y), rng, ref)
    return y + noise * (active_rms(np.asarray(y, np.float32)) / 10 ** (snr_db / 20.0))


def seeded_noise(x: np.ndarray, kind: str, snr_db: float, seed_text: str) -> np.ndarray:
    """16 kHz float32 speech + noise of `kind` (NOISE_KINDS) at snr_db below its active RMS, as the
    builder adds it (add_noise), seeded by seed_text (e.g. the file name: a scoring run repeats)."""
    rng = np.random.default_rng(zlib.crc32(seed_text.encode("utf-8")))
    y = add_noise(x.astype(np.float64), kind, snr_db, rng, x)
    return np.clip(y, -1.0, 1.0).astype(np.float32)


def apply(x: np.ndarray, a: Dict, pause_spans=()) -> Tuple[np.ndarray, np.ndarray]:
    """Apply the drawn augmentation (except tempo/pitch) to 16 kHz float32 speech. pause_spans:
    (start, end) seconds of its pauses (`pauses`), where the mouth noises go (none without them).

    Returns (augmented audio, clean speech at the rendered level). The second is what the JA/LI
    targets are computed from: the speaker's loudness, not the room or the noise.
    """
    x = np.asarray(x, np.float32)
    g = a.get("gain")
    clean = set_level(x, g["level_dbfs"]) if g else x.copy()
    y = clean.astype(np.float64)
    if "mouth_noises" in a and len(pause_spans):
        y = add_mouth_noises(y, active_rms(clean), pause_spans, a["mouth_noises"])
    if "reverb" in a:
        r = a["reverb"]
        from scipy.signal import fftconvolve
        y = fftconvolve(y, room_ir(r["rt60_s"], r["room_m"], r["seed"]))[:len(x)]
    if "noise" in a:
        nz = a["noise"]
        y = add_noise(y, nz["kind"], nz["snr_db"], np.random.default_rng(nz["seed"]), clean)
    if "telephone" in a:
        y = telephone(y.astype(np.float32), a["telephone"]["codec"]).astype(np.float64)
    if "lowpass" in a:
        y = lowpass(y, a["lowpass"]["hz"]).astype(np.float64)
    if "floor_dbfs" in a:
        rng = np.random.default_rng(a.get("floor_seed", 0))
        y = y + rng.standard_normal(len(y)) * 10 ** (a["floor_dbfs"] / 20.0)
    return np.clip(y, -1.0, 1.0).astype(np.float32), np.clip(clean, -1.0, 1.0).astype(np.float32)
