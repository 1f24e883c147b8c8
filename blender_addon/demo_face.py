"""Demo face (bpy): a simple but real mouth rig built from code, deterministic.

One mesh "Face": a face mask around the mouth with lips (inner, middle, outer lip rings), a jaw
(the lower face rotates about a pivot behind the mouth), upper and lower teeth and a tongue.
Every shape key is a pose of a few mouth parameters (jaw, lip rounding/spread, closure, lower lip
tuck, lip parting, tongue), so each viseme looks like what it says.

naming: "jali" (a shape key per JALI viseme and co-articulation control, plus a LipSync controller
with JA/LI and gains driving them), "arkit52" (the 52 ARKit names) or "oculus15" (the 15 Oculus
visemes; vrc=True: VRChat's vrc.v_* names).
Run headless: python -c "import bpy, blender_addon.demo_face as d; d.build(bpy.context.scene)".
"""
from __future__ import annotations

import math
from typing import Dict

import bpy
import numpy as np

# mouth parameters of each pose (missing = 0); jaw < 0 clenches
P = Dict[str, float]
JALI_POSES: Dict[str, P] = {
    "Ah": {"jaw": .8, "part": .3}, "Aa": {"jaw": .65, "spread": .3, "part": .3},
    "Eh": {"jaw": .45, "spread": .3, "part": .2}, "Ee": {"jaw": .15, "spread": .8, "part": .15},
    "Ih": {"jaw": .25, "spread": .5, "part": .15}, "Oh": {"jaw": .5, "round": .6, "part": .2},
    "Uh": {"jaw": .4, "part": .2}, "U": {"jaw": .15, "round": 1.0}, "Eu": {"jaw": .25, "round": .7},
    "Schwa": {"jaw": .3, "part": .1}, "R": {"jaw": .2, "round": .5},
    "S": {"jaw": .05, "spread": .4, "part": .12}, "ShChZh": {"jaw": .1, "round": .6, "part": .15},
    "Th": {"jaw": .15, "tongue_out": 1.0}, "JY": {"jaw": .15, "spread": .5},
    "LNTD": {"jaw": .2, "tongue_tip": 1.0}, "GK": {"jaw": .25, "tongue_back": 1.0},
    "MBP": {"close": 1.0, "press": .5}, "FV": {"tuck": 1.0, "upper": .4, "jaw": .05}, "WA_PEDAL": {"jaw": .1, "round": 1.0},
    "tongue_LNTD": {"tongue_tip": 1.0}, "tongue_GK": {"tongue_back": 1.0},
    "tongue_Th": {"tongue_out": 1.0}, "lips_MMM": {"close": 1.0, "press": 1.0},
    "lips_FFF": {"tuck": 1.0}, "lips_WA_PEDAL": {"round": .8}, "lips_YA_PEDAL": {"spread": .7},
    "lips_flare": {"round": .3, "part": .25}, "jaw_clench": {"jaw": -.08, "spread": .2},
}
ARKIT_POSES: Dict[str, P] = {
    "jawOpen": {"jaw": 1.0}, "mouthClose": {"close": 1.0}, "mouthFunnel": {"round": .6, "part": .3},
    "mouthPucker": {"round": 1.0}, "mouthRollLower": {"tuck": .8}, "mouthRollUpper": {"close": .3},
    "mouthShrugLower": {"tuck": .3}, "mouthShrugUpper": {"close": .2}, "tongueOut": {"tongue_out": 1.0},
    "jawForward": {"round": .1}, "mouthLeft": {"shift": 1.0}, "mouthRight": {"shift": -1.0},
}
for side, sg in (("Left", 1.0), ("Right", -1.0)):
    ARKIT_POSES.update({
        f"mouthPress{side}": {"press": .5, "side": sg}, f"mouthStretch{side}": {"spread": .5, "side": sg},
        f"mouthSmile{side}": {"spread": .4, "smile": 1.0, "side": sg},
        f"mouthFrown{side}": {"smile": -1.0, "side": sg}, f"mouthDimple{side}": {"spread": .2, "side": sg},
        f"mouthUpperUp{side}": {"upper": 1.0, "side": sg}, f"mouthLowerDown{side}": {"lower": 1.0, "side": sg}})
