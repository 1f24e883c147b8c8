"""The paper's evaluation measures (section 6), plus phoneme-group accuracy and a per-control table.

- activation precision = sum[m_hat=1 & m=1] / sum[m_hat=1] over all (control, frame) pairs of the
  29 rig controls (the share of predicted activity that is right); recall = the same true
  positives / sum[m=1] (the share of true activity found). A control is active where its
  value exceeds schema.ACTIVE_THRESHOLD (or where given activations say so).
- motion-curve difference = mean |v - v_hat| over the (control, frame) pairs where the control is
  active in the truth or in the prediction; all 31 channels (visemes, co-articulation, JA/LI).
  Values are in [0, 1], so it reads as a fraction (x100 = the paper's percentage).
- phoneme-group accuracy: fraction of frames whose predicted group equals the true one.
Clips of different length are compared over their common frames.
"""
from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from . import safe_io
from .result import Animation
from .schema import ACTIVE_THRESHOLD, CHANNELS, N_RIG


@dataclass
class Counts:
    """Sufficient statistics, so scores pool correctly over many clips."""
    tp: np.ndarray = field(default_factory=lambda: np.zeros(N_RIG))
    n_pred: np.ndarray = field(default_factory=lambda: np.zeros(N_RIG))
    n_true: np.ndarray = field(default_factory=lambda: np.zeros(N_RIG))
    diff_sum: np.ndarray = field(default_factory=lambda: np.zeros(len(CHANNELS)))
    diff_n: np.ndarray = field(default_factory=lambda: np.zeros(len(CHANNELS)))
    group_ok: int = 0
    group_n: int = 0
    frames: int = 0

    def add(self, other: "Counts") -> "Counts":
        for k in ("tp", "n_pred", "n_true", "diff_sum", "diff_n"):
            setattr(self, k, getattr(self, k) + getattr(other, k))
        self.group_ok += other.group_ok
        self.group_n += other.group_n
        self.frames += other.frames
        return self


@dataclass
class Scores:
    precision: float
    recall: float
    curve_difference: float
    group_accuracy: Optional[float]
    frames: int
    per_control: Dict[str, Dict[str, float]]

    def to_dict(self) -> Dict:
        return asdict(self)


def counts(pred: np.ndarray, true: np.ndarray, pred_active: Optional[np.ndarray] = None,
           true_active: Optional[np.ndarray] = None, pred_groups: Optional[np.ndarray] = None,
           true_groups: Optional[np.ndarray] = None) -> Counts:
    """Counts for one clip. pred/true: (T, 31) dense values in CHANNELS order."""
    T = min(len(pred), len(true))
    p, t = np.asarray(pred[:T], np.float64), np.asarray(true[:T], np.float64)
    pa = (p > ACTIVE_THRESHOLD) if pred_active is None else np.asarray(pred_active[:T]) > 0.5
    ta = (t > ACTIVE_THRESHOLD) if true_active is None else np.asarray(true_active[:T]) > 0.5
    pa, ta = pa[:, :N_RIG], ta[:, :N_RIG]
    c = Counts()
    c.tp = (pa & ta).sum(0).astype(float)
    c.n_pred = pa.sum(0).astype(float)
    c.n_true = ta.sum(0).astype(float)
    either = np.concatenate([pa | ta, (p[:, N_RIG:] > ACTIVE_THRESHOLD) | (t[:, N_RIG:] > ACTIVE_THRESHOLD)], 1)
    c.diff_sum = (np.abs(p - t) * either).sum(0)
    c.diff_n = either.sum(0).astype(float)
    if pred_groups is not None and true_groups is not None:
        n = min(T, len(pred_groups), len(true_groups))
        c.group_ok = int((np.asarray(pred_groups[:n]) == np.asarray(true_groups[:n])).sum())
        c.group_n = n
    c.frames = T
    return c


def _ratio(a, b) -> float:
    return float(a / b) if b > 0 else float("nan")


