"""Training (paper section 5): pre-train the shared stages, then train the whole network jointly.

Losses exactly as the paper writes them (weights from its hold-out validation):
  L1 = 0.75 Lc + 0.25 Lq + 0.1 Lq'
  L2 = L1 + 0.1 La + 0.2 Lv + 0.2 Lj + 0.15 Lv' + 0.15 Lj'
  Lc  cross-entropy of the phoneme groups          Lq  mean L1 of the 76 landmark coordinates
  Lq' mean |d q / dt| of the predicted landmarks   La  mean binary cross-entropy of 29 activations
  Lv  L1 of the 29 rig values on frames where the control is active in the truth, normalised per
      control by its active-frame count;          Lv' the same mask on |d v / dt| (predicted)
  Lj  mean L1 of JA/LI                             Lj' mean |d j / dt|
  Derivatives by central differences (x[t+1] - x[t-1]) / 2, in units per 10 ms frame.

Optimiser: Adam (lr 1e-3, cosine decay) instead of the paper's SGD with momentum at lr 1e-5 over
2.2M iterations, which would take weeks on two CPU cores; Adam reaches a usable model in minutes.
Batches: random crops of `crop` frames from the concatenated training utterances, bf16 autocast
(the CPU has AMX). Checkpoints every `ckpt_every` steps; a run resumes from its last checkpoint.
"""
from __future__ import annotations

import json
import math
import os
import pickle
import time
from dataclasses import asdict, dataclass, field
from typing import Dict, List, NamedTuple, Optional, Sequence

import numpy as np
import torch
import torch.nn.functional as F

from ..nets import NetConfig, VisemeNet, bf16_autocast_works, window
from ..postprocess import MBP_GROUP   # the group whose posterior the closure event reads
from ..mouth_measures import VISEME_MOUTHS
from ..schema import CHANNEL_INDEX, N_RIG, PHONEME_GROUPS, VISEMES
from .corpus.dataset import Utterance
from .tempo import draw_positions, gather_features

W_PRE = {"c": 0.75, "q": 0.25, "dq": 0.1}
W_JOINT = {"a": 0.1, "v": 0.2, "j": 0.2, "dv": 0.15, "dj": 0.15}
CLOSURE_CONTROLS = [CHANNEL_INDEX[c] for c in ("MBP", "lips_MMM")]
# the phoneme groups whose frames the network most often closes the lips on in real speech (N, T,
# D, L; DH, TH; F, V: bench/real_dev.py confusions on the dev set)
CONFUSER_GROUPS = [PHONEME_GROUPS.index(g) for g in ("LNTD", "Th", "FV")]
# TrainConfig.closure_frames: where a voice leaves the network unsure, closure_weight on the
# co-articulated frames (a vowel's approach to an M: 8-13% of the vowel frames) outweighs the
# vowels' open lips and pulls MBP up on all of them (docs/model.md round 22: the Italian voices)
CLOSURE_FRAMES = ("active", "bilabial")
# the visemes that show only rounded mouths (E, F) in the kit's shape measure, each also a phoneme
# group: on held-out British voices the network shows Schwa/Ah/Eh on OW and Ih/Ee on a fronted UW
# (round 7: a third of the OW frames and half of the UW frames fail the shape measure)
ROUNDED = [v for v in VISEMES if set(VISEME_MOUTHS[v]) <= set("EF")]
ROUNDED_GROUPS = [PHONEME_GROUPS.index(v) for v in ROUNDED]
ROUNDED_CONTROLS = [CHANNEL_INDEX[v] for v in ROUNDED]


