"""The real-speech dev set on the kit's three measures (issue 13), per speaker and overall.

    .venv/bin/python bench/real_dev.py [--labels corpus/realspeech --labels corpus/realspeech_debian]
        [--methods transcript,network,...] [--split realspeech_dev] [--model M]
        [--json docs/real_dev.json] [--confusions] [--noise white:20] [--channel telephone]
        [--per-phone] [--speaker S] [--every N] [--text-overlap DIR]

--confusions also counts the network's false closure runs by the truth phone under them.
--per-phone prints, for the network, each truth phone's scored frames, the share whose mouth
agrees, and the visemes they show (what an accent or a language does to the mouth: the Italian T
shown as MBP, docs/model.md round 19/20). --speaker S keeps one speaker's utterances and --every N
each N-th utterance (a quick subset; the docs name the subset they used).
--text-overlap DIR splits each speaker's row in two by the utterance's text: "SPEAKER (text
trained on)" where DIR's realspeech_train lines (with phones) hold the same text, "SPEAKER (other
text)" where not. The held-out Italian voice and the second Italian voice read the same prompt
texts (docs/corpus.md): this shows whether a model trained on the second voice scores better on
the texts it heard (a sentence learned) than on the others.
--noise KIND:SNR adds noise to every utterance before any method hears it (robustness: a voice
recorded in a room, not a booth): KIND one of augment.NOISE_KINDS (white, pink, brown,
speech_shaped, hum), SNR in dB against the speech's active RMS, as the corpus builder's
augmentation draws it; the noise is seeded by the utterance's file name, so a run repeats.
--channel CHANNEL passes every utterance (after any noise) through a channel of the builder's
augmentation: telephone (8 kHz, 300-3400 Hz, augment.telephone), mulaw (the same with mu-law
quantisation) or lowpass:HZ (augment.lowpass: archival and broadcast bands), e.g. to see an 8 kHz
call-centre voice. The method 'recognised' is left out with either (its phones are the stored
recognitions of the clean audio).

--labels may repeat (default: corpus/realspeech, plus corpus/realspeech_debian when it exists).
Truth: the forced alignment of each utterance's transcript (labels.jsonl `gold_phones`); for a
language without an aligner (the held-out Debian voice, route espeak_dtw) the route's own phones,
silver truth (its quality against gold on English: docs/corpus.md). Methods an utterance has no
input for (recognised on espeak_dtw lines) leave that speaker's cell "-". With both kinds of
truth the table adds a row "(all, gold truth)" pooled over the gold-truth utterances only.
Methods:
  network       the packaged (or --model) network, numpy engine + post-processing, as shipped
  rhubarb       the network's curves through the Rhubarb exporter (mouth cues per frame)
  transcript    the procedural animator on the gold alignment: the targets' ceiling
  transcript_rhubarb  the same through the Rhubarb exporter
  recognised    the ASR baseline: pocketsphinx word recognition -> forced alignment -> animator
                (labels.jsonl `recognised_phones`, the silver-label route)
"""
from __future__ import annotations

import argparse
import json
import os
import sys
from collections import Counter, defaultdict
from typing import Dict, List, NamedTuple, Optional

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from visemenet_core import exporters, features, mouth_measures as mm, pipeline, safe_io  # noqa: E402
from visemenet_core.procedural import animator  # noqa: E402
from visemenet_core.audio import load  # noqa: E402
from visemenet_core.training.corpus import augment, realspeech  # noqa: E402

METHODS = ("network", "rhubarb", "previous", "recognised", "transcript", "transcript_rhubarb")
LABELS = {"network": "packaged model", "rhubarb": "packaged model, Rhubarb export",
          "previous": "previous model", "recognised": "ASR baseline (recognition + alignment)",
          "transcript": "transcript mode (targets)", "transcript_rhubarb": "transcript mode, Rhubarb export"}
MEASURES = (("shape", "mouth-shape agreement"), ("closure", "lip closure on M/B/P"),
            ("false_closure", "false closures (share of closure runs on no M/B/P)"),
            ("rest", "rest in pauses"))


def _rhubarb_mouths(anim, T):
    return mm.mouths_from_cues(exporters.mouth_cues(anim), T)


DEFAULT_LABELS = ("corpus/realspeech", "corpus/realspeech_debian")


truth_rows = realspeech.truth_rows


class Noise(NamedTuple):
    """--noise: what is added to each utterance before scoring."""
    kind: str                 # one of augment.NOISE_KINDS
    snr_db: float             # against the speech's active RMS (augment.active_rms)


