"""Rig templates and matching: which template fits a face, which of its controls the face
(shape keys), the object (custom properties) and its armature (bones) have, and the mapping
table (a template's controls -> the rig's shape keys, as the animator picks them)."""
from __future__ import annotations

import dataclasses
import os
import re
from functools import lru_cache
from typing import Dict, List, NamedTuple, Optional, Sequence, Tuple

from visemenet_core import rigmap, safe_io, schema

from .settings import LipSyncError

TEMPLATE_PATH_ENV = "VISEMENET_RIG_TEMPLATES"   # extra template folders (os.pathsep-separated)


class Loaded(NamedTuple):
    """The templates that could be read, and why the others could not."""
    templates: Dict[str, rigmap.Template]   # by name: bundled, then the user's (may replace one)
    problems: Tuple[str, ...]               # one line per unreadable user file: 'path: problem'


USER_DIR_NAME = "visemenet_rig_templates"      # under Blender's user config folder


def user_template_dir() -> str:
    """Where "Save as Template" writes: the first folder of $VISEMENET_RIG_TEMPLATES when set,
    else <Blender user config>/visemenet_rig_templates (BLENDER_USER_RESOURCES moves it; kept
    across add-on updates). Not created here."""
    extra = [d for d in os.environ.get(TEMPLATE_PATH_ENV, "").split(os.pathsep) if d]
    if extra:
        return os.path.abspath(extra[0])
    import bpy                                 # only the add-on side asks for Blender's folder
    return os.path.join(bpy.utils.user_resource('CONFIG'), USER_DIR_NAME)


def _folders() -> Tuple[str, ...]:
    """User template folders, lowest precedence first: the config folder, then the variable's."""
    extra = [d for d in os.environ.get(TEMPLATE_PATH_ENV, "").split(os.pathsep) if d]
    try:
        import bpy
        default = os.path.join(bpy.utils.user_resource('CONFIG'), USER_DIR_NAME)
    except ImportError:
        default = None
    return tuple(([default] if default else []) + list(reversed(extra)))


def _stamp(d: str):
    # a folder's listing changes its mtime: a template saved or dropped in is seen at once
    try:
        return os.stat(d).st_mtime_ns
    except OSError:
        return None


@lru_cache(maxsize=8)
def _load(key: Tuple) -> Loaded:
    t = rigmap.load_all()
    problems = []
    for d, _ in key:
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


def _loaded() -> Loaded:
    return _load(tuple((d, _stamp(d)) for d in _folders()))


def templates() -> Dict[str, rigmap.Template]:
    """The bundled templates plus the user's: the user template folder (user_template_dir, where
    the panel saves them), then the folders of $VISEMENET_RIG_TEMPLATES (the first named wins);
    a user template may replace a bundled one of the same name. Read again when a folder
    changes. Unreadable user files are left out (template_problems says which and why)."""
    return _loaded().templates


def template_problems() -> Tuple[str, ...]:
    """'file: problem' for each user template file that could not be used."""
    return _loaded().problems


def template_from_file(path: str) -> rigmap.Template:
    """A template file given by path (the batch CLI's --template PATH.json); LipSyncError with
    one line naming the file when it is missing or not a valid template."""
    try:
        return rigmap.load(path)
    except rigmap.RigTemplateError as ex:
        raise LipSyncError(str(ex)) from None
    except (OSError, RecursionError, ValueError) as ex:
        raise LipSyncError(f"{path}: unreadable template ({type(ex).__name__}: {ex})") from None


def pick_template(names, choice: str = "AUTO", path: str = "") -> rigmap.Match:
    """The template match for shape-key `names`: the file `path` when given, else the template
    named `choice`, else (AUTO) the best detected one."""
    if path:
        return rigmap.match(template_from_file(path), names)
    found = templates()
    if choice in ("AUTO", "", None):
        return rigmap.detect(names, found)
    if choice not in found:
        raise LipSyncError(f"Unknown rig template '{choice}'; choose one of {', '.join(found)}")
    return rigmap.match(found[choice], names)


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


def resolve(obj, template: str = "AUTO", path: str = "") -> RigMatch:
    """Template match on the shape-key names (the file `path`, the template named `template`,
    or AUTO: detected), plus the template's custom-property targets found on the object and
    bone targets found in its armature."""
    return with_extras(obj, pick_template(shape_key_names(obj), template, path))


