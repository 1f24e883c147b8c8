"""Real human speech from the shared realspeech folder -> phone labels, one route per utterance.

    visemenet corpus label-real --out corpus/realspeech [--workers 2]

writes `labels.jsonl` there (resumable: utterances already labelled are kept), one line each:
    file, speaker, language, duration, split ("realspeech_dev" or "realspeech_train"),
    route (see ROUTES), text (the words aligned), phones [[ARPAbet, start_s, end_s], ...],
    gold_phones (the transcript's alignment, where a transcript exists, for measuring the
    recognised route), error (why no label; then phones is empty).

Routes (issue 13), chosen per utterance:
  transcript   pocketsphinx forced alignment of the manifest's transcript: the gold labels.
  recognised   no transcript: pocketsphinx word recognition (en-us LM), then forced alignment
               of the recognised words (silver). Wrong words still give phones of a similar
               sound; bench/real_labels.py measures the route against the transcript route on
               the transcribed utterances. Kept only when recognition covers at least
               MIN_SPEECH_SHARE of the utterance with words (filters music, noise, other
               languages).
  espeak_dtw   other languages (no acoustic model here): espeak-ng renders the known text, DTW
               warps its phone boundaries onto the recording (dtw_align.py); silver labels,
               measured against the transcript route on the English gold utterances
               (bench/dtw_route.py, docs/corpus.md).
The shared folder's non-English utterances are not labelled; the Debian voices are:

    visemenet corpus label-real --debian --out corpus/realspeech_debian [--workers 1]

decodes the G.722 prompts of the Debian asterisk-core-sounds-{fr,it,ru,es}-g722 packages with
ffmpeg to 16 kHz WAV under OUT/audio/ and labels each prompt text (core-sounds-LANG.txt) by
espeak_dtw into OUT/labels.jsonl (same line schema, plus licence, dtw_cost, ipa_phones,
rate_wpm). Kept out (phones empty, error says why): prompts shorter than DEBIAN_MIN_S, and
outliers of the warp (apply_cost_rule: dtw_cost high for the prompt's length, a text the
recording does not say or a recording that is not only speech). DEBIAN_DEV_SPEAKER (the
Italian male voice) is the held-out realspeech_dev voice; the others are realspeech_train.

    visemenet corpus label-real --debian --voice asterisk-it-IT-f-Menardi --out corpus/realspeech_menardi

labels one voice of the registry (debian_voices.DEBIAN_VOICES; a voice with `default` False, as
this second Italian voice, only when named) and leaves the folder's other voices' lines. That
voice's package holds 8 kHz WAV prompts and no texts: it speaks its own translations of prompts
whose core-sounds-it.txt texts are another voice's, so each prompt is kept only where its text
fits the audio (text_fit / text_fits, in apply_cost_rule; the line's `text_fit`).

The split is by speaker (DEV_SPEAKERS): no voice of the dev set is ever trained on.
"""
from __future__ import annotations

import csv
import json
import multiprocessing as mp
import os
from typing import Dict, Iterable, List, NamedTuple, Optional, Sequence

import numpy as np

from . import text as textsrc
from .debian_voices import ASTERISK_SOUNDS, DEBIAN_DEV_SPEAKER, DEBIAN_VOICES, DebianVoice  # noqa: F401

REALSPEECH_DIR = os.path.normpath(os.environ.get("VISEMENET_REALSPEECH",
                                os.path.join(os.path.dirname(__file__), "..", "..", "..", "..", "shared",
                                             "data", "realspeech")))
ROUTES = ("transcript", "recognised", "espeak_dtw")
# routes whose labels may be a dev set's truth: gold alignment, and the only route of a language
# without an aligner (the held-out Debian voice)
DEV_ROUTES = ("transcript", "espeak_dtw")
SPLITS = ("realspeech_dev", "realspeech_train")
# Held-out speakers with a transcript (gold truth): two full VCTK speakers (m, f), an American
# author, a 1961 public address, a third of the VCTK speakers with one utterance, Common Voice.
DEV_SPEAKERS = frozenset({
    "VCTK-p226", "VCTK-p228", "MFA-author-michael", "JFK", "VCTK-p230", "VCTK-p243", "VCTK-p254",
    "VCTK-p258", "VCTK-p273", "VCTK-p301", "VCTK-p334", "CommonVoice-en-unknown-22058264",
    "CommonVoice-en-unknown-22058266", "CommonVoice-en-unknown-22058267",
})
MIN_SPEECH_SHARE = 0.4


