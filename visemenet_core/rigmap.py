"""Rig templates: JALI channels -> the controls of a real rig (numpy only, no bpy).

A template (rig_templates/*.json, format "visemenet.rig_template/1") lists target controls; each
is a weighted sum of JALI channels (schema.CHANNELS, plus the pseudo-channel "_rest" = 1 - the
largest viseme value), clamped, optionally shaped by a gamma curve, and optionally scaled by a
JALI style field:

    base(t)  = gamma(clamp(sum_c w_c * channel_c(t), lo, hi))          (what the rig keys)
    value(t) = clamp(base(t) * strength * gain_S * S(t) / style_neutral, lo, hi)
               where S = JA for style "jaw", LI for style "lip"; no style: clamp(base * strength)

"value" is what the Blender add-on either keys directly onto shape keys, or what its drivers
compute from keyed "base" controls (min/max/product: a simple expression), so both paths agree.

Templates with "interpolation": "constant" (2D mouth charts) instead pick one shape per frame
("select"): the control with the highest base value wins if it is at least `threshold`,
otherwise the rest shape; a choice is held at least `min_hold_s` (a shorter one grows to it,
centred on its own frames: hold_runs), except the shapes listed in `keep_short` (a lip closure
can be shorter than the hold and must still show). The result is
one-hot (0/1). With `"combine": "max"` a base value is the strongest weighted input, not the sum;
a channel may then feed two shapes alike (a viseme that may show as either mouth: rhubarb's Ih, B
or C), and the tie goes to the shape whose next strongest input is stronger (Ih beside Eh shows
C, beside Ee B).

Validation errors name the file and the field (RigTemplateError).
"""
from __future__ import annotations

import os
import re
from dataclasses import dataclass, field
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import numpy as np

from . import safe_io
from .schema import CHANNELS, CHANNEL_INDEX, DENSE_FPS, VISEMES

TEMPLATE_FORMAT = "visemenet.rig_template/1"
KINDS = ("shape_key", "custom_property", "bone")
STYLES = (None, "jaw", "lip")
REST = "_rest"
TIE_TOL = 1e-9                 # base values this close are a tie (one channel feeding two shapes)
BONE_PROPS = ("location", "rotation_euler", "scale")
TEMPLATE_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "rig_templates")


class RigTemplateError(ValueError):
    """A template file that breaks the format (names the file and the field)."""


@dataclass(frozen=True)
class Control:
    target: str                          # shape-key / property / bone name in the rig
    inputs: Tuple[Tuple[str, float], ...]  # (channel, weight)
    kind: str = "shape_key"
    style: Optional[str] = None          # None, "jaw" (JA) or "lip" (LI)
    clamp: Tuple[float, float] = (0.0, 1.0)
    gamma: float = 1.0
    bone: Optional[str] = None           # kind "bone": the pose bone
    prop: str = "rotation_euler"         # kind "bone": location / rotation_euler / scale
    index: int = 0                       # kind "bone": axis
    scale: float = 1.0                   # kind "bone": value -> transform units (radians, m)
    optional: bool = False               # not needed for a match (e.g. JA/LI properties)
    aliases: Tuple[str, ...] = ()        # other names a hand-named rig may give this shape


@dataclass
class Template:
    name: str
    label: str
    controls: Tuple[Control, ...]
    names: Tuple[str, ...]               # every name of the ecosystem (detection, docs)
    interpolation: str = "smooth"
    source: str = ""
    name_sets: Dict[str, Dict[str, str]] = field(default_factory=dict)  # alt naming: target -> name
    style_neutral: float = 0.5
    select: Optional[Dict] = None
    path: Optional[str] = None

    @property
    def constant(self) -> bool:
        return self.interpolation == "constant"

    @property
    def targets(self) -> Tuple[str, ...]:
        return tuple(c.target for c in self.controls)

    def apply(self, dense, strength: float = 1.0, ja_gain: float = 1.0, li_gain: float = 1.0,
              channels: Sequence[str] = CHANNELS, fps: float = DENSE_FPS) -> np.ndarray:
        """(T, len(channels)) dense -> (T, len(controls)) final control values (see module doc)."""
        return apply_template(self, dense, strength, ja_gain, li_gain, channels, fps)

    def base(self, dense, channels: Sequence[str] = CHANNELS) -> np.ndarray:
        return base_values(self, dense, channels)