def parse_noise(text: str) -> Noise:
    """'white:20' -> Noise('white', 20.0); ValueError naming the problem otherwise."""
    kind, _, snr = text.partition(":")
    if kind not in augment.NOISE_KINDS:
        raise ValueError(f"--noise {text!r}: kind must be one of {', '.join(augment.NOISE_KINDS)}")
    try:
        return Noise(kind, float(snr))
    except ValueError:
        raise ValueError(f"--noise {text!r}: give KIND:SNR with the SNR in dB, e.g. white:20") from None


def with_noise(x: np.ndarray, noise: Noise, seed_text: str) -> np.ndarray:
    """16 kHz float32 speech + noise at noise.snr_db below its active RMS (augment.add_noise, as
    the builder's augmentation adds it), seeded by seed_text."""
    return augment.seeded_noise(x, noise.kind, noise.snr_db, seed_text)


class Channel(NamedTuple):
    """--channel: the band every utterance is passed through before scoring."""
    kind: str                 # one of CHANNELS
    hz: float = 0.0           # lowpass: the cutoff (Hz); 0 for the others


CHANNELS = ("telephone", "mulaw", "lowpass")
CHANNEL_SPELLING = tuple(c + ":HZ" if c == "lowpass" else c for c in CHANNELS)   # for help and errors


def parse_channel(text: str) -> Channel:
    """'telephone' / 'mulaw' / 'lowpass:4000' -> Channel; ValueError naming the problem otherwise."""
    kind, _, hz = text.partition(":")
    if kind not in CHANNELS:
        raise ValueError(f"--channel {text!r}: use one of {', '.join(CHANNEL_SPELLING)}")
    if kind != "lowpass":
        if hz:
            raise ValueError(f"--channel {text!r}: only lowpass takes a value (lowpass:HZ)")
        return Channel(kind)
    try:
        cut = float(hz)
    except ValueError:
        raise ValueError(f"--channel {text!r}: give lowpass:HZ, e.g. lowpass:4000") from None
    if not 100.0 <= cut < 8000.0:
        raise ValueError(f"--channel {text!r}: the cutoff must be 100-7999 Hz (16 kHz audio)")
    return Channel(kind, cut)


def with_channel(x: np.ndarray, channel: Channel) -> np.ndarray:
    """16 kHz float32 speech through the channel (same length)."""
    if channel.kind == "lowpass":
        return augment.lowpass(x, channel.hz)
    return augment.telephone(x, "mulaw" if channel.kind == "mulaw" else "linear")


GOLD_ROW = "(all, gold truth)"        # pooled over the gold-truth utterances, when silver ones are scored too


class Scores(NamedTuple):
    """What score() measured."""
    per: Dict             # {method: {speaker: mm.MouthCounts}} (and GOLD_ROW when truth is mixed)
    confusions: Counter   # (phone, dominant viseme) of transcript mode's failing frames (confusions=True)
    false_at: Counter     # the phone under each of the network's false closure runs ("pause": none)
    phone_pass: Counter   # (truth phone, dominant viseme, agrees) of the network's scored frames (per_phone=True)


def score(labels: List[Dict], methods, model=None, confusions: bool = False, previous=None,
          noise: Optional[Noise] = None, channel: Optional[Channel] = None,
          per_phone: bool = False) -> Scores:
    per = {m: defaultdict(mm.MouthCounts) for m in methods}
    tr_pass, false_at, phone_pass = Counter(), Counter(), Counter()
    mixed = any(not ln.get("gold_phones") and truth_rows(ln) for ln in labels)
    for ln in labels:
        if not truth_rows(ln):
            continue
        gold = realspeech.phones_of(truth_rows(ln))
        x = load(realspeech.audio_path(ln)).samples
        if noise is not None:
            x = with_noise(x, noise, ln["file"])
        if channel is not None:
            x = with_channel(x, channel)
        T = features.n_frames(len(x))
        spk = ln["speaker"]
        need_net = {"network", "rhubarb"} & set(methods)
        net = pipeline.animate(x, 16000, model=model, keys=False) if need_net else None
        prev = pipeline.animate(x, 16000, model=previous, keys=False) if "previous" in methods else None
        tr = animator.animate(gold, x, 16000, n_frames=T) if {"transcript", "transcript_rhubarb"} & set(methods) else None
        for m in methods:
            if m == "network":
                c = mm.measure_curves(gold, net.dense)
                if confusions:
                    false_at.update(p or "pause" for p in mm.false_closure_phones(gold, net.dense))
                if per_phone:
                    _phone_pass(gold, net.dense, phone_pass)
            elif m == "previous":
                c = mm.measure_curves(gold, prev.dense)
            elif m == "rhubarb":
                c = mm.measure_mouths(gold, _rhubarb_mouths(net, T))
            elif m == "transcript":
                c = mm.measure_curves(gold, tr.dense)
                if confusions:
                    _phone_pass(gold, tr.dense, tr_pass)
            elif m == "transcript_rhubarb":
                c = mm.measure_mouths(gold, _rhubarb_mouths(tr, T))
            elif m == "recognised":
                if "recognised_phones" not in ln:
                    continue                  # no recognition for this route (espeak_dtw)
                rp = realspeech.phones_of(ln.get("recognised_phones") or [])
                c = mm.measure_curves(gold, animator.animate(rp, x, 16000, n_frames=T).dense)
            per[m][spk].add(c)
            if mixed and ln.get("gold_phones"):
                per[m][GOLD_ROW].add(c)
    conf = Counter({(ph, vis): n for (ph, vis, ok), n in tr_pass.items() if not ok})
    return Scores(per, conf, false_at, phone_pass)