def with_extras(obj, m: rigmap.Match) -> RigMatch:
    """A shape-key match plus the template's property/bone controls the object and its armature have."""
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


# --- the mapping table --------------------------------------------------------------------------
# Each lip-sync control of a template -> one of the rig's own shape keys, with a weight and an
# enable. Filled from auto-detection (fill), edited in the panel (the rows live on the face:
# Object.lipsync_mapping), turned into what a job keys (mapped_match) and saved as a template of
# the rig's own names (as_template, save_table).
#
# A row's weight w (0..2): the control's value becomes w times what the template gives, for
# w <= 1 exactly (its JALI inputs and its clamp range are both scaled by w); above 1 the inputs
# are scaled and the clamp kept, so the shape reaches full sooner. w = 0, a disabled row or an
# empty shape key: the control is not keyed.
DEFAULT_TEMPLATE = "hand_named"      # the rows an unmatched rig gets: plain mouth controls
MAX_WEIGHT = 2.0


class MapRow(NamedTuple):
    """One row of the table."""
    control: str                     # the template control's target (e.g. 'MouthOpen', 'Ah')
    shape_key: str                   # the rig's shape key that plays it ('' = none)
    weight: float = 1.0              # the weight contract above
    enabled: bool = True


class Table(NamedTuple):
    """A filled table: the template its rows are controls of, and the rows."""
    template: str                    # template name (or, with a template file, that file's name)
    rows: Tuple[MapRow, ...]
    unmatched: bool                  # no template matched the rig: the rows are DEFAULT_TEMPLATE's


def fill(obj, choice: str = "AUTO", path: str = "") -> Table:
    """The table auto-detection gives: the chosen (or detected, or file) template's shape-key
    controls, each with the rig's name that matched it. A rig that matches no template (AUTO)
    gets the DEFAULT_TEMPLATE controls, pre-filled with whatever of them its names match."""
    names = shape_key_names(obj)
    m = pick_template(names, choice, path)
    unmatched = False
    if not path and choice in ("AUTO", "", None) and m.matched == 0:
        t = templates().get(DEFAULT_TEMPLATE)
        if t is not None:
            m, unmatched = rigmap.match(t, names), True
    rows = tuple(MapRow(c.target, m.name_map.get(c.target, ""), 1.0, True)
                 for c in m.template.controls if c.kind == "shape_key")
    return Table(m.template.name, rows, unmatched)


def template_of(name: str, path: str = "") -> rigmap.Template:
    """The template a table's rows belong to (the file when `path` is given)."""
    if path:
        return template_from_file(path)
    t = templates().get(name)
    if t is None:
        raise LipSyncError(f"The mapping table is for the rig template '{name}', which is no longer "
                           f"installed: press Detect Mapping to refill it")
    return t


def weighted(c: rigmap.Control, w: float) -> rigmap.Control:
    """Control c scaled by weight w (the contract above); w == 1 gives c itself."""
    if w == 1.0:
        return c
    k = min(w, 1.0)
    return dataclasses.replace(c, inputs=tuple((ch, x * w) for ch, x in c.inputs),
                               clamp=(c.clamp[0] * k, c.clamp[1] * k))


@dataclasses.dataclass
class MappedMatch(rigmap.Match):
    """A Match made by the mapping table. Closure and open roles come from the unweighted template,
    so a lowered weight never turns a closure into "no closure"."""
    roles: Optional[rigmap.Template] = None

    @property
    def closes(self) -> bool:
        return any(x in self.name_map for x in rigmap.closure_targets(self.roles or self.template))

    @property
    def opens(self) -> bool:
        return any(x in self.name_map for x in rigmap.open_targets(self.roles or self.template))

    def summary(self) -> str:
        return f"{self.matched} of {len(self.required)} {self.template.label} controls mapped"