# --- loading and validation -------------------------------------------------------------------
def _err(where: str, msg: str):
    raise RigTemplateError(f"{where}: {msg}")


def _num(x, where, what):
    if isinstance(x, bool) or not isinstance(x, (int, float)) or not np.isfinite(x):
        _err(where, f"{what} must be a number, got {x!r}")
    return float(x)


def _parse_control(c, where: str) -> Control:
    if not isinstance(c, dict):
        _err(where, "a control must be a JSON object")
    known = {"target", "from", "kind", "style", "clamp", "gamma", "bone", "property", "index",
             "scale", "optional", "comment", "aliases"}
    extra = set(c) - known
    if extra:
        _err(where, f"unknown field(s) {sorted(extra)}; allowed: {sorted(known)}")
    tgt = c.get("target")
    if not isinstance(tgt, str) or not tgt:
        _err(where, "'target' must be a non-empty string")
    where = f"{where} ({tgt})"
    src = c.get("from")
    if not isinstance(src, dict) or not src:
        _err(where, "'from' must be an object {channel: weight} with at least one channel")
    inputs = []
    for ch, w in src.items():
        if ch not in CHANNEL_INDEX and ch != REST:
            _err(where, f"'from' names unknown channel {ch!r}; channels are schema.CHANNELS or {REST!r}")
        inputs.append((ch, _num(w, where, f"weight of {ch!r}")))
    kind = c.get("kind", "shape_key")
    if kind not in KINDS:
        _err(where, f"'kind' must be one of {KINDS}, got {kind!r}")
    style = c.get("style")
    if style not in STYLES:
        _err(where, f"'style' must be one of {STYLES}, got {style!r}")
    cl = c.get("clamp", [0.0, 1.0])
    if not (isinstance(cl, list) and len(cl) == 2):
        _err(where, "'clamp' must be [low, high]")
    lo, hi = _num(cl[0], where, "clamp low"), _num(cl[1], where, "clamp high")
    if not lo < hi:
        _err(where, f"'clamp' low {lo} must be below high {hi}")
    gamma = _num(c.get("gamma", 1.0), where, "'gamma'")
    if gamma <= 0:
        _err(where, "'gamma' must be > 0")
    bone, prop, index, scale = None, "rotation_euler", 0, 1.0
    if kind == "bone":
        bone = c.get("bone")
        if not isinstance(bone, str) or not bone:
            _err(where, "kind 'bone' needs 'bone': the pose bone's name")
        prop = c.get("property", "rotation_euler")
        if prop not in BONE_PROPS:
            _err(where, f"'property' must be one of {BONE_PROPS}, got {prop!r}")
        index = c.get("index", 0)
        if index not in (0, 1, 2):
            _err(where, "'index' must be 0, 1 or 2")
        scale = _num(c.get("scale", 1.0), where, "'scale'")
    aliases = c.get("aliases", [])
    if not isinstance(aliases, list) or not all(isinstance(a, str) and a for a in aliases):
        _err(where, "'aliases' must be a list of non-empty strings")
    return Control(tgt, tuple(inputs), kind, style, (lo, hi), gamma, bone, prop, index, scale,
                   bool(c.get("optional", False)), tuple(aliases))


