"""`visemenet corpus build`: the training corpus, offline and reproducible from one command.

Layout of DIR (the shard format the training code reads):
  plan.json                 every utterance to render (voice, text, rate, pitch, augmentation),
                            drawn from the seed alone; a resumed build checks it matches
  shards/shard_XXXXX.npz    feats f32 (N,65), groups i8 (N,), rig f16 (N,31), act u8 (N,29),
                            lmk f16 (N,76), utt_offsets i64 (n+1,), utt_ids str (n,)
  shards/shard_XXXXX.jsonl  the manifest lines of that shard (written after its .npz)
  manifest.jsonl            one line per utterance of every finished shard (appended as shards
                            finish, rewritten in shard order at the end)
  summary.json              hours/voices/languages/group coverage per split, wall time, seed,
                            licences, split definitions
Shards are written to a temporary name and renamed, so a reader never sees half a shard; a
killed build resumes where it stopped (finished shards are kept). Each utterance draws its
randomness from (seed, utterance index) only, so the result does not depend on the worker count
or the order shards finish in.
"""
from __future__ import annotations

import json
import multiprocessing as mp
import os
import random
import sys
import time
from collections import Counter, defaultdict
from typing import Dict, Iterable, List, Optional, Sequence, Union

import numpy as np

from ... import features
from ...audio import SAMPLE_RATE
from ...phones import Phone, group_track
from ...schema import N_CHANNELS, N_GROUPS, N_RIG, PHONEME_GROUPS, PhoneSetError
from . import augment, text as textsrc, voices as voicesrc

PLAN_VERSION = 1
SHARD_SECONDS = 1800.0           # ~30 min of audio per shard (estimated while planning)
SPLITS = ("train", "test_voices", "test_texts", "real_dev", "real_train", "realspeech_dev",
          "realspeech_train")
RATE_RANGE = (0.8, 1.35)         # speaking-rate factor (>1 faster), log-uniform
PITCH_RANGE = (-3.0, 3.0)        # semitones relative to the voice
P_GRID = 0.25                    # share of English utterances from the GRID grammar
TEST_VOICE_SHARE = 0.08          # test_voices hours relative to the training hours
TEST_TEXT_SHARE = 0.05
REAL_DEV_FRACTION = 0.3          # of the asterisk prompts (by name hash), never trained on
ASTERISK_DIR = "/usr/share/asterisk/sounds/en"
ASTERISK_TEXTS = ("/usr/share/doc/asterisk-core-sounds-en/core-sounds-en.txt.gz",
                  "/usr/share/doc/asterisk-core-sounds-en/core-sounds-en.txt")
SPLIT_DOC = {
    "train": "the training voices of the build's voice groups (voices.py; listed under `voices`) "
             "reading training texts; augmented",
    "test_voices": "held-out voices never in training (voices.py *_TEST; listed under `voices`) "
                   "reading training-pool texts; half clean, half augmented",
    "test_texts": "training voices reading held-out texts (a fixed 5% of all texts by SHA-1 hash, "
                  "never read in train); half clean, half augmented",
    "real_dev": "Debian asterisk prompts (one real US female voice, 8 kHz) with pocketsphinx "
                "alignments, 30% of the prompts by name hash; as recorded, never trained on",
    "real_train": "the other 70% of the asterisk prompts: as recorded plus one augmented copy",
    "realspeech_dev": "held-out speakers of the shared realspeech folder (corpus/realspeech.py "
                      "DEV_SPEAKERS) with their transcripts force-aligned; as recorded, never "
                      "trained on",
    "realspeech_train": "the other realspeech speakers, labelled by route (transcript alignment, "
                        "or recognition then alignment): as recorded plus one augmented copy",
}


class CorpusError(ValueError):
    """A build that cannot go on (names the folder/file and the problem)."""


# ----------------------------------------------------------------------------------------------
# planning
def _est_seconds(text: str, rate: float) -> float:
    """Rough spoken duration (s) of a text, for planning hours; measured: 0.5 s + 50 ms/char."""
    return (0.5 + 0.05 * len(text)) / rate


def _rate_pitch(rng: random.Random):
    r = float(np.exp(rng.uniform(np.log(RATE_RANGE[0]), np.log(RATE_RANGE[1]))))
    return round(r, 4), round(rng.uniform(*PITCH_RANGE), 2)