def scores(c: Counts) -> Scores:
    per = {}
    for i, name in enumerate(CHANNELS):
        row = {"curve_difference": _ratio(c.diff_sum[i], c.diff_n[i])}
        if i < N_RIG:
            row.update(precision=_ratio(c.tp[i], c.n_pred[i]), recall=_ratio(c.tp[i], c.n_true[i]),
                       true_frames=int(c.n_true[i]))
        per[name] = row
    return Scores(precision=_ratio(c.tp.sum(), c.n_pred.sum()),
                  recall=_ratio(c.tp.sum(), c.n_true.sum()),
                  curve_difference=_ratio(c.diff_sum.sum(), c.diff_n.sum()),
                  group_accuracy=_ratio(c.group_ok, c.group_n) if c.group_n else None,
                  frames=c.frames, per_control=per)


def compare(pred: Animation, true: Animation, where: str = "the two animations") -> Counts:
    """Counts for two Animations on the schema's CHANNELS (ValueError naming `where` otherwise)."""
    for a in (pred, true):
        if tuple(a.channels) != tuple(CHANNELS):
            raise ValueError(f"{where}: the channels are not visemenet's {len(CHANNELS)} JALI "
                             f"channels; score animations written by `visemenet infer`")
    return counts(pred.dense, true.dense, pred_groups=pred.phoneme_groups,
                  true_groups=true.phoneme_groups)


def _json_files(path: str) -> List[str]:
    if os.path.isdir(path):
        return sorted(os.path.join(path, f) for f in os.listdir(path) if f.endswith(".json"))
    return [path]


def evaluate_paths(pred_path: str, true_path: str) -> Tuple[Scores, List[Tuple[str, Scores]]]:
    """Files or folders of Animation JSON (folders matched by file name)."""
    preds, trues = _json_files(pred_path), _json_files(true_path)
    if os.path.isdir(pred_path) != os.path.isdir(true_path):
        raise ValueError("PRED and TRUTH must both be files or both folders")
    if os.path.isdir(pred_path):
        names = sorted(set(map(os.path.basename, preds)) & set(map(os.path.basename, trues)))
        if not names:
            raise ValueError(f"no file names in common between {pred_path} and {true_path}")
        pairs = [(os.path.join(pred_path, n), os.path.join(true_path, n)) for n in names]
    else:
        pairs = [(pred_path, true_path)]
    total, rows = Counts(), []
    for p, t in pairs:
        c = compare(Animation.load(p), Animation.load(t), f"{p} vs {t}")
        rows.append((os.path.basename(p), scores(c)))
        total.add(c)
    if total.frames == 0:
        raise ValueError(f"{pred_path} vs {true_path}: no frames to compare (empty animations); "
                         f"nothing to score")
    return scores(total), rows


def input_files(pred_path: str, true_path: str) -> List[str]:
    """The Animation JSON files evaluate_paths reads (an output must not be one of them)."""
    return _json_files(pred_path) + _json_files(true_path)


def _pct(x: Optional[float], width: int = 0) -> str:
    """A fraction as a percentage; "n/a" where it is undefined (nothing active: 0 / 0)."""
    s = "n/a" if x is None or not np.isfinite(x) else f"{100 * x:.1f}%"
    return f"{s:>{width}}"


def format_table(s: Scores, title: str = "") -> str:
    lines = [title] if title else []
    lines.append(f"precision {_pct(s.precision)}  recall {_pct(s.recall)}  "
                 f"curve difference {_pct(s.curve_difference)}  group accuracy {_pct(s.group_accuracy)}  "
                 f"({s.frames} frames)")
    lines.append(f"{'control':<15}{'precision':>10}{'recall':>8}{'diff':>7}{'frames':>8}")
    for name, r in s.per_control.items():
        lines.append(f"{name:<15}{_pct(r.get('precision'), 10)}{_pct(r.get('recall'), 8)}"
                     f"{_pct(r['curve_difference'], 7)}{r.get('true_frames', 0):>8}")
    return "\n".join(lines)


def _plain(x):
    """Scores as JSON values: an undefined ratio (NaN) is null, never a NaN token."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, (float, np.floating)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def write_json(s: Scores, rows, path: str) -> None:
    """The scores as JSON at `path`, written atomically (safe_io); undefined ratios are null."""
    doc = _plain({"overall": s.to_dict(), "clips": {n: r.to_dict() for n, r in rows}})
    safe_io.write_text(path, json.dumps(doc, indent=1, allow_nan=False))