def parse(d, where: str = "template") -> Template:
    """Validate a template dict and build a Template (RigTemplateError on any problem)."""
    if not isinstance(d, dict):
        _err(where, "not a JSON object")
    if d.get("format") != TEMPLATE_FORMAT:
        _err(where, f"'format' is {d.get('format')!r}, expected {TEMPLATE_FORMAT!r}")
    name = d.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[a-z][a-z0-9_]*", name or ""):
        _err(where, f"'name' must be a lower-case identifier, got {name!r}")
    interp = d.get("interpolation", "smooth")
    if interp not in ("smooth", "constant"):
        _err(where, f"'interpolation' must be 'smooth' or 'constant', got {interp!r}")
    ctrls = d.get("controls")
    if not isinstance(ctrls, list) or not ctrls:
        _err(where, "'controls' must be a non-empty list")
    controls = tuple(_parse_control(c, f"{where}: controls[{i}]") for i, c in enumerate(ctrls))
    seen = set()
    for c in controls:
        if c.target in seen:
            _err(where, f"target {c.target!r} appears twice in 'controls'")
        seen.add(c.target)
    names = d.get("names", [c.target for c in controls])
    if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
        _err(where, "'names' must be a list of strings")
    if len(set(names)) != len(names):
        _err(where, "'names' has duplicates")
    missing = [c.target for c in controls if c.kind == "shape_key" and c.target not in names]
    if missing:
        _err(where, f"shape-key targets not in 'names': {missing}")
    name_sets = d.get("name_sets", {})
    if not isinstance(name_sets, dict):
        _err(where, "'name_sets' must be an object {set: {target: name}}")
    for sname, m in name_sets.items():
        if not isinstance(m, dict) or not all(isinstance(v, str) for v in m.values()):
            _err(where, f"name_sets[{sname!r}] must map target names to strings")
        bad = [k for k in m if k not in names]
        if bad:
            _err(where, f"name_sets[{sname!r}] renames unknown names {bad}")
    select = d.get("select")
    if interp == "constant":
        if not isinstance(select, dict):
            _err(where, "a constant template needs 'select': {rest, threshold, min_hold_s}")
        if select.get("rest") not in seen:
            _err(where, f"select.rest {select.get('rest')!r} is not a control target")
        _num(select.get("threshold", 0.15), where, "select.threshold")
        _num(select.get("min_hold_s", 0.06), where, "select.min_hold_s")
        if select.get("combine", "sum") not in ("sum", "max"):
            _err(where, f"select.combine must be 'sum' or 'max', got {select.get('combine')!r}")
        keep = select.get("keep_short", [])
        if not isinstance(keep, list) or any(k not in seen for k in keep):
            _err(where, f"select.keep_short {keep!r} must be a list of control targets")
    neutral = _num(d.get("style_neutral", 0.5), where, "'style_neutral'")
    if neutral <= 0:
        _err(where, "'style_neutral' must be > 0")
    return Template(name, str(d.get("label", name)), controls, tuple(names), interp,
                    str(d.get("source", "")), {k: dict(v) for k, v in name_sets.items()},
                    neutral, select)


def load(path: str) -> Template:
    if not os.path.exists(path):
        raise RigTemplateError(f"{path}: template file not found")
    t = parse(safe_io.load_json(path, RigTemplateError), path)
    t.path = path
    return t


def template_dir() -> str:
    """rig_templates/ of the source tree, or the copy inside the Blender extension (visemenet_core
    vendored next to rig_templates/)."""
    here = os.path.dirname(os.path.abspath(__file__))
    for cand in (os.path.join(here, "rig_templates"), TEMPLATE_DIR,
                 os.path.join(os.path.dirname(here), "rig_templates")):
        if os.path.isdir(cand):
            return cand
    return TEMPLATE_DIR


def load_all(directory: Optional[str] = None) -> Dict[str, Template]:
    """All *.json templates of a folder, by name (sorted)."""
    directory = directory or template_dir()
    out = {}
    for fn in sorted(os.listdir(directory)):
        if fn.endswith(".json"):
            t = load(os.path.join(directory, fn))
            if t.name in out:
                raise RigTemplateError(f"{fn}: template name {t.name!r} also used by {out[t.name].path}")
            out[t.name] = t
    return out


def is_template_path(value: str) -> bool:
    """A --template value names a file (PATH.json, or anything with a folder in it), not a template
    name (the CLIs accept both)."""
    return value.lower().endswith(".json") or os.sep in value or (os.altsep or os.sep) in value