class _TextCursor:
    """Per-language shuffled text pools, drawn without replacement (wrapping when used up)."""

    def __init__(self, seed: int, held_out: bool):
        self.seed, self.held_out = seed, held_out
        self.pools: Dict[str, List] = {}
        self.pos: Dict[str, int] = {}
        self.rng = random.Random(f"{seed}-grid-{held_out}")

    def _next(self, key: str, items_fn):
        if key not in self.pools:
            items = list(items_fn())
            random.Random(f"{self.seed}-{key}-{self.held_out}").shuffle(items)
            if not items:
                raise CorpusError(f"no texts for {key} ({'held-out' if self.held_out else 'train'})")
            self.pools[key], self.pos[key] = items, 0
        items, i = self.pools[key], self.pos[key]
        self.pos[key] = i + 1
        return items[i % len(items)]

    def take(self, language: str):
        ho = self.held_out
        if language == "en" and self.rng.random() < P_GRID:
            return self._next("grid", lambda: [t for t in textsrc.grid_texts()
                                              if textsrc.is_held_out_text(t.text) == ho])
        return self._next(language, lambda: [t for t in textsrc.fortune_texts(language)
                                            if textsrc.is_held_out_text(t.text) == ho])


def asterisk_prompts() -> List[Dict]:
    """(name, wav path, text) of every asterisk prompt that has speech and a wav file."""
    src = next((p for p in ASTERISK_TEXTS if os.path.exists(p)), None)
    if src is None:
        raise CorpusError(f"asterisk prompt texts not found ({ASTERISK_TEXTS[0]}): install the "
                          f"Debian package asterisk-core-sounds-en")
    out = []
    for name, txt in textsrc.asterisk_prompt_lines(src):
        wav = os.path.join(ASTERISK_DIR, name + ".wav")
        # "[beep]"-style entries and the "N seconds of silence" files have no speech
        if not txt or "[" in txt or "of silence" in txt or not os.path.exists(wav):
            continue
        out.append({"name": name, "wav": wav, "text": txt})
    if not out:
        raise CorpusError(f"no asterisk prompt wavs under {ASTERISK_DIR}: install "
                          f"asterisk-core-sounds-en-wav")
    return out


def _tts_spec(voice, item, rng: random.Random, split: str, clean: bool) -> Dict:
    rate, pitch = _rate_pitch(rng)
    aug = augment.draw(np.random.default_rng(rng.getrandbits(63)))
    if clean:
        aug = {k: v for k, v in aug.items() if k in ("floor_dbfs", "floor_seed")}
        aug["gain"] = {"kind": "normal", "level_dbfs": -20.0}
    return {"kind": "tts", "split": split, "engine": voice.engine, "voice": voice.voice,
            "variant": voice.variant, "language": voice.language, "text": item.text,
            "text_source": item.source, "rate_factor": rate, "pitch": pitch, "augmentation": aug,
            "est_s": round(_est_seconds(item.text, rate * aug.get("tempo", 1.0)), 2)}


def _voices_tiny(vs: Sequence, per_group: int) -> List:
    seen: Counter = Counter()
    out = []
    for v in vs:
        key = voicesrc.group_of(v)
        if seen[key] < per_group:
            seen[key] += 1
            out.append(v)
    return out


def _label_dirs(real_labels) -> List[str]:
    """--real-labels: one folder (str) or several (list) -> list of folders."""
    if not real_labels:
        return []
    return [real_labels] if isinstance(real_labels, str) else list(real_labels)


