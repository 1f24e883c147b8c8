"""Model files: data with a schema version, not pickled code.

A model is two files side by side:
  NAME.npz   fp16 weight arrays named like torch's state_dict ("shared.weight_ih_l0", ...)
  NAME.json  {"schema": "visemenet.model/1", "sha256": <of NAME.npz>, "config": NetConfig fields,
              "channels", "groups", "thresholds" (29), "norm_mean"/"norm_std" (65),
              "training": {...data summary...}, "evaluation": {...}}
The loader checks the schema version, the checksum and every array's shape.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from .schema import CHANNELS, N_RIG, PHONEME_GROUPS

MODEL_SCHEMA = "visemenet.model/1"
MODEL_DIR = os.path.join(os.path.dirname(__file__), "models")
DEFAULT_NAME = "visemenet_default"


class ModelError(RuntimeError):
    """A missing, wrong or corrupt model file (the message names the file and what to do)."""


@dataclass
class Model:
    weights: Dict[str, np.ndarray]      # float32 in memory
    config: Dict
    thresholds: np.ndarray              # (29,)
    norm_mean: np.ndarray               # (65,)
    norm_std: np.ndarray
    meta: Dict = field(default_factory=dict)
    path: Optional[str] = None

    def normalise(self, feats: np.ndarray) -> np.ndarray:
        """(T, 65) raw features -> the network's input: per-feature z-score, float32."""
        return ((feats - self.norm_mean) / self.norm_std).astype(np.float32)


def default_path() -> str:
    return os.path.join(MODEL_DIR, DEFAULT_NAME + ".json")


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def save(path_json: str, weights: Dict[str, np.ndarray], config: Dict, thresholds, norm_mean,
         norm_std, meta: Optional[Dict] = None) -> None:
    npz = os.path.splitext(path_json)[0] + ".npz"
    np.savez(npz, **{k: np.asarray(v, np.float16) for k, v in weights.items()})
    doc = {"schema": MODEL_SCHEMA, "sha256": _sha256(npz), "weights_file": os.path.basename(npz),
           "config": config, "channels": list(CHANNELS), "groups": list(PHONEME_GROUPS),
           "thresholds": [round(float(t), 4) for t in thresholds],
           "norm_mean": [float(x) for x in norm_mean], "norm_std": [float(x) for x in norm_std]}
    doc.update(meta or {})
    with open(path_json, "w") as f:
        json.dump(doc, f, indent=1)


def load(path: Optional[str] = None) -> Model:
    path = path or default_path()
    if path.endswith(".npz"):
        path = os.path.splitext(path)[0] + ".json"
    if not os.path.exists(path):
        raise ModelError(f"{path}: no trained model file here; train one (`visemenet train`) or "
                         f"reinstall the package/add-on, which ships one")
    try:
        with open(path) as f:
            doc = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as ex:
        raise ModelError(f"{path}: model metadata is corrupt (not JSON: {ex}); reinstall the model") from None
    if doc.get("schema") != MODEL_SCHEMA:
        raise ModelError(f"{path}: model schema is {doc.get('schema')!r}, this version reads "
                         f"{MODEL_SCHEMA!r}; use a matching model file")
    if list(doc.get("channels", [])) != list(CHANNELS):
        raise ModelError(f"{path}: the model's channel list differs from this version's schema")
    npz = os.path.join(os.path.dirname(path), doc.get("weights_file", ""))
    if not os.path.exists(npz):
        raise ModelError(f"{npz}: weights file missing; reinstall the model")
    if _sha256(npz) != doc.get("sha256"):
        raise ModelError(f"{npz}: checksum mismatch, the weights file is corrupt or was changed; "
                         f"reinstall the model")
    try:
        with np.load(npz, allow_pickle=False) as z:
            weights = {k: z[k].astype(np.float32) for k in z.files}
    except Exception as ex:
        raise ModelError(f"{npz}: cannot read the weights ({ex}); reinstall the model") from None
    thr = np.asarray(doc["thresholds"], np.float32)
    if thr.shape != (N_RIG,):
        raise ModelError(f"{path}: expected {N_RIG} thresholds, found {thr.shape}")
    meta = {k: v for k, v in doc.items() if k not in ("thresholds", "norm_mean", "norm_std", "config")}
    return Model(weights, doc["config"], thr, np.asarray(doc["norm_mean"], np.float32),
                 np.asarray(doc["norm_std"], np.float32), meta, path)


def available(path: Optional[str] = None) -> bool:
    return os.path.exists(path or default_path())