def mapped_match(obj, t: rigmap.Template, rows: Sequence[MapRow]) -> RigMatch:
    """What a job keys for this table: the template with each row's weight folded in, and each
    enabled row's shape key. LipSyncError (one line) when a row names a shape key the mesh does
    not have, or two rows name the same shape key."""
    by_control = {r.control: r for r in rows}
    have = set(shape_key_names(obj))
    controls, name_map, used, off = [], {}, {}, set()
    for c in t.controls:
        r = by_control.get(c.target)
        if c.kind == "shape_key" and r is not None:
            w = float(min(max(r.weight, 0.0), MAX_WEIGHT))
            if not (r.enabled and r.shape_key and w > 0):
                off.add(c.target)
            else:
                if r.shape_key not in have:
                    raise LipSyncError(f"Mapping: '{r.shape_key}' (for {c.target}) is not a shape key of "
                                       f"'{obj.name}': pick another one, or press Detect Mapping")
                if r.shape_key in used:
                    raise LipSyncError(f"Mapping: shape key '{r.shape_key}' is picked for both "
                                       f"{used[r.shape_key]} and {c.target}: pick one shape key per row")
                used[r.shape_key] = c.target
                name_map[c.target] = r.shape_key
                c = weighted(c, w)
        controls.append(c)
    wt = dataclasses.replace(t, controls=tuple(controls))
    required = [c.target for c in t.controls if c.kind == "shape_key" and not c.optional]
    missing = [x for x in required if x not in name_map and x not in off]
    return with_extras(obj, MappedMatch(wt, name_map, missing, None, roles=t))


_NAME_OK = re.compile(r"[a-z][a-z0-9_]*")


def template_name(text: str) -> str:
    """A valid template name (lower-case identifier) from a label or object name."""
    s = re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")
    if not s or not s[0].isalpha():
        s = "rig_" + s if s else "my_rig"
    return s


def as_template(obj, t: rigmap.Template, rows: Sequence[MapRow], name: str,
                label: str = "") -> rigmap.Template:
    """The table as a template of the rig's own names: one control per mapped row (target = the
    rig's shape key, the row's weight folded into its inputs), the template's property and bone
    controls as they are. LipSyncError when nothing is mapped or the name is not usable."""
    if not _NAME_OK.fullmatch(name or ""):
        raise LipSyncError(f"Template name '{name}' must be a lower-case identifier (letters, digits, _), "
                           f"e.g. '{template_name(name or obj.name)}'")
    bundled = rigmap.load_all()
    if name in bundled:
        raise LipSyncError(f"'{name}' is the bundled {bundled[name].label} template: choose another name")
    m = mapped_match(obj, t, rows)
    wt = m.template
    rename, controls = {}, []
    for c in wt.controls:
        if c.kind != "shape_key":
            controls.append(c)
        elif c.target in m.name_map:
            rename[c.target] = m.name_map[c.target]
            controls.append(dataclasses.replace(c, target=m.name_map[c.target], aliases=()))
    if not rename:
        raise LipSyncError(f"Nothing to save: pick a shape key of '{obj.name}' for at least one row")
    select = None
    if wt.select is not None:
        select = dict(wt.select)
        if select.get("rest") not in rename:
            raise LipSyncError(f"The rest shape {select.get('rest')} of this 2D template must be mapped "
                               f"to save it")
        select["rest"] = rename[select["rest"]]
        select["keep_short"] = [rename[k] for k in select.get("keep_short", []) if k in rename]
    source = (f"Saved from the Lip Sync mapping table: '{obj.name}' mapped on the {t.label} template "
              f"({t.name}); row weights folded into the inputs.")
    return rigmap.Template(name, label or name, tuple(controls), tuple(rename.values()),
                           wt.interpolation, source, {}, wt.style_neutral, select)


def save_table(obj, t: rigmap.Template, rows: Sequence[MapRow], name: str, label: str = "",
         folder: Optional[str] = None) -> str:
    """Write the table as <folder>/<name>.json (default: user_template_dir(), created if
    missing), atomically; returns the path. LipSyncError (one line) on any problem."""
    tm = as_template(obj, t, rows, name, label)
    folder = folder or user_template_dir()
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as ex:
        raise LipSyncError(f"{folder}: cannot create the template folder ({ex.strerror or ex})") from None
    path = os.path.join(folder, f"{name}.json")
    try:
        return rigmap.save(tm, path)
    except safe_io.OutputError as ex:
        raise LipSyncError(str(ex)) from None
    except rigmap.RigTemplateError as ex:
        raise LipSyncError(f"Cannot save the mapping as a template: {ex}") from None


def table_summary(rows: Sequence[MapRow]) -> str:
    """'N of M rows mapped' for the panel."""
    n = sum(1 for r in rows if r.enabled and r.shape_key and r.weight > 0)
    return f"{n} of {len(rows)} mapped"


def rows_of(collection) -> List[MapRow]:
    """MapRows from the panel's CollectionProperty rows (anything with the four fields)."""
    return [MapRow(r.control, r.shape_key, float(r.weight), bool(r.enabled)) for r in collection]
