"""Rig templates and matching: which template fits a face, and which of its controls the face
(shape keys), the object (custom properties) and its armature (bones) have."""
from __future__ import annotations

import os
from functools import lru_cache
from typing import Dict, List, NamedTuple, Tuple

from visemenet_core import rigmap, schema

from .settings import LipSyncError

TEMPLATE_PATH_ENV = "VISEMENET_RIG_TEMPLATES"   # extra template folders (os.pathsep-separated)


class Loaded(NamedTuple):
    """The templates that could be read, and why the others could not."""
    templates: Dict[str, rigmap.Template]   # by name: bundled, then the user's (may replace one)
    problems: Tuple[str, ...]               # one line per unreadable user file: 'path: problem'


@lru_cache(maxsize=4)
def _load(extra_dirs: str) -> Loaded:
    t = rigmap.load_all()
    problems = []
    for d in filter(None, extra_dirs.split(os.pathsep)):
        if not os.path.isdir(d):
            continue
        try:
            files = sorted(f for f in os.listdir(d) if f.endswith(".json"))
        except OSError as ex:
            problems.append(f"{d}: cannot list the folder ({ex.strerror or ex})")
            continue
        for fn in files:
            # one file at a time: a broken user template is skipped and reported, the rest work
            try:
                tm = rigmap.load(os.path.join(d, fn))
            except rigmap.RigTemplateError as ex:
                problems.append(str(ex))
                continue
            except (OSError, RecursionError, ValueError) as ex:
                problems.append(f"{os.path.join(d, fn)}: unreadable ({type(ex).__name__}: {ex})")
                continue
            t[tm.name] = tm
    return Loaded(t, tuple(problems))


def templates() -> Dict[str, rigmap.Template]:
    """The bundled templates plus those in the folders of $VISEMENET_RIG_TEMPLATES (which may
    replace a bundled one of the same name); read again when the variable changes. Unreadable
    user files are left out (template_problems says which and why)."""
    return _load(os.environ.get(TEMPLATE_PATH_ENV, "")).templates


def template_problems() -> Tuple[str, ...]:
    """'file: problem' for each user template file that could not be used."""
    return _load(os.environ.get(TEMPLATE_PATH_ENV, "")).problems


class RigMatch(NamedTuple):
    """A template matched to one face: its shape keys, properties and bones."""
    match: rigmap.Match           # the shape-key match (template, missing, name_set)
    name_map: Dict[str, str]      # control target -> the rig's name (shape key, property or bone)
    extra: Dict[str, str]         # property/bone control target found -> its kind
    extra_missing: List[str]      # property/bone control targets the face and armature lack

    @property
    def template(self) -> rigmap.Template:
        return self.match.template

    @property
    def missing(self) -> List[str]:
        return self.match.missing

    @property
    def matched(self) -> int:
        return self.match.matched

    @property
    def name_set(self):
        return self.match.name_set


def rig_armature(obj):
    """The armature that deforms/parents the face (for bone targets), or None."""
    if obj is None:
        return None
    if obj.type == 'ARMATURE':
        return obj
    for md in getattr(obj, "modifiers", ()):
        if md.type == 'ARMATURE' and md.object is not None:
            return md.object
    p = obj.parent
    return p if p is not None and p.type == 'ARMATURE' else None


def shape_key_names(obj) -> List[str]:
    """The face's shape-key names without the basis ([] for no mesh or no shape keys)."""
    if obj is None or obj.type != 'MESH' or obj.data.shape_keys is None:
        return []
    kb = obj.data.shape_keys.key_blocks
    return [k.name for k in kb[1:]]          # the first block is the basis


def resolve(obj, template: str = "AUTO") -> RigMatch:
    """Template match on the shape-key names, plus the template's custom-property targets found on
    the object and bone targets found in its armature."""
    names = shape_key_names(obj)
    found = templates()
    if template in ("AUTO", "", None):
        m = rigmap.detect(names, found)
    elif template not in found:
        raise LipSyncError(f"Unknown rig template '{template}'; choose one of {', '.join(found)}")
    else:
        m = rigmap.match(found[template], names)
    name_map, extra, extra_missing = dict(m.name_map), {}, []
    arm = rig_armature(obj)
    for c in m.template.controls:
        if c.kind == "custom_property":
            if obj is not None and c.target in obj.keys():
                name_map[c.target] = c.target
                extra[c.target] = c.kind
            else:
                extra_missing.append(c.target)
        elif c.kind == "bone":
            if arm is not None and c.bone in arm.pose.bones:
                name_map[c.target] = c.bone
                extra[c.target] = c.kind
            else:
                extra_missing.append(c.target)
    return RigMatch(m, name_map, extra, extra_missing)


def category(ctrl) -> str:
    """The F-Curve group of a control: 'viseme', 'coartic' or 'field' (its strongest input)."""
    ch, _ = max(ctrl.inputs, key=lambda x: abs(x[1]))
    if ch in schema.COARTIC:
        return "coartic"
    if ch in schema.JALI_FIELD:
        return "field"
    return "viseme"


def describe(m: RigMatch) -> List[str]:
    """What will be keyed, for the panel: e.g. '20 of 20 visemes matched'."""
    t = m.template
    lines = []
    if t.name == "jali":
        for cat, names in (("visemes", schema.VISEMES), ("co-articulation", schema.COARTIC)):
            lines.append(f"{sum(1 for n in names if n in m.name_map)} of {len(names)} {cat} matched")
    else:
        lines.append(m.match.summary())
    n_other = len([c for c in t.controls if c.kind != "shape_key"])
    if n_other:
        lines.append(f"{len(m.extra)} of {n_other} property/bone controls matched")
    if t.name != "jali":
        # the rig's own names, so a hand-named or renamed rig shows what each shape became
        rig_names = [m.name_map[c.target] for c in t.controls
                     if c.kind == "shape_key" and c.target in m.name_map]
        if rig_names:
            more = f" (+{len(rig_names) - 8})" if len(rig_names) > 8 else ""
            lines.append("Keys: " + ", ".join(rig_names[:8]) + more)
    if m.matched and not m.match.closes:
        lines.append("No lip-closure shape: M/B/P stay open")
    if m.matched and not m.match.opens:
        lines.append("No open-mouth shape: vowels stay small")
    missing = list(m.missing) + list(m.extra_missing)
    if missing:
        more = f" (+{len(missing) - 6} more)" if len(missing) > 6 else ""
        lines.append("Missing: " + ", ".join(missing[:6]) + more)
    return lines