@dataclass
class TrainConfig:
    pretrain_steps: int = 2000
    joint_steps: int = 3000
    batch: int = 16
    crop: int = 200              # frames per training crop (2 s)
    lr: float = 1e-3
    weight_decay: float = 0.0
    threads: int = 2
    bf16: bool = True            # bf16 autocast where this CPU runs it (nets.bf16_autocast_works)
    ckpt_every: int = 250
    log_every: int = 25
    seed: int = 0
    max_minutes: float = 1e9     # wall-clock budget; when set, the schedule follows time, not steps
    warp: float = 0.0            # voicewarp: max |alpha - 1| of the per-crop spectral warp (0: off)
    tilt: float = 0.0            # voicewarp: max spectral tilt and gain, log units
    tempo: float = 0.0           # tempo.py: each crop's rate drawn in [1/(1+t), 1+t] (0: off)
    time_mask: int = 0           # frames: at most this many consecutive frames of each crop
                                 # masked to the mean, targets kept (0: off)
    confuser_weight: float = 1.0  # weight of the closure controls' inactive frames on the phones
                                  # that real voices make it close on (LNTD, FV, Th groups: N, DH, V)
    closure_weight: float = 1.0  # weight of the frames where a lip closure (MBP, lips_MMM) is
                                 # active in the activation loss: a missed closure costs this much more
    closure_frames: str = "active"  # which of those frames closure_weight weighs (CLOSURE_FRAMES):
                                 # "active", every one; "bilabial", only the M/B/P phone frames, not
                                 # the vowels and stops beside them that co-articulation closes on
    silver_negatives: float = 1.0  # weight of the closure controls' inactive frames on silver
                                   # frames (Data.silver): recognition misses bilabials, so its
                                   # "lips open" is the least trusted target it gives (0: ignored)
    group_closure_weight: float = 1.0  # class weight of the MBP group in Lc: the closure event
                                       # (postprocess step 4) needs the group stage's MBP posterior,
                                       # which the activation loss's closure_weight does not reach
    rounding_weight: float = 1.0  # the rounded mouths (ROUNDED: Oh, Uh, U, Eu, WA_PEDAL): the class
                                  # weight of their groups in Lc and the weight of their controls'
                                  # active frames in La (a missed rounding costs this much more)
    distil_weight: float = 0.0   # weight of distillation_loss against a teacher network's outputs
                                 # in the joint phase (0: off; above 0 train() needs its teacher)
    teacher: str = ""            # sha256 of the teacher's model file ("": none): a run resumes
                                 # only with the teacher it started with
    distil_dtw: float = 1.0      # factor on the distillation at espeak_dtw frames (the
                                 # other-language voices, which the teacher shows poorly; 0: their
                                 # own targets only; Data.distil_factor carries it)
    distil_languages: Dict[str, float] = field(default_factory=dict)  # {manifest language: factor
                                 # on the distillation at its utterances' frames} (Data.distil_factor;
                                 # e.g. {"it": 0}: a language the teacher was not taught learns its
                                 # own targets only); with distil_dtw, the factors multiply
    distil_rounded: float = 1.0  # factor on the distillation at the frames whose phoneme group is
                                 # a rounded mouth (ROUNDED_GROUPS): the teacher shows an unrounded
                                 # vowel on a fifth of the real training voices' OW / UW frames
                                 # (round 33), which the labels' rounding_weight then fights
    distil_clean: bool = False   # the teacher hears each augmented utterance's clean twin where
                                 # one is stacked (clean_twins; Data.teacher_frames), unwarped,
                                 # while the student hears the augmented copy
    new_unit_lr: float = 1.0     # factor on the step of a widened model's new units' weights
                                 # (widen.new_unit_masks; train()'s new_units): they learn at a
                                 # fresh network's rate while the old ones continue at lr
    net: NetConfig = field(default_factory=NetConfig)


@dataclass
class Data:
    """Concatenated utterances: feats (N,65) normalised float32, targets aligned per frame. The
    targets keep the utterances' own dtypes (the corpus stores float16 / uint8 / int8: 15 h is 5.6M
    frames, 1.4 GB of targets so, 3.1 GB at float32 / int64) and the Sampler casts each batch."""
    feats: np.ndarray
    groups: np.ndarray   # (N,) integer phoneme group
    rig: np.ndarray      # (N, 31): 29 rig values + JA, LI
    act: np.ndarray      # (N, 29) 0/1
    lmk: np.ndarray      # (N, 76)
    offsets: np.ndarray  # (n_utts+1,)
    ids: List[str]
    norm_mean: Optional[np.ndarray] = None   # the normalisation feats carry (voicewarp undoes it)
    norm_std: Optional[np.ndarray] = None
    silver: Optional[np.ndarray] = None      # (N,) bool: the frame's labels came from recognised
                                             # words, not a transcript (None: no such frames)
    distil_factor: Optional[np.ndarray] = None  # (N,) float32: factor on the distillation at
                                                # the frame (distil_factors(): TrainConfig's
                                                # distil_dtw x distil_languages; None: 1)
    teacher_frames: Optional[np.ndarray] = None  # (N,) int64: the frame of the stream whose
                                                 # features the teacher hears at this frame (its
                                                 # clean twin's, clean_twins), -1 where it hears
                                                 # the student's own (None: everywhere)

    @property
    def n_frames(self) -> int:
        return len(self.feats)

    def utterance(self, i: int):
        a, b = self.offsets[i], self.offsets[i + 1]
        return (self.feats[a:b], self.groups[a:b], self.rig[a:b], self.act[a:b], self.lmk[a:b])