OCULUS_POSES: Dict[str, P] = {
    "sil": {}, "PP": {"close": 1.0, "press": .5}, "FF": {"tuck": 1.0}, "TH": {"jaw": .15, "tongue_out": 1.0},
    "DD": {"jaw": .2, "tongue_tip": 1.0}, "kk": {"jaw": .25, "tongue_back": 1.0},
    "CH": {"jaw": .1, "round": .6, "part": .15}, "SS": {"jaw": .05, "spread": .4, "part": .12},
    "nn": {"jaw": .15, "tongue_tip": .8}, "RR": {"jaw": .2, "round": .5}, "aa": {"jaw": .8, "part": .3},
    "E": {"jaw": .45, "spread": .3, "part": .2}, "ih": {"jaw": .25, "spread": .5, "part": .15},
    "oh": {"jaw": .5, "round": .6, "part": .2}, "ou": {"jaw": .15, "round": 1.0},
}

NA = 48                                      # vertices around the mouth per ring
RINGS = [  # (half width x, half height z, forward offset y, part) from the lip line outwards
    (0.150, 0.006, -0.010, "lip_in"), (0.165, 0.030, -0.030, "lip_mid"), (0.185, 0.060, -0.018, "lip_out"),
    (0.22, 0.10, 0.0, "face"), (0.27, 0.16, 0.01, "face"), (0.33, 0.24, 0.02, "face"),
    (0.40, 0.33, 0.04, "face"), (0.48, 0.43, 0.07, "face"), (0.56, 0.55, 0.10, "face")]
PIVOT = np.array([0.0, 0.42, 0.10])          # jaw hinge, behind and above the mouth (m)
JAW_DEG = 20.0


def _smooth(x):
    x = np.clip(x, 0, 1)
    return x * x * (3 - 2 * x)


def _geometry():
    """Rest vertices (N, 3), faces, part label per vertex, angle per vertex (for lips)."""
    verts, parts, ang, faces, mats = [], [], [], [], []
    th = np.linspace(0, 2 * np.pi, NA, endpoint=False)
    for a, b, y, part in RINGS:
        for t in th:
            x, z = a * math.cos(t), b * math.sin(t)
            curv = 0.35 * (x * x) + 0.15 * (z * z)     # the face curves back at the sides
            verts.append((x, y + curv, z))
            parts.append(part)
            ang.append(t)
    for r in range(len(RINGS) - 1):
        for i in range(NA):
            j = (i + 1) % NA
            faces.append((r * NA + i, r * NA + j, (r + 1) * NA + j, (r + 1) * NA + i))
            mats.append(1 if RINGS[r][3].startswith("lip") and RINGS[r + 1][3].startswith("lip") else 0)
    base = len(verts)
    # teeth: two ribbons on an arc behind the lips (upper fixed, lower follows the jaw)
    arc = np.linspace(np.radians(200), np.radians(340), 13)
    for part, z0, z1 in (("teeth_up", 0.004, 0.030), ("teeth_lo", -0.030, -0.004)):
        s = len(verts)
        for t in arc:
            x, y = 0.12 * math.cos(t), 0.10 + 0.09 * math.sin(t)
            verts += [(x, y, z0), (x, y, z1)]
            parts += [part, part]
            ang += [0.0, 0.0]
        for k in range(len(arc) - 1):
            faces.append((s + 2 * k, s + 2 * k + 2, s + 2 * k + 3, s + 2 * k + 1))
            mats.append(2)
    # mouth cavity: a dark wall behind the teeth, so an open mouth reads as open
    s = len(verts)
    for zz in (-0.09, 0.05):
        for xx in (-0.16, 0.0, 0.16):
            verts.append((xx, 0.16 + 0.6 * xx * xx, zz))
            parts.append("cavity")
            ang.append(0.0)
    faces += [(s, s + 1, s + 4, s + 3), (s + 1, s + 2, s + 5, s + 4)]
    mats += [4, 4]
    # tongue: a small grid lying in the mouth
    s = len(verts)
    tx, ty = np.linspace(-0.06, 0.06, 5), np.linspace(0.02, 0.14, 6)
    for yy in ty:
        for xx in tx:
            verts.append((xx, yy, -0.02 - 0.3 * xx * xx))
            parts.append("tongue")
            ang.append(0.0)
    for r in range(len(ty) - 1):
        for c in range(len(tx) - 1):
            i = s + r * len(tx) + c
            faces.append((i, i + 1, i + 1 + len(tx), i + len(tx)))
            mats.append(3)
    return np.array(verts), faces, np.array(parts), np.array(ang), mats, base