def _realspeech_specs(real_labels, rng: random.Random, tiny: bool, degraded_copies: int = 0,
                      degraded_rng: Optional[random.Random] = None) -> Dict[str, List[Dict]]:
    """realspeech_dev / realspeech_train specs from `visemenet corpus label-real` folders (one
    or several, in order); a speaker may not be dev in one folder and train in another. Each
    training utterance comes clean, once augmented (augment.draw, from rng) and degraded_copies
    more times degraded (augment.draw_degraded, from degraded_rng: a stream of their own, so the
    other copies are those of a build without them)."""
    from . import realspeech
    out: Dict[str, List[Dict]] = {s: [] for s in realspeech.SPLITS}
    lines = [ln for d in _label_dirs(real_labels) for ln in realspeech.read_labels(d)]
    splits_of: Dict[str, set] = {}
    for ln in lines:
        splits_of.setdefault(ln["speaker"], set()).add(ln["split"])
    both = sorted(s for s, v in splits_of.items() if len(v) > 1)
    if both:
        raise CorpusError(f"speakers in both realspeech splits across --real-labels folders: "
                          f"{', '.join(both[:5])}: relabel so each speaker is in one split")
    for ln in lines:
        if not ln["phones"] or (tiny and len(out[ln["split"]]) >= 2):
            continue
        if ln["split"] == "realspeech_dev" and ln["route"] not in realspeech.DEV_ROUTES:
            continue         # the dev set's truth: gold alignments, or the only route of a language
        base = {"kind": "realspeech", "engine": "human", "voice": ln["speaker"], "variant": "",
                "language": ln["language"], "text": ln["text"], "text_source": ln["route"],
                "wav": realspeech.audio_path(ln), "prompt": ln["file"],
                "phones": ln["phones"], "rate_factor": 1.0, "pitch": 0.0,
                "est_s": round(float(ln["duration"]), 2)}
        out[ln["split"]].append(dict(base, split=ln["split"], augmentation={}))
        if ln["split"] == "realspeech_train":
            aug = augment.draw(np.random.default_rng(rng.getrandbits(63)),
                               source=realspeech.augmentation_source(ln))
            out[ln["split"]].append(dict(base, split=ln["split"], augmentation=aug,
                                         est_s=round(base["est_s"] / aug.get("tempo", 1.0), 2)))
            for _ in range(degraded_copies):
                deg = augment.draw_degraded(np.random.default_rng(degraded_rng.getrandbits(63)))
                out[ln["split"]].append(dict(base, split=ln["split"], augmentation=deg))
    return out