def _weighs_distillation_per_frame(cfg: TrainConfig) -> bool:
    """Whether cfg asks for a factor on the distillation at some frames (--distil-dtw or
    --distil-language): then the data carries Data.distil_factor."""
    return cfg.distil_dtw != 1.0 or bool(cfg.distil_languages)


def distil_factors(cfg: TrainConfig, dtw_ids: Sequence[str],
                   language_ids: Dict[str, Sequence[str]]) -> Optional[Dict[str, float]]:
    """{utterance id: factor on the distillation at its frames}: cfg.distil_dtw for the
    utterances labelled by the espeak_dtw route (dtw_ids) times cfg.distil_languages[lang] for
    those whose manifest language is lang (language_ids {lang: ids}); ids not named weigh 1.
    None where cfg asks for no factor at all (train() then needs no Data.distil_factor)."""
    if not _weighs_distillation_per_frame(cfg):
        return None
    out = {str(i): cfg.distil_dtw for i in dtw_ids} if cfg.distil_dtw != 1.0 else {}
    for lang, f in cfg.distil_languages.items():
        for i in language_ids.get(lang, ()):
            out[str(i)] = out.get(str(i), 1.0) * f
    return out


def stack_utterances(utts: Sequence[Utterance], silver_ids: Sequence[str] = (),
                     distil_factors: Optional[Dict[str, float]] = None,
                     twins: Optional[Sequence[int]] = None) -> Data:
    """[Utterance(feats, groups, rig, act, lmk, utt_id), ...] -> Data (unnormalised); the frames
    of the utterances named in silver_ids are Data.silver, and distil_factors {utterance id:
    factor} (from distil_factors(); {} included) gives Data.distil_factor (utterances not named:
    1; None: no Data.distil_factor). twins: optional index per utterance of its clean twin in
    utts (clean_twins.twin_indices; -1: none), which gives Data.teacher_frames; ValueError when a
    twin's length differs."""
    off = np.cumsum([0] + [len(u.feats) for u in utts])

    def cat(field):
        return np.concatenate([getattr(u, field) for u in utts])

    def marked(ids):
        if not ids:
            return None
        names = set(map(str, ids))
        return np.concatenate([np.full(len(u.feats), str(u.utt_id) in names) for u in utts])
    factor = None
    if distil_factors is not None:
        factor = np.concatenate([np.full(len(u.feats), distil_factors.get(str(u.utt_id), 1.0),
                                         np.float32) for u in utts])
    teacher_frames = None
    if twins is not None:
        if len(twins) != len(utts):
            raise ValueError(f"twins names {len(twins)} utterances, the stack has {len(utts)}")
        teacher_frames = np.full(off[-1], -1, np.int64)
        for i, j in enumerate(twins):
            if j < 0:
                continue
            n = off[i + 1] - off[i]
            if off[j + 1] - off[j] != n:
                raise ValueError(f"{utts[i].utt_id}: its twin {utts[j].utt_id} has "
                                 f"{off[j + 1] - off[j]} frames, it has {n}")
            teacher_frames[off[i]:off[i + 1]] = np.arange(off[j], off[j] + n)
    return Data(cat("feats").astype(np.float32), cat("groups"), cat("rig"), cat("act"), cat("lmk"),
                off, [str(u.utt_id) for u in utts], silver=marked(silver_ids),
                distil_factor=factor, teacher_frames=teacher_frames)


def norm_stats(feats: np.ndarray):
    mean = feats.mean(0, dtype=np.float64)
    std = feats.std(0, dtype=np.float64)
    return mean.astype(np.float32), np.maximum(std, 1e-3).astype(np.float32)


def _ddt(x: torch.Tensor) -> torch.Tensor:
    """Central differences along time (B, T, D) -> (B, T-2, D)."""
    return 0.5 * (x[:, 2:] - x[:, :-2])