def pose(p: P, rest=None):
    """Vertex positions (N, 3) of the mouth pose p (parameters as in JALI_POSES)."""
    v0, _, parts, ang, _, _ = rest or _GEO
    v = v0.copy()
    x, y, z = v[:, 0].copy(), v[:, 1].copy(), v[:, 2].copy()
    g = lambda k: float(p.get(k, 0.0))
    side = g("side")
    sw = np.ones(len(v)) if side == 0 else _smooth(0.5 + 2.5 * side * x)   # one side only
    lip = np.isin(parts, ["lip_in", "lip_mid", "lip_out"])
    near = _smooth(1.0 - (np.hypot(x / 0.3, z / 0.25) - 0.5) / 1.2)        # mouth region falloff
    near = np.where(np.isin(parts, ["teeth_up", "teeth_lo", "tongue", "cavity"]), 0.0, near)
    upper = (z > 0) | (lip & (np.sin(ang) > 0))
    # jaw weight: the lower lip and chin follow fully, the cheeks blend out towards the sides
    lower_face = _smooth((0.01 - z) / 0.10) * _smooth(1.0 - (np.abs(x) - 0.12) / 0.35)
    lower_face = np.where(lip & (np.sin(ang) < 0), 1.0, np.where(lip, 0.0, lower_face))
    jaw_w = np.where(parts == "teeth_lo", 1.0, np.where(parts == "tongue", 0.8, np.where(np.isin(parts, ["teeth_up", "cavity"]), 0, lower_face)))
    lower_lip = lip & (np.sin(ang) < 0)
    # lip shapes (before the jaw): rounding narrows and pushes forward, spread widens
    rnd, spr = g("round"), g("spread")
    k = near * sw
    x = x * (1 - 0.38 * rnd * k + 0.22 * spr * k)
    y = y - 0.045 * rnd * k * np.where(lip, 1.0, 0.5) + 0.01 * spr * k
    z = z * (1 - 0.25 * spr * k * lip) + np.where(lip, 0.35 * rnd * z * k, 0)
    # parting/raising lips, smile corners, lateral shift
    inner = (parts == "lip_in") | (parts == "lip_mid")
    z = z + np.where(upper & inner, 0.012 * (g("part") + g("upper")) * sw, 0)
    z = z - np.where(lower_lip & inner, 0.012 * (g("part") + g("lower")) * sw, 0)
    corner = np.abs(np.cos(ang)) ** 4 * lip
    z = z + 0.02 * g("smile") * corner * sw
    x = x + 0.03 * g("shift") * near
    # lower lip tucked under the upper teeth (f v)
    tuck = g("tuck")
    z = z + np.where(lower_lip, 0.022 * tuck * sw, 0)
    y = y + np.where(lower_lip, 0.025 * tuck * sw, 0)
    # jaw rotation about the hinge
    jaw = g("jaw")
    ang_j = -np.radians(JAW_DEG) * jaw * jaw_w         # chin down and back
    py, pz = y - PIVOT[1], z - PIVOT[2]
    c, s = np.cos(ang_j), np.sin(ang_j)
    y2 = PIVOT[1] + py * c + pz * s
    z2 = PIVOT[2] - py * s + pz * c
    # closure: lips meet at the lip line even when the jaw hangs a little; press flattens them
    close, press = g("close"), g("press")
    if close or press:
        tgt = np.where(upper, 0.0005, -0.0005)
        m = (parts == "lip_in") * close * sw
        z2 = z2 * (1 - m) + tgt * m
        mm = (parts == "lip_mid") * close * sw
        z2 = z2 * (1 - 0.6 * mm) + 0.6 * mm * np.where(upper, 0.012, -0.012)
        y2 = y2 + 0.012 * press * lip * sw
    # tongue
    tg = parts == "tongue"
    tip = _smooth((0.08 - v0[:, 1]) / 0.06) * tg
    back = _smooth((v0[:, 1] - 0.06) / 0.06) * tg
    z2 = z2 + 0.03 * g("tongue_tip") * tip + 0.03 * g("tongue_back") * back
    y2 = y2 - 0.09 * g("tongue_out") * tip
    z2 = z2 + 0.01 * g("tongue_out") * tip
    return np.stack([x, y2, z2], 1)