def make_plan(seed: int, hours: float, tiny: bool = False,
              real_labels: Union[None, str, Sequence[str]] = None,
              pause_bank: Optional[str] = None,
              voice_groups: Sequence[str] = voicesrc.DEFAULT_GROUPS,
              degraded_copies: int = 0) -> Dict:
    """Every utterance of the corpus, from the seed alone. tiny: a few utterances per engine.
    real_labels: a `corpus label-real` folder (or a list of them); their utterances become the
    realspeech splits. pause_bank: a `corpus label-real` folder whose training speakers' pause
    noises (pause_bank.py) go into augment.P_REAL_NOISE of the noisy pauses of the TTS training
    utterances (not the 8 kHz asterisk prompts: a wideband clip there would be a cue of its own;
    the evaluation splits stay as without it). voice_groups: the TTS voice groups
    (voices.GROUP_SHARE's names, any order); any other set than voices.DEFAULT_GROUPS makes an
    add-on corpus of those voices without the asterisk prompts, which the main corpus already holds
    (the realspeech splits still come with real_labels). degraded_copies: more copies of each
    realspeech_train utterance, each noisy or band-limited (_realspeech_specs; needs real_labels)."""
    if degraded_copies < 0:
        raise CorpusError(f"--degraded-copies {degraded_copies}: give 0 or more copies")
    if degraded_copies and not real_labels:
        raise CorpusError(f"--degraded-copies {degraded_copies} copies the real training utterances: "
                          f"add --real-labels DIR (a `corpus label-real` folder)")
    try:
        voice_groups = voicesrc.normalise_groups(voice_groups)
    except ValueError as ex:
        raise CorpusError(f"--voice-groups: {ex}") from None
    add_on = voice_groups != list(voicesrc.DEFAULT_GROUPS)
    only_real = hours == 0 and bool(real_labels) and not tiny
    if not tiny and not hours > 0 and not only_real:
        raise CorpusError(f"--hours must be positive (or 0 with --real-labels: only the realspeech "
                          f"splits), got {hours}")
    rng = random.Random(seed)
    train_v, test_v = voicesrc.train_voices(voice_groups), voicesrc.test_voices(voice_groups)
    if tiny:
        train_v, test_v = _voices_tiny(train_v, 2), _voices_tiny(test_v, 1)
    specs: Dict[str, List[Dict]] = {s: [] for s in SPLITS}
    cur_train, cur_test = _TextCursor(seed, False), _TextCursor(seed, True)

    def fill(vs, split, seconds_of, cursor, clean_p):
        for v in vs:
            budget, got = seconds_of(v), 0.0
            while got < budget:
                s = _tts_spec(v, cursor.take(v.language), rng, split, rng.random() < clean_p)
                specs[split].append(s)
                got += s["est_s"]

    if only_real:
        pass
    elif tiny:
        fill(train_v, "train", lambda v: 1e-9, cur_train, 0.0)
        fill(train_v, "train", lambda v: 1e-9, cur_train, 0.0)        # 2 per voice
        fill(test_v, "test_voices", lambda v: 1e-9, cur_train, 0.5)
        fill(train_v[:3], "test_texts", lambda v: 1e-9, cur_test, 0.5)
    else:
        share = voicesrc.hour_shares(train_v)
        total = hours * 3600.0
        fill(train_v, "train", lambda v: total * share[v.name], cur_train, 0.0)
        fill(test_v, "test_voices", lambda v: total * TEST_VOICE_SHARE / len(test_v), cur_train, 0.5)
        fill(train_v, "test_texts", lambda v: total * TEST_TEXT_SHARE / len(train_v), cur_test, 0.5)
    prompts = [] if only_real or add_on else asterisk_prompts()
    if tiny:
        prompts = [p for p in prompts if 6 <= len(p["text"].split()) <= 12][:6]
    for p in prompts:
        dev = (textsrc.text_hash(p["name"]) % 1000) < REAL_DEV_FRACTION * 1000
        if tiny:
            dev = prompts.index(p) % 2 == 0
        base = {"kind": "real", "engine": "human", "voice": "asterisk_allison", "variant": "",
                "language": "en", "text": p["text"], "text_source": "asterisk",
                "wav": p["wav"], "prompt": p["name"], "rate_factor": 1.0, "pitch": 0.0,
                "est_s": round(_est_seconds(p["text"], 1.0), 2)}
        if dev:
            specs["real_dev"].append(dict(base, split="real_dev", augmentation={}))
        else:
            specs["real_train"].append(dict(base, split="real_train", augmentation={}))
            aug = augment.draw(np.random.default_rng(rng.getrandbits(63)), source="telephone")
            specs["real_train"].append(dict(base, split="real_train", augmentation=aug,
                                            est_s=round(base["est_s"] / aug.get("tempo", 1.0), 2)))
    if real_labels:
        specs.update(_realspeech_specs(real_labels, rng, tiny, degraded_copies,
                                       random.Random(f"{seed}-degraded")))
    bank_info = None
    if pause_bank:
        from .pause_bank import bank, fingerprint
        pause_bank = os.path.normpath(pause_bank)
        clips = bank(pause_bank)
        bank_info = {"dir": pause_bank, "clips": len(clips), "sha256": fingerprint(clips)}
        for s in specs["train"]:
            m = s["augmentation"].get("mouth_noises")
            if m is not None:
                m.update(bank=pause_bank, real_share=augment.P_REAL_NOISE)
    # shards: one split each, utterances shuffled so a shard mixes voices
    shards_by_split: Dict[str, List[List[Dict]]] = {}
    for split in SPLITS:
        items = specs[split]
        random.Random(f"{seed}-shuffle-{split}").shuffle(items)
        chunks, cur, acc = [], [], 0.0
        limit = 60.0 if tiny else SHARD_SECONDS
        for s in items:
            cur.append(s)
            acc += s["est_s"]
            if acc >= limit:
                chunks.append(cur)
                cur, acc = [], 0.0
        if cur:
            chunks.append(cur)
        shards_by_split[split] = chunks
    # order: two training shards first (training can start), then the evaluation splits
    order = []
    tr = shards_by_split["train"]
    order += [("train", c) for c in tr[:2]]
    order += [("realspeech_train", c) for c in shards_by_split["realspeech_train"]]
    for split in ("real_dev", "realspeech_dev", "test_voices", "test_texts"):
        order += [(split, c) for c in shards_by_split[split]]
    order += [("train", c) for c in tr[2:]]
    order += [("real_train", c) for c in shards_by_split["real_train"]]
    shards = []
    n = 0
    for k, (split, chunk) in enumerate(order):
        for s in chunk:
            s["index"] = n
            s["id"] = (f"{split}-{n:06d}-{s['engine']}-{s['voice']}"
                       f"{'+' + s['variant'] if s['variant'] else ''}")
            n += 1
        shards.append({"index": k, "split": split, "utts": chunk})
    return {"version": PLAN_VERSION, "seed": seed, "hours": hours, "tiny": tiny,
            "real_labels": (lambda d: d[0] if len(d) == 1 else (d or None))(_label_dirs(real_labels)),
            "pause_bank": bank_info, "voice_groups": voice_groups,
            "degraded_copies": degraded_copies, "n_utts": n, "shards": shards}


# ----------------------------------------------------------------------------------------------
# rendering
_worker_state: Dict = {}


def _aligner():
    if "aligner" not in _worker_state:
        from ...align import Aligner
        _worker_state["aligner"] = Aligner()
    return _worker_state["aligner"]


