"""The animator's edits to generated keys: a fingerprint of every F-Curve the add-on wrote, kept
on its Action, so Generate can tell an untouched Action (refill it) from an edited one (keep it
and write a new take).

What counts as an edit: a key moved, added or removed, its value, interpolation or handle type
changed (dragging an auto-clamped handle turns it ALIGNED), a curve added or removed. Handle
positions are left out: Blender recomputes auto handles itself, and a false 'edited' would only
cost a new take, never keys.
"""
from __future__ import annotations

import hashlib
import json
from typing import List

import numpy as np

from . import compat

FINGERPRINT = "visemenet_keys"      # custom property on our Action: JSON {data_path: digest}


def _digest(fc) -> str:
    kp = fc.keyframe_points
    n = len(kp)
    co = np.zeros(2 * n, np.float32)
    kp.foreach_get("co", co)
    h = hashlib.blake2b(np.round(co.astype(np.float64), 4).tobytes(), digest_size=8)
    for prop in ("interpolation", "handle_left_type", "handle_right_type"):
        a = np.zeros(n, np.int32)
        kp.foreach_get(prop, a)
        h.update(a.tobytes())
    return h.hexdigest()


def _curves(action):
    return {f"{fc.data_path}[{fc.array_index}]": fc for fc in compat.action_fcurves(action)}


def stamp(action) -> None:
    """Record the fingerprint of what the add-on just wrote into `action`."""
    action[FINGERPRINT] = json.dumps({k: _digest(fc) for k, fc in sorted(_curves(action).items())})


def edited(action) -> List[str]:
    """The curves of `action` changed since stamp() (their data paths; '+path' added, '-path'
    removed); [] when untouched or never stamped (an Action from before fingerprints)."""
    raw = action.get(FINGERPRINT)
    if not raw:
        return []
    try:
        before = json.loads(raw)
    except (TypeError, ValueError):
        return ["(unreadable fingerprint)"]
    now = {k: _digest(fc) for k, fc in _curves(action).items()}
    out = [k for k in sorted(now) if k in before and before[k] != now[k]]
    out += ["+" + k for k in sorted(now) if k not in before]
    out += ["-" + k for k in sorted(before) if k not in now]
    return out


def short_names(paths: List[str], limit: int = 4) -> str:
    """'Ah, MBP (+3 more)' from data paths like 'key_blocks["Ah"].value[0]'."""
    names = []
    for p in paths:
        q = p.split('"')
        names.append(q[1] if len(q) >= 3 else p)
    more = f" (+{len(names) - limit} more)" if len(names) > limit else ""
    return ", ".join(names[:limit]) + more