def losses(out: Dict[str, torch.Tensor], groups, rig, act, lmk, joint: bool,
           closure_weight: float = 1.0, confuser_weight: float = 1.0,
           silver: Optional[torch.Tensor] = None, silver_negatives: float = 1.0,
           group_closure_weight: float = 1.0, rounding_weight: float = 1.0,
           closure_frames: str = "active") -> Dict[str, torch.Tensor]:
    """The paper's losses of one batch (module docstring); the closure controls' active frames
    weigh closure_weight in La (closure_frames "bilabial": only those whose phoneme group is MBP);
    silver (B, T) bool marks the frames whose closure controls' inactive targets weigh
    silver_negatives in La; the MBP group's frames weigh
    group_closure_weight in Lc and the rounded groups' rounding_weight (a weighted mean, so Lc keeps
    its scale); the rounded controls' active frames weigh rounding_weight in La."""
    if closure_frames not in CLOSURE_FRAMES:
        raise ValueError(f"closure_frames must be one of {', '.join(CLOSURE_FRAMES)}, got {closure_frames!r}")
    z, q = out["z"].float(), out["q"].float()
    # every weight is built, 1 where unused: a weight of ones is the plain (mean) loss
    cw = torch.ones(z.shape[-1], dtype=z.dtype, device=z.device)
    cw[MBP_GROUP] = group_closure_weight
    cw[ROUNDED_GROUPS] = rounding_weight
    L = {"c": F.cross_entropy(z.reshape(-1, z.shape[-1]), groups.reshape(-1), weight=cw),
         "q": (q - lmk).abs().mean(),
         "dq": _ddt(q).abs().mean()}
    L["pre"] = sum(W_PRE[k] * L[k] for k in W_PRE)
    if joint:
        a, v, j = out["a"].float(), out["v"].float(), out["j"].float()
        w = torch.ones_like(act)
        on = act[..., CLOSURE_CONTROLS]
        weighed = on if closure_frames == "active" else on * (groups == MBP_GROUP).to(act.dtype)[..., None]
        w[..., CLOSURE_CONTROLS] += (closure_weight - 1.0) * weighed
        w[..., ROUNDED_CONTROLS] += (rounding_weight - 1.0) * act[..., ROUNDED_CONTROLS]
        conf = sum((groups == g).to(act.dtype) for g in CONFUSER_GROUPS)
        w[..., CLOSURE_CONTROLS] += (confuser_weight - 1.0) * (1 - on) * conf[..., None]
        if silver is not None:
            off_silver = (1 - on) * silver.to(act.dtype)[..., None]
            w[..., CLOSURE_CONTROLS] *= 1.0 + (silver_negatives - 1.0) * off_silver
        L["a"] = F.binary_cross_entropy_with_logits(a, act, weight=w)
        m = act                                              # (B, T, 29) truth activity
        n_act = m.sum(dim=(0, 1))                            # per control
        has = n_act > 0
        lv = ((v - rig[..., :N_RIG]).abs() * m).sum(dim=(0, 1)) / n_act.clamp(min=1)
        L["v"] = lv[has].mean() if has.any() else lv.sum() * 0
        md = m[:, 1:-1]
        nd = md.sum(dim=(0, 1))
        lvd = (_ddt(v).abs() * md).sum(dim=(0, 1)) / nd.clamp(min=1)
        L["dv"] = lvd[nd > 0].mean() if (nd > 0).any() else lvd.sum() * 0
        L["j"] = (j - rig[..., N_RIG:]).abs().sum(-1).mean()
        L["dj"] = _ddt(j).abs().sum(-1).mean()
        L["total"] = L["pre"] + sum(W_JOINT[k] * L[k] for k in W_JOINT)
    else:
        L["total"] = L["pre"]
    return L


def distillation_loss(out: Dict[str, torch.Tensor], teacher: Dict[str, torch.Tensor],
                      weight: Optional[torch.Tensor] = None) -> torch.Tensor:
    """A teacher network's outputs on the same batch as soft targets for a student (Hinton et al.
    2015, temperature 1), weighted as the paper's own terms (W_PRE, W_JOINT) so that one
    distil_weight scales the lot: cross-entropy to the teacher's group posterior (Lc's place; the
    closure event reads it), binary cross-entropy to its activation probabilities (La), L1 to its
    rig values weighted by its activation probability (Lv: a value counts where it shows) and L1
    to its JA/LI (Lj). Both dicts as VisemeNet.forward returns them, (B, T, ...); the teacher's
    carry no gradient. The loss's gradient, not its value, is 0 where the student equals it.
    weight: optional (B, T) per-frame weights; each term is then the weighted mean over frames
    (all ones: the unweighted loss)."""
    z, a, v, j = (out[k].float() for k in "zavj")
    tz, ta, tv, tj = (teacher[k].float().detach() for k in "zavj")
    w = torch.ones(z.shape[:2]) if weight is None else weight.float()
    n = w.sum().clamp(min=1e-6)
    p = torch.sigmoid(ta)
    pw = p * w[..., None]
    lc = -((torch.softmax(tz, -1) * torch.log_softmax(z, -1)).sum(-1) * w).sum() / n
    la = (F.binary_cross_entropy_with_logits(a, p, reduction="none").mean(-1) * w).sum() / n
    lv = ((v - tv).abs() * pw).sum() / pw.sum().clamp(min=1e-6)
    lj = ((j - tj).abs().sum(-1) * w).sum() / n
    return W_PRE["c"] * lc + W_JOINT["a"] * la + W_JOINT["v"] * lv + W_JOINT["j"] * lj