def _real_phones(spec: Dict):
    """(16 kHz samples, pocketsphinx phones) of one asterisk prompt, cached per worker."""
    from ...audio import load
    cache = _worker_state.setdefault("real", {})
    key = spec["wav"]
    if key not in cache:
        x = load(spec["wav"]).samples
        cache.clear()        # a prompt's copies are planned next to each other only by chance
        cache[key] = (x, _aligner().align(x, spec["text"]))
    return cache[key]


def _targets(phones: Sequence[Phone], audio: np.ndarray, clean: np.ndarray) -> Dict[str, np.ndarray]:
    from ...procedural.animator import animate
    from ...landmarks import rig_to_landmarks
    feats = features.compute(audio)
    T = feats.shape[0]
    anim = animate(phones, clean, SAMPLE_RATE, n_frames=T)
    dense = np.asarray(anim.dense, np.float32)
    if dense.shape != (T, N_CHANNELS):
        raise CorpusError(f"animator gave dense {dense.shape}, expected {(T, N_CHANNELS)}")
    groups = group_track(phones, T)
    return {"feats": feats.astype(np.float32), "groups": groups.astype(np.int8),
            "rig": dense.astype(np.float16), "act": (np.asarray(anim.activations) > 0.5).astype(np.uint8),
            "lmk": np.asarray(rig_to_landmarks(dense), np.float32).astype(np.float16)}


def render_utterance(spec: Dict, rendering=None, keep_audio: bool = False) -> Dict:
    """One utterance -> its arrays and manifest line. `rendering`: the TTS output when the caller
    already synthesised it (festival renders a shard's sentences in one process)."""
    from ..tts import Voice, scale_phones, sox_tempo_pitch, synthesize
    aug = spec["augmentation"]
    if spec["kind"] == "real":
        x, phones = _real_phones(spec)
        controls = {}
    elif spec["kind"] == "realspeech":
        from ...audio import load
        from .realspeech import phones_of
        x, phones, controls = load(spec["wav"]).samples, phones_of(spec["phones"]), {}
    else:
        r = rendering or synthesize(Voice(spec["engine"], spec["voice"], spec["variant"],
                                          spec["language"]), spec["text"], spec["rate_factor"],
                                    spec["pitch"])
        x, phones, controls = r.samples, r.phones, r.controls
    if aug.get("tempo") or aug.get("pitch_cents"):
        n0 = len(x)
        x = sox_tempo_pitch(x, SAMPLE_RATE, aug.get("tempo", 1.0), aug.get("pitch_cents", 0.0))
        phones = scale_phones(phones, len(x) / n0, len(x) / SAMPLE_RATE)
    if aug:
        audio, clean = augment.apply(x, aug, augment.pauses(phones, len(x) / SAMPLE_RATE))
    else:
        audio, clean = x, x
    arrays = _targets(phones, audio, clean)
    line = {k: spec[k] for k in ("id", "split", "engine", "voice", "variant", "language", "text",
                                 "text_source", "augmentation", "rate_factor", "pitch")}
    line.update(n_frames=int(arrays["feats"].shape[0]), duration=round(len(audio) / SAMPLE_RATE, 4),
                controls=controls, n_phones=len(phones))
    if spec["kind"] in ("real", "realspeech"):
        line["prompt"] = spec["prompt"]
    out = {"arrays": arrays, "line": line}
    if keep_audio:
        out["audio"], out["phones"] = audio, phones
    return out


def _shard_name(k: int) -> str:
    return f"shard_{k:05d}"


def shard_done(out_dir: str, k: int) -> bool:
    base = os.path.join(out_dir, "shards", _shard_name(k))
    return os.path.exists(base + ".npz") and os.path.exists(base + ".jsonl")