def manifest(root: str = REALSPEECH_DIR) -> List[Dict]:
    """The shared folder's manifest rows (dicts), with an absolute `path` added."""
    path = os.path.join(root, "manifest.tsv")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no realspeech manifest (set VISEMENET_REALSPEECH to the "
                                f"shared realspeech folder)")
    with open(path, encoding="utf-8", newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    for r in rows:
        r["path"] = os.path.join(root, r["file"])
    return rows


def split_of(speaker: str, dev_speakers=DEV_SPEAKERS) -> str:
    return "realspeech_dev" if speaker in dev_speakers else "realspeech_train"


class Labeller:
    """Both routes with one aligner and one recogniser (pocketsphinx decoders are slow to make)."""

    def __init__(self, dev_speakers=DEV_SPEAKERS):
        from ...align import Aligner, FreshDecoder
        self.aligner = Aligner()
        self.lvcsr = FreshDecoder()
        self.dev_speakers = frozenset(dev_speakers)

    def recognise(self, x: np.ndarray):
        """(recognised words, share of the audio inside recognised words)."""
        from ...align import pcm16
        d = self.lvcsr.decode(pcm16(x))
        if d.hyp() is None:
            return "", 0.0
        words, frames = [], 0
        for s in d.seg():
            if s.word.startswith(("<", "[", "+")) or s.word in ("SIL", "sil"):
                continue
            words.append(s.word.split("(")[0])
            frames += s.end_frame - s.start_frame + 1
        return " ".join(words), frames / 100.0 / max(len(x) / 16000.0, 1e-9)

    def label(self, row: Dict) -> Dict:
        from ...align import AlignmentError
        from ...audio import AudioError, load
        out = {"file": row["file"], "path": os.path.abspath(row["path"]),
               "speaker": row["speaker_id"], "language": row["language"],
               "duration": float(row["duration_s"]),
               "split": split_of(row["speaker_id"], self.dev_speakers),
               "route": None, "text": "", "phones": [], "gold_phones": [], "error": ""}
        try:
            x = load(row["path"]).samples
        except AudioError as ex:
            out["error"] = str(ex)
            return out
        text = row.get("transcript", "").strip()
        if text:
            try:
                out["gold_phones"] = _rows(self.aligner.align(x, text))
            except AlignmentError as ex:
                out["error"] = f"transcript: {ex}"
        hyp, share = self.recognise(x)
        out["recognised_text"], out["speech_share"] = hyp, round(share, 3)
        if out["gold_phones"]:
            out.update(route="transcript", text=text, phones=out["gold_phones"])
            if hyp:    # the recognised route too, to measure it against the gold labels
                try:
                    out["recognised_phones"] = _rows(self.aligner.align(x, hyp))
                except AlignmentError:
                    out["recognised_phones"] = []
            return out
        if not hyp or share < MIN_SPEECH_SHARE:
            out["error"] = out["error"] or f"recognised: speech share {share:.2f} < {MIN_SPEECH_SHARE}"
            return out
        try:
            out.update(route="recognised", text=hyp, phones=_rows(self.aligner.align(x, hyp)))
        except AlignmentError as ex:
            out["error"] = f"recognised: {ex}"
        return out


def _rows(phones) -> List[list]:
    return [[p.label, round(p.start, 3), round(p.end, 3)] for p in phones]


def audio_path(line: Dict) -> str:
    """The audio file of a label line (lines written before `path` was recorded: the shared folder)."""
    return line.get("path") or os.path.join(REALSPEECH_DIR, line["file"])


TELEPHONE_RATE = 8000          # a recording at this rate or below is telephone band already


def augmentation_source(line: Dict) -> str:
    """The augment.draw source of a label line's recording: "telephone" where its file's sample
    rate is TELEPHONE_RATE or less (the second Italian voice's 8 kHz prompts: no telephone band
    or low-pass again), else "wideband" (16 kHz recordings, the G.722 voices' 7 kHz band)."""
    import soundfile as sf
    try:
        rate = sf.info(audio_path(line)).samplerate
    except RuntimeError as ex:          # libsndfile's "not a sound file" / missing file
        raise FileNotFoundError(f"{audio_path(line)}: {ex}; relabel (visemenet corpus label-real)")
    return "telephone" if rate <= TELEPHONE_RATE else "wideband"


def phones_of(rows: Iterable[list]):
    """[[label, start, end], ...] -> [Phone] (ARPAbet)."""
    from ...phones import Phone
    return [Phone(a, float(b), float(c), "arpabet") for a, b, c in rows]


_worker: Dict = {}


def _label_one(args) -> Dict:
    row, dev_speakers = args
    if "l" not in _worker:
        _worker["l"] = Labeller(dev_speakers)
    return _worker["l"].label(row)


def truth_rows(line: Dict) -> List[list]:
    """The truth alignment of a label line for the kit's measures: its gold_phones (transcript
    route), or an espeak_dtw line's own phones (silver); [] for a line with neither."""
    if line.get("gold_phones"):
        return line["gold_phones"]
    return line["phones"] if line.get("route") == "espeak_dtw" else []


def read_labels(out_dir: str, split: Optional[str] = None) -> List[Dict]:
    """Label lines of labels.jsonl (of one split, or all), in file order."""
    path = os.path.join(out_dir, "labels.jsonl")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{path}: no real-speech labels (run `visemenet corpus label-real "
                                f"--out {out_dir}` first)")
    with open(path, encoding="utf-8") as f:
        lines = [json.loads(ln) for ln in f if ln.endswith("\n")]
    return [ln for ln in lines if split is None or ln["split"] == split]


def label_all(out_dir: str, workers: int = 2, root: str = REALSPEECH_DIR, log=print,
              limit: Optional[int] = None, dev_speakers=DEV_SPEAKERS) -> List[Dict]:
    """Label every English utterance of the shared folder into out_dir/labels.jsonl (resumes)."""
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "labels.jsonl")
    done = {ln["file"] for ln in read_labels(out_dir)} if os.path.exists(path) else set()
    rows = [r for r in manifest(root) if r["language"] == "en" and r["file"] not in done]
    # transcribed utterances first: they are the gold labels (the dev set and the route check)
    rows.sort(key=lambda r: not r.get("transcript", "").strip())
    rows = rows[:limit] if limit is not None else rows
    log(f"label-real: {len(done)} labelled, {len(rows)} to go with {workers} workers")
    with open(path, "a", encoding="utf-8") as f:
        jobs = [(r, frozenset(dev_speakers)) for r in rows]
        results = (map(_label_one, jobs) if workers <= 1 else
                   mp.get_context("fork").Pool(workers).imap_unordered(_label_one, jobs))
        for i, r in enumerate(results):
            f.write(json.dumps(r, ensure_ascii=False) + "\n")
            f.flush()
            if (i + 1) % 20 == 0:
                log(f"label-real: {i + 1}/{len(rows)}")
    return read_labels(out_dir)