_GEO = _geometry()


def _material(name, color):
    m = bpy.data.materials.get(name) or bpy.data.materials.new(name)
    m.diffuse_color = color
    return m


def build(scene=None, naming: str = "jali", name: str = None, vrc: bool = False, controller: bool = True):
    """Create the demo face in `scene`; returns the object. Same geometry and keys every run."""
    scene = scene or bpy.context.scene
    poses = {"jali": JALI_POSES, "arkit52": ARKIT_POSES, "oculus15": OCULUS_POSES}[naming]
    keys = list(poses)
    if naming == "arkit52":
        from .rigs import templates
        keys = list(templates()["arkit52"].names)          # all 52, eyes/brows as empty keys
    name = name or {"jali": "Face", "arkit52": "FaceARKit", "oculus15": "FaceOculus"}[naming]
    v0, faces, _, _, mats, _ = _GEO
    me = bpy.data.meshes.new(name)
    me.from_pydata([tuple(p) for p in v0], [], faces)
    for mname, col in (("Skin", (0.85, 0.62, 0.5, 1)), ("Lips", (0.7, 0.25, 0.28, 1)),
                       ("Teeth", (0.95, 0.95, 0.9, 1)), ("Tongue", (0.8, 0.35, 0.4, 1)), ("Mouth", (0.12, 0.03, 0.04, 1))):
        me.materials.append(_material(mname, col))
    me.polygons.foreach_set("material_index", np.array(mats, np.int32))
    me.polygons.foreach_set("use_smooth", np.ones(len(faces), bool))
    me.update()
    ob = bpy.data.objects.new(name, me)
    scene.collection.objects.link(ob)
    ob.shape_key_add(name="Basis", from_mix=False)
    for k in keys:
        label = ("vrc.v_" + k.lower()) if (vrc and naming == "oculus15") else k
        kb = ob.shape_key_add(name=label, from_mix=False)
        co = pose(poses.get(k, {})).astype(np.float32).ravel()
        kb.data.foreach_set("co", co)
        kb.value = 0.0                       # shape_key_add leaves new keys at 1.0 on 5.0
        kb.slider_min, kb.slider_max = 0.0, 1.0
    me.update()
    if naming == "jali" and controller:
        from . import drivers, rigs
        t = rigs.templates()["jali"]
        ctrl = drivers.ensure_controller(scene, ob, t)
        drivers.ensure_drivers(ob, ctrl, rigs.resolve(ob, "jali"))
    return ob