def _language_flags(factors: Dict[str, float]) -> str:
    """{"it": 0.0} -> "it=0" (as --distil-language takes it; "none" for {})."""
    return " ".join(f"{k}={v:g}" for k, v in sorted(factors.items())) or "none"


def distil_frame_weights(b: "Batch", cfg: TrainConfig) -> Optional[torch.Tensor]:
    """(B, T) per-frame weights of distillation_loss: each frame's b.distil_factor (cfg.distil_dtw
    x its language's factor, from distil_factors()), times cfg.distil_rounded at the frames whose
    phoneme group (b.groups, the labels) is a rounded mouth; None where every weight is 1."""
    w = b.distil_factor if _weighs_distillation_per_frame(cfg) else None
    if cfg.distil_rounded == 1.0:
        return w
    rounded = torch.isin(b.groups, torch.tensor(ROUNDED_GROUPS, dtype=b.groups.dtype))
    f = torch.where(rounded, torch.tensor(cfg.distil_rounded), torch.tensor(1.0))
    return f if w is None else w * f


class Batch(NamedTuple):
    """One training batch: B crops of T frames."""
    feats: torch.Tensor    # (B, T, 65) float32 normalised features, augmented
    groups: torch.Tensor   # (B, T) int64 phoneme-group index (schema.PHONEME_GROUPS)
    rig: torch.Tensor      # (B, T, 31) float32 rig values, then JA and LI
    act: torch.Tensor      # (B, T, 29) float32 0/1 control activity
    lmk: torch.Tensor      # (B, T, 76) float32 landmark displacements
    silver: torch.Tensor   # (B, T) bool: Data.silver at each frame (all False without it)
    distil_factor: torch.Tensor  # (B, T) float32: Data.distil_factor at each frame (all 1 without it)
    teacher_feats: Optional[torch.Tensor] = None  # (B, T, 65) float32: what the teacher hears
                                 # (Data.teacher_frames: the clean twin's frame, unaugmented, or
                                 # feats where there is none); None: feats


class Sampler:
    """Random fixed-length crops of the concatenated training stream (seeded), optionally each
    at its own tempo (tempo.py), with its own voicewarp (needs data.norm_mean/norm_std) and with
    one span of frames masked to the mean (time_mask)."""

    def __init__(self, data: Data, crop: int, batch: int, seed: int, warp: float = 0.0,
                 tilt: float = 0.0, tempo: float = 0.0, time_mask: int = 0):
        self.d, self.crop, self.batch = data, crop, batch
        self.rng = np.random.default_rng(seed)
        self.warp, self.tilt, self.tempo, self.time_mask = warp, tilt, tempo, time_mask
        if (warp or tilt) and data.norm_mean is None:
            raise ValueError("voicewarp needs the data's normalisation (Data.norm_mean/norm_std)")

    def __call__(self):
        pos = draw_positions(self.rng, self.d.n_frames, self.crop, self.batch, self.tempo)
        t = lambda a, dt: torch.from_numpy(np.ascontiguousarray(a[pos.nearest])).to(dt)
        feats = gather_features(self.d.feats, pos) if self.tempo else self.d.feats[pos.lower]
        twin = None
        if self.d.teacher_frames is not None:
            if self.tempo:      # a tempo crop interpolates between frames; the map is per frame
                raise ValueError("a teacher that hears clean twins (Data.teacher_frames) and "
                                 "tempo crops do not go together: drop --tempo or --distil-clean")
            twin = self.d.teacher_frames[pos.lower]
        if self.warp or self.tilt:
            from .voicewarp import random_warp
            feats = random_warp(feats, self.rng, self.warp, self.tilt, self.d.norm_mean,
                                self.d.norm_std)
        if self.time_mask:
            # the features are z-scored: 0 is the corpus mean, "nothing heard"; the targets stay,
            # so the frames must be filled in from the context either side
            width = self.rng.integers(0, self.time_mask + 1, self.batch)
            start = self.rng.integers(0, np.maximum(self.crop - width, 1))
            for b in range(self.batch):
                feats[b, start[b]:start[b] + width[b]] = 0.0
        mask = lambda m: (t(m, torch.bool) if m is not None
                          else torch.zeros(pos.nearest.shape, dtype=torch.bool))
        teacher = None
        if twin is not None:    # the twin's own frames, not warped or masked: the clean recording
            heard = np.where((twin >= 0)[..., None], self.d.feats[np.maximum(twin, 0)], feats)
            teacher = torch.from_numpy(np.ascontiguousarray(heard, np.float32))
        return Batch(torch.from_numpy(np.ascontiguousarray(feats, np.float32)),
                     t(self.d.groups, torch.long), t(self.d.rig, torch.float32),
                     t(self.d.act, torch.float32), t(self.d.lmk, torch.float32),
                     mask(self.d.silver),
                     t(self.d.distil_factor, torch.float32) if self.d.distil_factor is not None
                     else torch.ones(pos.nearest.shape), teacher)