# ----------------------------------------------------------------------------------------------
# Debian asterisk voices in other languages (route espeak_dtw)
# the voices' registry lives in debian_voices.py (light: the CLI's help reads it at start-up)
DEBIAN_MIN_S = 0.5            # prompts shorter than this (single words) are kept out
COST_MADS = 3.0               # dtw_cost outlier: residual above median + COST_MADS x 1.4826 x MAD


def debian_prompts(voice: DebianVoice) -> List[Dict]:
    """(name, audio path, text) of the voice's prompts that have speech text and a sound file
    (skipped: texts in brackets or wholly in parentheses, the silence/ files). The texts are
    core-sounds-LANG.txt's, LANG = voice.texts or its language. A check_text voice's prompts also
    get `other_text`: the text nearest in length (characters; then by name) that differs from
    theirs, the wrong text text_fit holds the right one against."""
    import re
    lang = voice.texts or voice.language
    txt = f"/usr/share/doc/asterisk-core-sounds-{lang}/core-sounds-{lang}.txt.gz"
    folder = os.path.join(ASTERISK_SOUNDS, voice.folder)
    if not os.path.exists(txt) or not os.path.isdir(folder):
        need = f"{voice.package} asterisk-core-sounds-{lang}" + (" ffmpeg" if voice.audio == "g722" else "")
        raise FileNotFoundError(f"{voice.package}: prompts or texts missing ({folder}, {txt}): "
                                f"apt-get install {need} (the texts are in the second package), "
                                f"or leave the voice out (label-real --debian --voice SPEAKER)")
    out = []
    for name, text in textsrc.asterisk_prompt_lines(txt):
        path = os.path.join(folder, f"{name}.{voice.audio}")
        # no speech text: "[ascending tones]", "(beep)", "(10 secondi di silenzio)", silence/N
        if (not text or "[" in text or re.fullmatch(r"\(.*\)", text) or name.startswith("silence/")
                or not os.path.exists(path)):
            continue
        out.append({"name": name, "audio": path, "text": text})
    return with_other_texts(out) if voice.check_text else out