def get(name: str, directory: Optional[str] = None) -> Template:
    allt = load_all(directory)
    if name not in allt:
        raise RigTemplateError(f"unknown rig template {name!r}; known: {', '.join(allt)}")
    return allt[name]


# --- applying ---------------------------------------------------------------------------------
def _channel_matrix(dense, channels: Sequence[str]) -> Tuple[np.ndarray, Dict[str, int]]:
    dense = np.asarray(dense, np.float64)
    idx = {c: i for i, c in enumerate(channels)}
    if dense.ndim != 2 or dense.shape[1] != len(channels):
        raise ValueError(f"dense must be (frames, {len(channels)}), got {dense.shape}")
    return dense, idx


def _rest(dense, idx) -> np.ndarray:
    vis = [idx[v] for v in VISEMES if v in idx]
    return 1.0 - np.max(dense[:, vis], axis=1) if vis else np.ones(len(dense))


def _inputs(t: Template, dense, channels: Sequence[str]):
    """Per control, its weighted inputs: a list of (T, k) arrays (k >= 1; zeros for no input)."""
    dense, idx = _channel_matrix(dense, channels)
    rest = None
    out = []
    for c in t.controls:
        cols = []
        for ch, w in c.inputs:
            if ch == REST:
                rest = _rest(dense, idx) if rest is None else rest
                cols.append(w * rest)
            elif ch in idx:
                cols.append(w * dense[:, idx[ch]])
        out.append(np.stack(cols, axis=1) if cols else np.zeros((dense.shape[0], 1)))
    return out


def _uses_max(t: Template) -> bool:
    return (t.select or {}).get("combine", "sum") == "max"


def base_values(t: Template, dense, channels: Sequence[str] = CHANNELS) -> np.ndarray:
    """(T, len(controls)) base control values: gamma(clamp(weighted sum)), before style/strength.
    A constant template with select.combine = "max" takes its strongest weighted input instead of
    the sum (one shape at a time: a shape fed by many channels must not win by adding them up)."""
    return _combine(t, _inputs(t, dense, channels))


def _combine(t: Template, ins) -> np.ndarray:
    """base_values from _inputs' per-control arrays."""
    use_max = _uses_max(t)
    out = np.zeros((ins[0].shape[0] if ins else 0, len(t.controls)))
    for j, (c, x) in enumerate(zip(t.controls, ins)):
        acc = np.maximum(x.max(axis=1), 0.0) if use_max else x.sum(axis=1)
        lo, hi = c.clamp
        acc = np.clip(acc, lo, hi)
        if c.gamma != 1.0:
            # gamma on the [lo, hi] span keeps the ends fixed
            acc = lo + (hi - lo) * ((acc - lo) / (hi - lo)) ** c.gamma
        out[:, j] = acc
    return out


def runner_up_values(t: Template, dense, channels: Sequence[str] = CHANNELS) -> np.ndarray:
    """(T, len(controls)): each control's second strongest weighted input (0 for a control with
    one input). select_shapes breaks a tie of base values with it (combine "max")."""
    return _runner_up(_inputs(t, dense, channels))


def _runner_up(ins) -> np.ndarray:
    out = np.zeros((ins[0].shape[0] if ins else 0, len(ins)))
    for j, x in enumerate(ins):
        if x.shape[1] > 1:
            out[:, j] = np.partition(x, x.shape[1] - 2, axis=1)[:, -2]
    return out


def style_field(t: Template, dense, channels: Sequence[str] = CHANNELS):
    """JA and LI (T,) of the dense curves (zeros if absent)."""
    dense, idx = _channel_matrix(dense, channels)
    z = np.zeros(dense.shape[0])
    return (dense[:, idx["JA"]] if "JA" in idx else z), (dense[:, idx["LI"]] if "LI" in idx else z)