def _log(path: Optional[str], msg: str) -> None:
    line = time.strftime("%H:%M:%S ") + msg
    print(line, flush=True)
    if path:
        with open(path, "a") as f:
            f.write(line + "\n")


def train(data: Data, cfg: TrainConfig, run_dir: Optional[str] = None,
          model: Optional[VisemeNet] = None, teacher: Optional[VisemeNet] = None,
          new_units: Optional[Dict[str, np.ndarray]] = None) -> VisemeNet:
    """Pre-training then joint training; resumes from run_dir/ckpt.pt. data.feats must be normalised,
    and the teacher's inputs are the same: with cfg.distil_weight > 0 the joint phase adds
    distil_weight * distillation_loss against the teacher's outputs on every batch (the teacher
    sees its own context window; it is put in eval mode and its parameters stop requiring
    gradients, for good). new_units ({parameter name: bool mask}, widen.new_unit_masks): with
    cfg.new_unit_lr K, the masked weights move K times as far per step as Adam moves them."""
    if cfg.new_unit_lr != 1.0 and not new_units:
        raise ValueError("new_unit_lr needs the new units' masks (a model made by visemenet widen)")
    if cfg.distil_weight > 0 and teacher is None:
        raise ValueError("distil_weight > 0 needs a teacher network (visemenet train --teacher MODEL.json)")
    if _weighs_distillation_per_frame(cfg) != (data.distil_factor is not None):
        raise ValueError("distil_dtw / distil_languages and the data's distil_factor go together: "
                         "build the data with stack_utterances(distil_factors=distil_factors(cfg, "
                         "...))")
    if cfg.distil_clean and cfg.distil_weight <= 0:     # (tempo crops: the Sampler refuses them)
        raise ValueError("distil_clean needs a teacher (distil_weight > 0): give --teacher")
    if cfg.distil_clean != (data.teacher_frames is not None):
        raise ValueError("distil_clean and the data's teacher_frames go together: build the data "
                         "with stack_utterances(twins=clean_twins.twin_indices(lines))")
    if teacher is not None:
        teacher.eval()
        for prm in teacher.parameters():
            prm.requires_grad_(False)
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.threads)
    model = model or VisemeNet(cfg.net)
    pre_params = (list(model.shared.parameters()) + list(model.group_dec.parameters())
                  + list(model.lmk_dec.parameters()))
    total_steps = cfg.pretrain_steps + cfg.joint_steps
    params = dict(model.named_parameters())
    boosted = ([(params[k], torch.from_numpy(np.asarray(m, bool))) for k, m in new_units.items()
                if m.any()] if new_units and cfg.new_unit_lr != 1.0 else [])
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    step, elapsed = 0, 0.0
    log = os.path.join(run_dir, "train.log") if run_dir else None
    ckpt = os.path.join(run_dir, "ckpt.pt") if run_dir else None
    if ckpt and os.path.exists(ckpt):
        try:
            # weights_only: a checkpoint is data (tensors, numbers, strings, lists, dicts); a run
            # folder from elsewhere must not be able to run code when resumed
            st = torch.load(ckpt, map_location="cpu", weights_only=True)
        except (RuntimeError, pickle.UnpicklingError, EOFError, OSError) as ex:
            raise ValueError(f"{ckpt}: cannot resume from this checkpoint (not a plain-data "
                             f"checkpoint of this version, or corrupt: {str(ex).splitlines()[0]}); "
                             f"move it away to start the run afresh") from None
        was = st.get("cfg") or {}
        if ((was.get("distil_weight", 0.0), was.get("teacher", ""), was.get("distil_dtw", 1.0),
             was.get("distil_languages", {}), was.get("distil_clean", False),
             was.get("distil_rounded", 1.0))
                != (cfg.distil_weight, cfg.teacher, cfg.distil_dtw, cfg.distil_languages,
                    cfg.distil_clean, cfg.distil_rounded)):
            raise ValueError(f"{ckpt}: this run was trained with distil weight "
                             f"{was.get('distil_weight', 0.0)} (espeak_dtw frames x"
                             f"{was.get('distil_dtw', 1.0)}, --distil-language "
                             f"{_language_flags(was.get('distil_languages', {}))}, rounded frames x"
                             f"{was.get('distil_rounded', 1.0):g}"
                             f"{', --distil-clean' if was.get('distil_clean') else ''}) and teacher "
                             f"{was.get('teacher') or 'none'}; resume it with the same --teacher, "
                             f"--distil-weight, --distil-dtw, --distil-language, --distil-rounded "
                             f"and --distil-clean, or use another --run")
        if was.get("new_unit_lr", 1.0) != cfg.new_unit_lr:
            raise ValueError(f"{ckpt}: this run was trained with --new-unit-lr "
                             f"{was.get('new_unit_lr', 1.0):g}; resume it with the same factor, or "
                             f"use another --run")
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        step, elapsed = st["step"], st.get("elapsed", 0.0)
        _log(log, f"resumed at step {step}")
    sampler = Sampler(data, cfg.crop, cfg.batch, cfg.seed + step, cfg.warp, cfg.tilt,
                      cfg.tempo, cfg.time_mask)
    t0 = time.time() - elapsed
    bf16 = cfg.bf16 and bf16_autocast_works()
    if cfg.bf16 and not bf16:
        _log(log, "bf16 autocast off: this CPU has no bf16 LSTM (no AVX-512 BF16 / AMX); fp32")
    model.train()
    run = {}
    timed = cfg.max_minutes < 1e8
    pre_frac = cfg.pretrain_steps / max(total_steps, 1)
    while True:
        # progress through the run: by steps, or by wall-clock when a time budget is given (the
        # phases then split the budget in the ratio of their step counts)
        if timed:
            prog = (time.time() - t0) / (60.0 * cfg.max_minutes)
        else:
            prog = step / max(total_steps, 1)
        if prog >= 1.0:
            break
        joint = prog >= pre_frac
        # cosine decay within each phase
        a, b = (pre_frac, 1.0) if joint else (0.0, pre_frac)
        phase = (prog - a) / max(b - a, 1e-9)
        lr = max(cfg.lr * 0.5 * (1 + math.cos(math.pi * phase)), cfg.lr * 0.02)
        for g in opt.param_groups:
            g["lr"] = lr
        b = sampler()
        x = b.feats
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            xw = window(x, cfg.net.context_before, cfg.net.context_after)
            if joint:
                out = model(xw, x)
            else:
                z, q = model.shared_stage(xw)
                out = {"z": z, "q": q}
        L = losses(out, b.groups, b.rig, b.act, b.lmk, joint, cfg.closure_weight,
                   cfg.confuser_weight, b.silver, cfg.silver_negatives, cfg.group_closure_weight,
                   cfg.rounding_weight, cfg.closure_frames)
        if joint and cfg.distil_weight > 0:
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
                tc, sc = teacher.cfg, cfg.net
                same = (tc.context_before, tc.context_after) == (sc.context_before, sc.context_after)
                if b.teacher_feats is not None:      # clean twins (cfg.distil_clean)
                    xt = b.teacher_feats
                    out_t = teacher(window(xt, tc.context_before, tc.context_after), xt)
                else:
                    out_t = teacher(xw if same else window(x, tc.context_before, tc.context_after), x)
            L["distil"] = distillation_loss(out, out_t, distil_frame_weights(b, cfg))
            L["total"] = L["total"] + cfg.distil_weight * L["distil"]
        opt.zero_grad(set_to_none=True)
        L["total"].backward()
        torch.nn.utils.clip_grad_norm_(model.parameters() if joint else pre_params, 1.0)
        before = [prm.detach().clone() for prm, _ in boosted]
        opt.step()
        with torch.no_grad():
            for (prm, mask), was in zip(boosted, before):
                # the new units' weights: K times Adam's step (K - 1 more on top of it)
                prm.add_((prm - was) * mask * (cfg.new_unit_lr - 1.0))
        step += 1
        for k, v in L.items():
            fv = float(v.detach())
            run[k] = 0.9 * run.get(k, fv) + 0.1 * fv
        if step % cfg.log_every == 0:
            fps = step * cfg.batch * cfg.crop / max(time.time() - t0, 1e-6)
            _log(log, f"step {step}/{total_steps} {'joint' if joint else 'pre'} lr {lr:.2e} "
                      + " ".join(f"{k} {v:.4f}" for k, v in sorted(run.items()))
                      + f" | {fps:.0f} frames/s")
        if ckpt and step % cfg.ckpt_every == 0:
            _save_ckpt(ckpt, model, opt, step, time.time() - t0, cfg)
    if ckpt:
        _save_ckpt(ckpt, model, opt, step, time.time() - t0, cfg)
    _log(log, f"finished at step {step} after {(time.time() - t0) / 60:.1f} min")
    model.eval()
    return model