def _phone_pass(gold, dense, counts: Counter):
    """Count (truth phone, dominant viseme, agrees) over the frames the shape measure scores."""
    truth = mm.truth_track(gold, len(dense))
    scored, ok = mm.shape_frames(truth, mm.mouth_track(dense))
    shown = mm.dominant_names(dense)
    for t in np.flatnonzero(scored):
        counts[(truth[t], shown[t], bool(ok[t]))] += 1


def phone_table(counts: Counter, top: int = 4) -> str:
    """Markdown: per truth phone (most frames first) its frames, the share that agrees, and the
    `top` visemes its frames show (frame counts)."""
    frames, good, shown = Counter(), Counter(), defaultdict(Counter)
    for (ph, vis, ok), n in counts.items():
        frames[ph] += n
        good[ph] += n if ok else 0
        shown[ph][vis] += n
    rows = ["| truth phone | frames | agrees | shown as |", "|---|---|---|---|"]
    for ph, n in frames.most_common():
        top_v = ", ".join(f"{v} {k}" for v, k in shown[ph].most_common(top))
        rows.append(f"| {ph} | {n} | {good[ph] / n:.2f} | {top_v} |")
    return "\n".join(rows)


TRAINED_TEXT, OTHER_TEXT = " (text trained on)", " (other text)"


def by_text_overlap(labels: List[Dict], train_dir: str) -> List[Dict]:
    """The label lines with each speaker renamed SPEAKER + TRAINED_TEXT where train_dir's
    realspeech_train lines that carry phones hold the same text, SPEAKER + OTHER_TEXT where not
    (new dicts; the lines given are left as they are)."""
    trained = {ln["text"].strip() for ln in realspeech.read_labels(train_dir, "realspeech_train")
               if truth_rows(ln) and ln.get("text", "").strip()}
    return [{**ln, "speaker": ln["speaker"] + (TRAINED_TEXT if ln.get("text", "").strip() in trained
                                               else OTHER_TEXT)} for ln in labels]


def pooled(per: Dict) -> Dict:
    """{method: {speaker: scores, "all": scores}}"""
    out = {}
    for m, by in per.items():
        allc = mm.MouthCounts()
        for s, c in by.items():
            if s != GOLD_ROW:
                allc.add(c)
        out[m] = {**{s: c.scores() for s, c in sorted(by.items())}, "all": allc.scores()}
    return out