def finish(t: Template, base: np.ndarray, ja: np.ndarray, li: np.ndarray, strength: float = 1.0,
           ja_gain: float = 1.0, li_gain: float = 1.0) -> np.ndarray:
    """base (T, n) + style field -> final values; the drivers compute exactly this per frame."""
    out = np.empty_like(base)
    for j, c in enumerate(t.controls):
        v = base[:, j] * strength
        if c.style == "jaw":
            v = v * ja_gain * ja / t.style_neutral
        elif c.style == "lip":
            v = v * li_gain * li / t.style_neutral
        out[:, j] = np.clip(v, *c.clamp)
    return out


def apply_template(t: Template, dense, strength: float = 1.0, ja_gain: float = 1.0,
                   li_gain: float = 1.0, channels: Sequence[str] = CHANNELS,
                   fps: float = DENSE_FPS) -> np.ndarray:
    """Dense JALI curves -> (T, len(controls)) control values (one-hot holds for constant templates)."""
    ins = _inputs(t, dense, channels)          # once: the base values and the runner-ups read it
    base = _combine(t, ins)
    if t.constant:
        return select_shapes(t, base, fps, _runner_up(ins) if _uses_max(t) else None)
    ja, li = style_field(t, dense, channels)
    return finish(t, base, ja, li, strength, ja_gain, li_gain)


def select_shapes(t: Template, base: np.ndarray, fps: float = DENSE_FPS,
                  runner_up: Optional[np.ndarray] = None) -> np.ndarray:
    """Constant templates: one shape per frame (one-hot), rest below the threshold, min hold.
    runner_up: optional (T, n) second strongest inputs (runner_up_values); among shapes tied at
    a frame's highest base value it picks the one with the stronger runner-up (without it, or on
    a tie there too, the first in the template's order)."""
    sel = t.select or {}
    rest = t.targets.index(sel["rest"])
    thr = float(sel.get("threshold", 0.15))
    hold = max(1, int(round(float(sel.get("min_hold_s", 0.06)) * fps)))
    keep = {t.targets.index(k) for k in sel.get("keep_short", [])}
    T = base.shape[0]
    if runner_up is not None and T:
        tied = base >= base.max(axis=1, keepdims=True) - TIE_TOL
        top = np.argmax(np.where(tied, runner_up, -np.inf), axis=1)
    else:
        top = np.argmax(base, axis=1) if T else np.zeros(0, int)
    choice = np.where(base.max(axis=1) >= thr, top, rest) if T else np.zeros(0, int)
    choice = hold_runs(choice, hold, keep)
    onehot = np.zeros_like(base)
    if T:
        onehot[np.arange(T), choice] = 1.0
    return onehot


def hold_runs(choice: np.ndarray, hold: int, keep=frozenset(), centre: bool = True) -> np.ndarray:
    """(T,) shape index per frame -> (T,) the same with every run at least `hold` frames long,
    except runs of the shapes in `keep` (a lip closure shorter than the hold must still show) and
    a first run (nothing before it to take frames from).

    A short run grows to the hold centred on where it was: half the missing frames come from the
    run before it, half from the run after it (issue 13, round 29: extending it into the next run
    only moved each short vowel up to 30 ms late: the Rhubarb export's shape agreement on the
    real-speech dev set 0.878 -> 0.881 with this). A neighbour gives frames only if it is not
    a `keep` shape and keeps at least the hold itself, so a run that was long enough never turns
    short or vanishes. When one side cannot give its half, the other gives them all; when neither
    can, the short run merges into the run before it.
    centre=False is the rule before round 29: the frames come from the run after only, which
    keeps at least one frame (a whole hold when it ends the clip) and, left short, grows in turn."""
    out = np.asarray(choice).tolist()
    T = len(out)

    def run_end(a: int) -> int:
        b = a
        while b < T and out[b] == out[a]:
            b += 1
        return b

    t, start_prev = 0, None                               # the run before: [start_prev, t)
    while t < T:
        u = run_end(t)                                    # this run: [t, u)
        if u - t >= hold or out[t] in keep or start_prev is None:
            start_prev, t = t, u
            continue
        need = hold - (u - t)
        v = run_end(u) if u < T else u                    # the run after: [u, v)
        prev_gives = lambda n: out[start_prev] not in keep and (t - start_prev) - n >= hold
        next_gives = lambda n: (u < T and out[u] not in keep
                                and (v - u) - n >= (hold if centre or v == T else 1))
        left = need // 2 if centre else 0                 # frames from the run before
        if not (prev_gives(left) and next_gives(need - left)):   # a side cannot give its part
            if next_gives(need):
                left = 0
            elif centre and prev_gives(need):
                left = need
            else:
                left = None
        if left is None:                                  # merge into the run before
            out[t:u] = [out[start_prev]] * (u - t)
            t = run_end(u) if u < T and out[u] == out[start_prev] else u   # past a run it joined
            continue
        right = need - left
        out[t - left:t] = [out[t]] * left
        out[u:u + right] = [out[t]] * right
        start_prev, t = t - left, u + right
    return np.asarray(out, dtype=int)