def _save_ckpt(path, model, opt, step, elapsed, cfg) -> None:
    """Tensors and plain types only (asdict: nested dicts of numbers, strings, tuples), so that
    train() can load it with torch.load(weights_only=True); written to a temp file, then replaced."""
    tmp = path + ".tmp"
    torch.save({"model": model.state_dict(), "opt": opt.state_dict(), "step": step,
                "elapsed": elapsed, "cfg": asdict(cfg)}, tmp)
    os.replace(tmp, path)


@torch.no_grad()
def predict(model: VisemeNet, feats_norm: np.ndarray) -> Dict[str, np.ndarray]:
    """One utterance (T, 65) normalised -> numpy outputs (fp32, one sequence)."""
    x = torch.from_numpy(np.ascontiguousarray(feats_norm, np.float32))[None]
    out = model(window(x, model.cfg.context_before, model.cfg.context_after), x)
    return {k: v[0].float().numpy() for k, v in out.items()}


def grid_thresholds(prob: np.ndarray, truth: np.ndarray, grid=np.linspace(0.02, 0.98, 49)) -> np.ndarray:
    """Per-control activation threshold maximising F1 (balance of precision and recall) on hold-out.
    prob, truth: (N, 29)."""
    thr = np.full(prob.shape[1], 0.5, np.float32)
    t = truth > 0.5
    for a in range(prob.shape[1]):
        if not t[:, a].any():
            continue
        best = -1.0
        for g in grid:
            p = prob[:, a] > g
            tp = (p & t[:, a]).sum()
            f1 = 2 * tp / max(p.sum() + t[:, a].sum(), 1)
            if f1 > best:
                best, thr[a] = f1, g
    return thr