def build_shard(out_dir: str, shard: Dict) -> Dict:
    """Render one shard and write it atomically. Returns its manifest lines and failures."""
    from ..tts import TTSError, Voice, synthesize_many
    t0 = time.time()
    k = shard["index"]
    utts = shard["utts"]
    renderings: Dict[int, object] = {}
    failures = []
    # festival: one process per voice for the whole shard
    by_voice = defaultdict(list)
    for s in utts:
        if s["kind"] == "tts" and s["engine"] == "festival":
            by_voice[s["voice"]].append(s)
    for v, ss in by_voice.items():
        try:
            rs = synthesize_many(Voice("festival", v, "", ss[0]["language"]), [s["text"] for s in ss],
                                 [s["rate_factor"] for s in ss], [s["pitch"] for s in ss])
            renderings.update({s["index"]: r for s, r in zip(ss, rs)})
        except TTSError:
            pass         # rendered one by one below, so one bad sentence costs only itself
    results = []
    for s in utts:
        try:
            results.append(render_utterance(s, renderings.get(s["index"])))
        except Exception as ex:   # one bad utterance must not stop an hour-long build; counted
            failures.append({"id": s["id"], "error": f"{type(ex).__name__}: {ex}"[:400]})
    shard_dir = os.path.join(out_dir, "shards")
    base = os.path.join(shard_dir, _shard_name(k))
    lines = []
    arrays = {key: [] for key in ("feats", "groups", "rig", "act", "lmk")}
    offsets = [0]
    for r in results:
        a, line = r["arrays"], r["line"]
        line["shard"] = f"shards/{_shard_name(k)}.npz"
        line["offset"] = offsets[-1]
        for key in arrays:
            arrays[key].append(a[key])
        offsets.append(offsets[-1] + line["n_frames"])
        lines.append(line)
    if not lines:
        # an empty shard still has to exist for resuming; it has zero frames
        cat = {"feats": np.zeros((0, features.N_FEAT), np.float32), "groups": np.zeros(0, np.int8),
               "rig": np.zeros((0, N_CHANNELS), np.float16), "act": np.zeros((0, N_RIG), np.uint8),
               "lmk": np.zeros((0, 76), np.float16)}
    else:
        cat = {key: np.concatenate(v) for key, v in arrays.items()}
    cat["utt_offsets"] = np.asarray(offsets, np.int64)
    cat["utt_ids"] = np.asarray([ln["id"] for ln in lines], dtype=str)
    tmp = base + ".npz.tmp"
    with open(tmp, "wb") as f:
        np.savez(f, **cat)
    os.replace(tmp, base + ".npz")
    tmp = base + ".jsonl.tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        for ln in lines:
            f.write(json.dumps(ln, ensure_ascii=False) + "\n")
        f.write(json.dumps({"_shard": k, "failures": failures, "seconds": round(time.time() - t0, 2)})
                + "\n")
    os.replace(tmp, base + ".jsonl")
    return {"index": k, "lines": lines, "failures": failures, "seconds": time.time() - t0}


def read_shard_lines(out_dir: str, k: int):
    lines, meta = [], {}
    with open(os.path.join(out_dir, "shards", _shard_name(k) + ".jsonl"), encoding="utf-8") as f:
        for ln in f:
            d = json.loads(ln)
            if "_shard" in d:
                meta = d
            else:
                lines.append(d)
    return lines, meta


def _worker_init(nice: int):
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if nice:
        try:
            os.nice(nice)
        except OSError:
            pass


def _run_shard(args):
    out_dir, shard = args
    return build_shard(out_dir, shard)