def shape_sequence(t: Template, dense, channels: Sequence[str] = CHANNELS,
                   fps: float = DENSE_FPS) -> List[Tuple[float, str]]:
    """Constant templates: [(start_seconds, target)] at every change of shape."""
    onehot = apply_template(t, dense, channels=channels, fps=fps)
    if len(onehot) == 0:
        return []
    choice = np.argmax(onehot, axis=1)
    starts = np.flatnonzero(np.r_[True, choice[1:] != choice[:-1]])
    return [(float(i) / fps, t.targets[choice[i]]) for i in starts]


# --- auto-detection ---------------------------------------------------------------------------
def _norm(s: str) -> str:
    # letters of any script survive (MMD's あいうえお), only case, spaces and punctuation go
    return "".join(ch for ch in s.lower() if ch.isalnum())


CLOSURE_INPUTS = ("MBP", "lips_MMM")    # a control fed mostly by these closes the lips
OPEN_INPUTS = ("Ah", "Aa")              # ... by these opens the mouth wide
_ROLE_WEIGHT = 0.5                      # the least weight that gives a control such a role


def _has_role(c: Control, inputs) -> bool:
    return c.kind == "shape_key" and any(ch in inputs and w >= _ROLE_WEIGHT for ch, w in c.inputs)


def closure_targets(t: Template) -> Tuple[str, ...]:
    """The template's shape-key controls that close the lips (MBP)."""
    return tuple(c.target for c in t.controls if _has_role(c, CLOSURE_INPUTS))


def open_targets(t: Template) -> Tuple[str, ...]:
    """The template's shape-key controls that open the mouth (Ah / Aa)."""
    return tuple(c.target for c in t.controls if _has_role(c, OPEN_INPUTS))


@dataclass
class Match:
    template: Template
    name_map: Dict[str, str]             # control target -> the rig's name
    missing: List[str]                   # required shape-key targets the rig lacks
    name_set: Optional[str] = None       # which alternative naming matched (e.g. "vrc")

    @property
    def required(self) -> List[str]:
        return [c.target for c in self.template.controls if c.kind == "shape_key" and not c.optional]

    @property
    def matched(self) -> int:
        return sum(1 for t in self.required if t in self.name_map)

    @property
    def score(self) -> float:
        r = len(self.required)
        return self.matched / r if r else 0.0

    @property
    def closes(self) -> bool:
        """The rig has a shape of this template that closes the lips."""
        return any(x in self.name_map for x in closure_targets(self.template))

    @property
    def opens(self) -> bool:
        """The rig has a shape of this template that opens the mouth."""
        return any(x in self.name_map for x in open_targets(self.template))

    @property
    def covers_mouth(self) -> bool:
        """Both a closure and an open shape found: the least a lip-sync needs to read as speech."""
        return self.closes and self.opens

    def summary(self) -> str:
        s = f"{self.matched} of {len(self.required)} {self.template.label} controls matched"
        if self.name_set:
            s += f" ({self.name_set} names)"
        return s