def save_model(model: VisemeNet, path_json: str, thresholds, norm_mean, norm_std,
               meta: Optional[Dict] = None, feature_norm: str = "global") -> None:
    """Write the model files (fp16 npz + JSON metadata) that model_io/engine read."""
    from .. import model_io
    weights = {k: v.detach().float().numpy() for k, v in model.state_dict().items()}
    model_io.save(path_json, weights, model.cfg.to_dict(), thresholds, norm_mean, norm_std, meta,
                  feature_norm)


def channel_normalise(feats: np.ndarray, feature_norm: str, prior_mean) -> np.ndarray:
    """(T, 65) raw features of one clip -> the model's channel normalisation of them
    (channel_norm.FEATURE_NORMS), from its first frame, exactly as inference does; "global"
    returns them as they are (the z-score comes after)."""
    from ..channel_norm import RunningCMN, check
    return feats if check(feature_norm) == "global" else RunningCMN(prior_mean)(feats)


def channel_normalised(utts: Sequence[Utterance], feature_norm: str, prior_mean) -> List[Utterance]:
    """channel_normalise applied to each utterance's raw features."""
    return [u._replace(feats=channel_normalise(u.feats, feature_norm, prior_mean)) for u in utts]


def round_to_fp16_(model: VisemeNet) -> VisemeNet:
    """Round the weights to what the fp16 model file stores (for exact parity checks)."""
    with torch.no_grad():
        for p in model.parameters():
            p.copy_(p.half().float())
    return model