def with_other_texts(prompts: List[Dict]) -> List[Dict]:
    """Each prompt (name, text) gets `other_text`: the text nearest its own in length
    (characters; ties by name) that differs from it; none where every text is the same."""
    for p in prompts:
        others = [q for q in prompts if q["text"] != p["text"]]
        if others:
            p["other_text"] = min(others, key=lambda q: (abs(len(q["text"]) - len(p["text"])),
                                                         q["name"]))["text"]
    return prompts


def decode_g722(src: str, dst: str) -> None:
    """G.722 -> 16 kHz mono 16-bit WAV with ffmpeg, written atomically (temp file, os.replace)."""
    import shutil
    import subprocess
    import tempfile
    if not shutil.which("ffmpeg"):
        raise FileNotFoundError("ffmpeg not found: apt-get install ffmpeg (it decodes G.722)")
    os.makedirs(os.path.dirname(dst), exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=os.path.dirname(dst), prefix="." + os.path.basename(dst), suffix=".tmp")
    os.close(fd)
    try:
        r = subprocess.run(["ffmpeg", "-nostdin", "-hide_banner", "-loglevel", "error", "-y", "-f", "g722",
                            "-i", src, "-ar", "16000", "-ac", "1", "-c:a", "pcm_s16le", "-f", "wav", tmp],
                           capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            raise RuntimeError(f"ffmpeg could not decode {src}: {r.stderr.strip()[:300]}")
        os.replace(tmp, dst)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def label_debian_one(voice: DebianVoice, prompt: Dict, out_dir: str,
                     dev_speaker: str = DEBIAN_DEV_SPEAKER) -> Dict:
    """One Debian prompt -> its label line (G.722 decoded under out_dir/audio/LANG/; a wav voice's
    line points at its file as installed). A check_text voice's line gets `text_fit`
    (TextFit fields), which apply_cost_rule reads."""
    from ...audio import AudioError, load
    from . import dtw_align
    if voice.audio == "wav":
        wav = prompt["audio"]
    else:
        wav = os.path.join(out_dir, "audio", voice.language, prompt["name"] + ".wav")
    out = {"file": f"{voice.folder}/{prompt['name']}", "path": os.path.abspath(wav),
           "speaker": voice.speaker, "language": voice.language, "duration": 0.0,
           "split": "realspeech_dev" if voice.speaker == dev_speaker else "realspeech_train",
           "route": dtw_align.ROUTE, "text": prompt["text"], "phones": [], "gold_phones": [],
           "error": "", "licence": voice.licence, "source": voice.package, "dtw_phones": [],
           "ipa_phones": [], "dtw_cost": None, "rate_wpm": None}
    try:
        if not os.path.exists(wav) and voice.audio != "wav":
            decode_g722(prompt["audio"], wav)
        x = load(wav).samples
    except (RuntimeError, AudioError, OSError) as ex:
        out["error"] = str(ex)
        return out
    out["duration"] = round(len(x) / 16000.0, 3)
    if out["duration"] < DEBIAN_MIN_S:
        out["error"] = f"shorter than {DEBIAN_MIN_S} s"
        return out
    try:
        al = dtw_align.align(x, prompt["text"], voice.language)
        if voice.check_text:
            fit = text_fit(x, al, prompt.get("other_text", ""), voice.language)
    except dtw_align.DtwError as ex:
        out["error"] = f"espeak_dtw: {ex}"
        return out
    out.update(dtw_phones=_rows(al.phones), ipa_phones=_rows(al.ipa), dtw_cost=round(al.cost, 4),
               rate_wpm=al.rate_wpm)
    if voice.check_text:
        out["text_fit"] = fit._asdict()
    return out


# ----------------------------------------------------------------------------------------------
# A voice that speaks another voice's texts (DebianVoice.check_text): does the text fit?
# The DTW cost alone cannot tell a text from a wrong one of its length (docs/model.md round 19);
# the network's mouths can: against the labels of the right text they agree at a median 0.80,
# against a wrong text's at 0.58 (40 Menardi prompts, round 31).
TEXT_AGREE_MIN = 0.7          # the network's shape agreement with the text's labels, at least
TEXT_AGREE_GAP = 0.1          # and this much above its agreement with the other text's labels


class TextFit(NamedTuple):
    """How well a prompt's text fits its audio, held against another prompt's text (a label
    line's `text_fit`, as a dict)."""
    agreement: float          # shape agreement (mouth_measures) of the network's curves (the
                              # packaged model unless text_fit is given another) with the text's
                              # espeak_dtw labels
    other_agreement: float    # the same with the other text's labels (-1: no other text, or
                              # one espeak_dtw cannot align)
    cost: float               # the text's DTW cost (dtw_align.DtwAlignment.cost)
    other_cost: Optional[float]  # the other text's (None where other_agreement is -1)
    model: str                # sha256 of the network's weights (the labels depend on it)


def text_fit(x: np.ndarray, al, other_text: str, language: str,
             model: Optional[str] = None) -> TextFit:
    """x: 16 kHz samples; al: dtw_align.align(x, text, language). The network (a model file, or
    the packaged model) runs once; the other text is aligned as the text was."""
    from ... import mouth_measures as mm, pipeline
    from . import dtw_align
    m = pipeline.get_engine(model).model      # cached: the file is read once, not per prompt
    dense = pipeline.animate(x, 16000, model=model, keys=False).dense
    agree = lambda a: mm.measure_curves(phones_of(_rows(a.phones)), dense).scores()["shape"] or 0.0
    try:
        other = dtw_align.align(x, other_text, language) if other_text else None
    except dtw_align.DtwError:          # the other text not alignable: nothing to hold against
        other = None
    return TextFit(round(agree(al), 4), round(agree(other), 4) if other else -1.0,
                   round(al.cost, 4), round(other.cost, 4) if other else None,
                   m.meta.get("sha256") or "")


def text_fits(fit: Dict) -> bool:
    """A label line's text_fit passes: the network agrees with the text's labels at
    TEXT_AGREE_MIN and TEXT_AGREE_GAP more than with the other text's (an other_agreement of -1,
    no other text, leaves TEXT_AGREE_MIN alone to decide). The costs are recorded, not ruled on:
    a right and a wrong text often warp within 1% of each other. Known limit: the other text is
    the nearest in length, sometimes a sibling prompt worded almost alike ("per ridurre il
    volume" against "per alzare il volume"), which a right text cannot beat by the gap."""
    return (fit["agreement"] >= TEXT_AGREE_MIN
            and fit["agreement"] - fit["other_agreement"] >= TEXT_AGREE_GAP)


def apply_cost_rule(lines: List[Dict]) -> List[Dict]:
    """Per speaker: phones = dtw_phones unless the warp is an outlier. The DTW cost falls with
    the length of a prompt (edges and pauses weigh more in a short one), so the rule is on the
    residual of a straight-line least-squares fit of dtw_cost on log(duration) over the voice's
    prompts: residual above median + COST_MADS x 1.4826 x MAD of the residuals -> kept out.
    Idempotent (reads dtw_phones and dtw_cost only)."""
    by: Dict[str, List[Dict]] = {}
    for ln in lines:
        if ln.get("dtw_cost") is not None:
            by.setdefault(ln["speaker"], []).append(ln)
    for spk, group in by.items():
        c = np.array([ln["dtw_cost"] for ln in group], np.float64)
        d = np.log(np.maximum([ln["duration"] for ln in group], 1e-3))
        design = np.vstack([np.ones_like(d), d]).T
        coef = np.linalg.lstsq(design, c, rcond=None)[0] if len(group) >= 3 else np.array([c.mean(), 0.0])
        resid = c - design @ coef
        med = float(np.median(resid))
        limit = med + COST_MADS * 1.4826 * float(np.median(np.abs(resid - med)))
        for ln, r in zip(group, resid):
            if len(group) >= 3 and r > limit:
                ln["phones"] = []
                ln["error"] = (f"dtw_cost {ln['dtw_cost']:.3f} is an outlier for its length (residual "
                               f"{r:.3f} above the voice's limit {limit:.3f})")
            elif ln.get("text_fit") and not text_fits(ln["text_fit"]):
                f = ln["text_fit"]
                ln["phones"] = []
                ln["error"] = (f"its text does not fit the audio: the network agrees {f['agreement']:.2f} "
                               f"with its labels, {f['other_agreement']:.2f} with another text's "
                               f"(at least {TEXT_AGREE_MIN} and {TEXT_AGREE_GAP} more are needed)")
            else:
                ln["phones"], ln["error"] = ln["dtw_phones"], ""
    return lines


def _write_lines(path: str, lines: List[Dict]) -> None:
    from ...safe_io import atomic_write
    with atomic_write(path) as f:
        for ln in lines:
            f.write(json.dumps(ln, ensure_ascii=False) + "\n")


def _debian_job(args) -> Dict:
    voice, prompt, out_dir, dev_speaker = args
    return label_debian_one(voice, prompt, out_dir, dev_speaker)


def label_debian(out_dir: str, workers: int = 1, log=print, voices: Sequence[DebianVoice] = DEBIAN_VOICES,
                 limit: Optional[int] = None, dev_speaker: str = DEBIAN_DEV_SPEAKER) -> List[Dict]:
    """Label the Debian voices into out_dir/labels.jsonl (resumes; the file is rewritten
    atomically every 25 utterances and at the end, with the cost rule applied)."""
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "labels.jsonl")
    prompts = {v: debian_prompts(v) for v in voices}
    wanted = {f"{v.folder}/{p['name']}" for v, ps in prompts.items() for p in ps}
    # lines of these voices' prompts the code no longer labels (e.g. a no-speech rule added) are
    # dropped; other voices' lines are kept (apply_cost_rule runs over them again, as on every
    # resume)
    mine = {v.speaker for v in voices}
    lines = [ln for ln in (read_labels(out_dir) if os.path.exists(path) else [])
             if ln["file"] in wanted or ln["speaker"] not in mine]
    done = {ln["file"] for ln in lines}
    jobs = []
    for v in voices:
        ps = [p for p in prompts[v] if f"{v.folder}/{p['name']}" not in done]
        jobs += [(v, p, out_dir, dev_speaker) for p in (ps[:limit] if limit is not None else ps)]
    log(f"label-real --debian: {len(done)} labelled, {len(jobs)} to go with {workers} workers")
    results = (map(_debian_job, jobs) if workers <= 1 else
               mp.get_context("fork").Pool(workers).imap_unordered(_debian_job, jobs))
    for i, r in enumerate(results):
        lines.append(r)
        if (i + 1) % 25 == 0:
            _write_lines(path, apply_cost_rule(lines))
            log(f"label-real --debian: {i + 1}/{len(jobs)}")
    _write_lines(path, apply_cost_rule(lines))
    return read_labels(out_dir)