def match(t: Template, names: Iterable[str]) -> Match:
    """Which of a template's shape-key targets a rig has: exact names first, then any alternative
    name set, then case/punctuation-insensitive names, then the control's aliases (same order)."""
    names = list(names)
    have = set(names)
    by_norm = {}
    for n in names:
        by_norm.setdefault(_norm(n), n)
    best = None
    for set_name, renames in [(None, {})] + list(t.name_sets.items()):
        nm = {}
        for c in t.controls:
            if c.kind != "shape_key":
                continue
            want = renames.get(c.target, c.target)
            for cand in (want,) + c.aliases:
                if cand in have:
                    nm[c.target] = cand
                    break
                if _norm(cand) in by_norm:
                    nm[c.target] = by_norm[_norm(cand)]
                    break
        m = Match(t, nm, [], set_name)
        if best is None or m.matched > best.matched:
            best = m
    best.missing = [x for x in best.required if x not in best.name_map]
    return best


def detect(names: Iterable[str], templates: Optional[Dict[str, Template]] = None) -> Match:
    """The template whose names a rig (its shape-key names) matches best, ranked by
    1. covering the mouth: a closure and an open shape both found (a 2D chart that matches a 3D
       vowel rig's E, O, U but neither closure nor open never wins over one that does),
    2. the number of its required shapes found, 3. the fraction found,
    4. a smooth template before a constant (2D) one,
    5. the template whose full ecosystem name list covers more of the rig's names."""
    names = list(names)
    templates = templates or load_all()
    norm_names = {_norm(n) for n in names}

    def key(m: Match):
        eco = {_norm(x) for x in m.template.names}
        for r in m.template.name_sets.values():
            eco |= {_norm(x) for x in r.values()}
        for c in m.template.controls:
            eco |= {_norm(x) for x in c.aliases}
        return (m.covers_mouth, m.matched, m.score, not m.template.constant, len(norm_names & eco))
    ms = [match(t, names) for t in templates.values()]
    return max(ms, key=key)


# --- writing ----------------------------------------------------------------------------------
def template_to_dict(t: Template) -> Dict:
    """A Template as the JSON object `parse` reads back into an equal Template (format
    visemenet.rig_template/1); fields at their defaults are left out."""
    controls = []
    for c in t.controls:
        d: Dict = {"target": c.target, "from": {ch: float(w) for ch, w in c.inputs}}
        if c.kind != "shape_key":
            d["kind"] = c.kind
        if c.style is not None:
            d["style"] = c.style
        if tuple(c.clamp) != (0.0, 1.0):
            d["clamp"] = [float(c.clamp[0]), float(c.clamp[1])]
        if c.gamma != 1.0:
            d["gamma"] = float(c.gamma)
        if c.kind == "bone":
            d.update(bone=c.bone, property=c.prop, index=int(c.index), scale=float(c.scale))
        if c.optional:
            d["optional"] = True
        if c.aliases:
            d["aliases"] = list(c.aliases)
        controls.append(d)
    out: Dict = {"format": TEMPLATE_FORMAT, "name": t.name, "label": t.label, "source": t.source,
                 "interpolation": t.interpolation, "style_neutral": float(t.style_neutral),
                 "names": list(t.names)}
    if t.name_sets:
        out["name_sets"] = {k: dict(v) for k, v in t.name_sets.items()}
    if t.select is not None:
        out["select"] = dict(t.select)
    out["controls"] = controls
    return out


def save(t: Template, path: str) -> str:
    """Write `t` as a template file, all or nothing (safe_io.atomic_write: a temporary file in the
    same folder, then os.replace). The JSON is validated by `parse` first, so a file this writes
    always loads; RigTemplateError names the problem, safe_io.OutputError a write failure."""
    import json
    d = template_to_dict(t)
    parse(json.loads(json.dumps(d)), path)        # refuse to write what could not be read back
    safe_io.write_text(path, json.dumps(d, indent=1, ensure_ascii=False) + "\n")
    return path