def table(per: Dict) -> str:
    """One markdown table per measure: speakers as rows, methods as columns."""
    res = pooled(per)
    methods = list(res)
    speakers = sorted({s for r in res.values() for s in r if s not in ("all", GOLD_ROW)})
    speakers += [GOLD_ROW] * any(GOLD_ROW in r for r in res.values()) + ["all"]
    f = lambda v: "-" if v is None else f"{v:.3f}"
    cell = lambda m, s, key: f(res[m].get(s, {}).get(key))
    out = []
    for key, title in MEASURES:
        out += [f"**{title}**", "",
                "| speaker | frames | M/B/P | " + " | ".join(LABELS.get(m, m) for m in methods) + " |",
                "|---|---|---|" + "---|" * len(methods)]
        for s in speakers:
            r0 = next(res[m][s] for m in methods if s in res[m])
            name = "**all**" if s == "all" else s
            out.append(f"| {name} | {r0['frames']} | {r0['bilabials']} | "
                       + " | ".join(cell(m, s, key) for m in methods) + " |")
        out.append("")
    return "\n".join(out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--labels", action="append", default=None, metavar="DIR",
                    help="a label-real folder; repeat for several (default: "
                         + " + ".join(DEFAULT_LABELS) + " where they exist)")
    ap.add_argument("--split", default="realspeech_dev")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--model", default=None)
    ap.add_argument("--previous", default=None, help="the previous model file (method 'previous')")
    ap.add_argument("--json", default=None)
    ap.add_argument("--confusions", action="store_true")
    ap.add_argument("--per-phone", action="store_true",
                    help="the network's pass share and shown visemes per truth phone")
    ap.add_argument("--speaker", default=None, help="only this speaker's utterances (exact name)")
    ap.add_argument("--every", type=int, default=1, metavar="N",
                    help="only every N-th utterance (a quick subset; default 1: all)")
    ap.add_argument("--noise", default=None, metavar="KIND:SNR",
                    help="add noise before scoring, e.g. white:20 (dB against the speech)")
    ap.add_argument("--channel", default=None, metavar="CHANNEL",
                    help="pass the audio through a channel before scoring, one of "
                         f"{', '.join(CHANNEL_SPELLING)} (after --noise)")
    ap.add_argument("--text-overlap", default=None, metavar="DIR",
                    help="split each speaker's row by whether DIR's training lines hold the same "
                         "text (e.g. corpus/realspeech_menardi)")
    a = ap.parse_args(argv)
    try:
        noise = parse_noise(a.noise) if a.noise else None
        channel = parse_channel(a.channel) if a.channel else None
    except ValueError as ex:
        ap.error(str(ex))
    methods = [m for m in a.methods.split(",") if m]
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        ap.error(f"--methods: unknown {', '.join(unknown)}; known: {', '.join(METHODS)}")
    dirs = a.labels or [d for d in DEFAULT_LABELS if os.path.exists(os.path.join(d, "labels.jsonl"))
                        or d == DEFAULT_LABELS[0]]
    if a.every < 1:
        ap.error(f"--every {a.every}: give a whole number >= 1")
    labels = [ln for d in dirs for ln in realspeech.read_labels(d, None if a.split == "all" else a.split)]
    if a.speaker is not None:
        known = sorted({ln["speaker"] for ln in labels})
        labels = [ln for ln in labels if ln["speaker"] == a.speaker]
        if not labels:
            ap.error(f"--speaker {a.speaker!r}: no such speaker in {', '.join(dirs)} "
                     f"({a.split}); known: {', '.join(known[:20])}{' ...' if len(known) > 20 else ''}")
    labels = [ln for ln in labels if truth_rows(ln)][::a.every]
    if a.text_overlap:
        try:
            labels = by_text_overlap(labels, a.text_overlap)
        except FileNotFoundError as ex:
            ap.error(f"--text-overlap: {ex}")
    if "previous" in methods and not a.previous:
        methods.remove("previous")
    if (noise or channel) and "recognised" in methods:
        # its phones are the label build's recognitions of the clean audio: no noise reaches them
        methods.remove("recognised")
        print(f"{'--noise' if noise else '--channel'}: method 'recognised' left out (it reads the "
              f"stored recognitions of the clean audio)", file=sys.stderr)
    if a.per_phone and "network" not in methods:
        ap.error("--per-phone counts the network's frames: keep 'network' in --methods")
    sc = score(labels, methods, a.model, a.confusions, a.previous, noise, channel, a.per_phone)
    print(table(sc.per))
    if sc.phone_pass:
        print("\n**the network per truth phone** (scored frames, the share whose mouth agrees, the "
              "visemes shown)\n\n" + phone_table(sc.phone_pass))
    if sc.confusions:
        print("top failing (phone, dominant viseme) frames:", sc.confusions.most_common(25))
    if sc.false_at:
        print("the network's false closure runs by the phone under them:", sc.false_at.most_common(25))
    if a.json:
        # what the audio went through, so a noisy or band-limited run cannot pass for a clean one
        cond = {"noise": noise._asdict() if noise else None,
                "channel": channel._asdict() if channel else None}
        safe_io.write_text(a.json, json.dumps({"conditions": cond, **pooled(sc.per)}, indent=1))   # atomic
    return 0


if __name__ == "__main__":
    sys.exit(main())