# ----------------------------------------------------------------------------------------------
# summary
def summarize(out_dir: str, plan: Dict, wall_runs: List[float]) -> Dict:
    lines: List[Dict] = []
    failures: List[Dict] = []
    for sh in plan["shards"]:
        if shard_done(out_dir, sh["index"]):
            ls, meta = read_shard_lines(out_dir, sh["index"])
            lines += ls
            failures += meta.get("failures", [])
    per = {}
    for split in SPLITS:
        ls = [ln for ln in lines if ln["split"] == split]
        counts = np.zeros(N_GROUPS, np.int64)
        for sh in sorted({ln["shard"] for ln in ls}):
            with np.load(os.path.join(out_dir, sh)) as z:
                g = z["groups"]
                off = z["utt_offsets"]
                ids = list(z["utt_ids"])
            keep = {ln["id"] for ln in ls}
            for i, uid in enumerate(ids):
                if uid in keep:
                    counts += np.bincount(g[off[i]:off[i + 1]].astype(np.int64), minlength=N_GROUPS)
        tot = max(int(counts.sum()), 1)
        per[split] = {
            "utterances": len(ls),
            "hours": round(sum(ln["duration"] for ln in ls) / 3600.0, 4),
            "voices": sorted({f"{ln['engine']}:{ln['voice']}{'+' + ln['variant'] if ln['variant'] else ''}"
                              for ln in ls}),
            "languages": dict(Counter(ln["language"] for ln in ls)),
            "text_sources": dict(Counter(ln["text_source"].split("/")[0] for ln in ls)),
            "augmented": sum(1 for ln in ls if set(ln["augmentation"]) - {"floor_dbfs", "floor_seed", "gain"}),
            "group_frames": {PHONEME_GROUPS[i]: int(c) for i, c in enumerate(counts)},
            "group_coverage": {PHONEME_GROUPS[i]: round(int(c) / tot, 5) for i, c in enumerate(counts)},
            "groups_missing": [PHONEME_GROUPS[i] for i, c in enumerate(counts) if c == 0],
            "doc": SPLIT_DOC[split],
        }
        per[split]["n_voices"] = len(per[split]["voices"])
    lic = dict(textsrc.LICENCES)
    lic.update({
        "festival": "festival 2.5 and festvox voices kal/ked (CSTR/CMU, free BSD-style licence), "
                    "cmu_us_slt_arctic_hts (BSD-3-clause / EST); the Italian FESTIVAL Modules' "
                    "lp/pc diphone voices (ISTC-SPFD CNR, ITC-irst; GPL-2.0-or-later)",
        "flite": "flite 2.2 and its voices (CMU, BSD-style)",
        "espeak-ng": "espeak-ng 1.51 program and data (GPL-3.0-or-later)",
        "pocketsphinx": "pocketsphinx 5.1.1 with the en-us model and CMU dictionary (BSD-2-clause)",
    })
    done = sum(1 for sh in plan["shards"] if shard_done(out_dir, sh["index"]))
    return {
        "seed": plan["seed"], "hours_requested": plan["hours"], "tiny": plan["tiny"],
        "pause_bank": plan.get("pause_bank"),
        "voice_groups": _voice_groups(plan),
        "degraded_copies": plan.get("degraded_copies", 0),
        "complete": done == len(plan["shards"]), "shards_done": done, "shards": len(plan["shards"]),
        "splits": per,
        "hours": {s: per[s]["hours"] for s in SPLITS},
        "voices": {s: per[s]["voices"] for s in SPLITS},
        "languages": {s: per[s]["languages"] for s in SPLITS},
        "train_voice_configurations": per["train"]["n_voices"],
        "failures": len(failures), "failure_examples": failures[:20],
        "failures_by_split": dict(Counter(f["id"].split("-")[0] for f in failures)),
        "build_wall_seconds": round(sum(wall_runs), 1), "build_runs_wall_seconds": [round(w, 1) for w in wall_runs],
        "cpu_count": os.cpu_count(), "licences": lic,
        "format": {"feats": "float32 (N,65)", "groups": "int8 (N,)", "rig": "float16 (N,31)",
                   "act": "uint8 (N,29)", "lmk": "float16 (N,76)", "utt_offsets": "int64 (n+1,)",
                   "utt_ids": "str (n,)", "fps": 100},
    }


def _write_json(path: str, obj) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(obj, f, indent=1, ensure_ascii=False)
    os.replace(tmp, path)


def _voice_groups(plan: Dict) -> List[str]:
    """A plan's voice groups; plans written before --voice-groups are the default build."""
    return plan.get("voice_groups", list(voicesrc.DEFAULT_GROUPS))


def _bank_name(info) -> str:
    if not info:
        return "none"
    return f"{info['dir']} ({info['clips']} clips)" if isinstance(info, dict) else str(info)


def build(out_dir: str, hours: float, seed: int = 0, workers: Optional[int] = None,
          tiny: bool = False, nice: int = 0, log=print, max_shards: Optional[int] = None,
          real_labels: Union[None, str, Sequence[str]] = None,
          pause_bank: Optional[str] = None,
          voice_groups: Sequence[str] = voicesrc.DEFAULT_GROUPS,
          degraded_copies: int = 0) -> Dict:
    """Build (or resume) the corpus in out_dir. Returns the summary dict.
    real_labels: a `corpus label-real` folder (or a list) for the realspeech splits (none without it).
    pause_bank: a `corpus label-real` folder whose training pauses' noises join the mouth noises.
    voice_groups: the TTS voice groups and degraded_copies the degraded real copies (make_plan)."""
    t0 = time.time()
    # bad options (and a pause bank with no labels or no noisy pause) fail before anything is written
    plan = make_plan(seed, hours, tiny, real_labels, pause_bank, voice_groups, degraded_copies)
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        raise CorpusError(f"{out_dir}: exists and is not a folder")
    os.makedirs(os.path.join(out_dir, "shards"), exist_ok=True)
    plan_path = os.path.join(out_dir, "plan.json")
    if os.path.exists(plan_path):
        with open(plan_path, encoding="utf-8") as f:
            old = json.load(f)
        if (old.get("seed"), old.get("hours"), old.get("tiny"), old.get("version")) != \
                (seed, hours, tiny, PLAN_VERSION):
            raise CorpusError(f"{out_dir} holds a build with seed {old.get('seed')}, hours "
                              f"{old.get('hours')}, tiny {old.get('tiny')}: resume it with the same "
                              f"options or use another --out")
        was = _voice_groups(old)
        if was != plan["voice_groups"]:
            how = ("leave --voice-groups out" if was == list(voicesrc.DEFAULT_GROUPS)
                   else f"--voice-groups {','.join(was)}")
            raise CorpusError(f"{out_dir} holds a build of the voice groups {','.join(was)}: "
                              f"resume it with the same groups ({how}) or use another --out")
        if old.get("degraded_copies", 0) != plan["degraded_copies"]:
            raise CorpusError(f"{out_dir} holds a build with --degraded-copies "
                              f"{old.get('degraded_copies', 0)}: resume it with the same count or "
                              f"use another --out")
        if old.get("pause_bank") != plan["pause_bank"]:
            raise CorpusError(f"{out_dir} holds a build with pause bank "
                              f"{_bank_name(old.get('pause_bank'))}, this one "
                              f"{_bank_name(plan['pause_bank'])}: resume it with the same "
                              f"--pause-bank (and the same labels there) or use another --out")
        if old.get("shards") != plan["shards"]:
            raise CorpusError(f"{plan_path}: the plan differs from what this code plans for the "
                              f"same options (code or installed data changed): use another --out")
    else:
        _write_json(plan_path, plan)
    runs_path = os.path.join(out_dir, "build_runs.json")
    runs = json.load(open(runs_path)) if os.path.exists(runs_path) else []
    todo = [sh for sh in plan["shards"] if not shard_done(out_dir, sh["index"])]
    if max_shards is not None:
        todo = todo[:max_shards]
    manifest = os.path.join(out_dir, "manifest.jsonl")
    # the manifest holds exactly the finished shards (a resumed build rewrites it first)
    _rewrite_manifest(out_dir, plan)
    workers = workers or min(2, os.cpu_count() or 1)
    log(f"corpus: {plan['n_utts']} utterances in {len(plan['shards'])} shards; "
        f"{len(plan['shards']) - len(todo)} done, {len(todo)} to build with {workers} workers")
    n_done = 0
    hours_done = 0.0
    with open(manifest, "a", encoding="utf-8") as mf:
        def finished(res):
            nonlocal n_done, hours_done
            for ln in res["lines"]:
                mf.write(json.dumps(ln, ensure_ascii=False) + "\n")
            mf.flush()
            n_done += 1
            hours_done += sum(ln["duration"] for ln in res["lines"]) / 3600.0
            el = time.time() - t0
            log(f"corpus: shard {res['index']} ({plan['shards'][res['index']]['split']}, "
                f"{len(res['lines'])} utts, {len(res['failures'])} failed, {res['seconds']:.0f} s); "
                f"{n_done}/{len(todo)} this run, {hours_done:.2f} h in {el / 60:.1f} min "
                f"({hours_done * 3600 / max(el, 1e-9):.1f}x real time)")
        if workers <= 1 or len(todo) <= 1:
            for sh in todo:
                finished(build_shard(out_dir, sh))
        else:
            ctx = mp.get_context("fork")
            with ctx.Pool(workers, initializer=_worker_init, initargs=(nice,)) as pool:
                for res in pool.imap_unordered(_run_shard, [(out_dir, sh) for sh in todo]):
                    finished(res)
    _rewrite_manifest(out_dir, plan)
    runs.append(time.time() - t0)
    _write_json(runs_path, runs)
    summary = summarize(out_dir, plan, runs)
    _write_json(os.path.join(out_dir, "summary.json"), summary)
    log(f"corpus: done in {runs[-1]:.0f} s; hours per split: {summary['hours']}")
    return summary


def _rewrite_manifest(out_dir: str, plan: Dict) -> None:
    path = os.path.join(out_dir, "manifest.jsonl")
    tmp = path + ".tmp"
    with open(tmp, "w", encoding="utf-8") as f:
        for sh in plan["shards"]:
            if shard_done(out_dir, sh["index"]):
                for ln in read_shard_lines(out_dir, sh["index"])[0]:
                    f.write(json.dumps(ln, ensure_ascii=False) + "\n")
    os.replace(tmp, path)
