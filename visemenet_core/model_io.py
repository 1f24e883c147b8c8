"""Model files: data with a schema version, not pickled code.

A model is two files side by side:
  NAME.npz   fp16 weight arrays named like torch's state_dict ("shared.weight_ih_l0", ...)
  NAME.json  {"schema": "visemenet.model/1", "sha256": <of NAME.npz>, "config": NetConfig fields,
              "channels", "groups", "thresholds" (29), "norm_mean"/"norm_std" (65),
              "feature_norm" (channel_norm.FEATURE_NORMS; "global" when absent),
              "closures" (optional: postprocess.ClosureSettings fields, the closure steps' gates
              tuned for this network's calibration, as the thresholds are; absent: the defaults),
              "training": {...data summary...}, "evaluation": {...}}
The loader checks the schema version, the checksum, the required fields, every array's name and
shape against the config (`expected_shapes`, the same layout as nets.VisemeNet's state_dict), that
weights, thresholds and normalisation are finite (norm_std > 0, thresholds in [0, 1]), and each npz
member's declared size before decompressing it (a small zip cannot expand to gigabytes). Every
failure is a ModelError naming the file and what to do.
"""
from __future__ import annotations

import hashlib
import json
import os
import zipfile
from dataclasses import dataclass, field
from typing import Callable, Dict, Optional, Tuple

import numpy as np

from . import safe_io
from .channel_norm import FEATURE_NORMS, RunningCMN
from .features import CONTEXT_AFTER, CONTEXT_BEFORE, N_FEAT
from .landmarks import N_COORDS
from .postprocess import DEFAULT_CLOSURES, ClosureSettings
from .schema import CHANNELS, N_GROUPS, N_RIG, PHONEME_GROUPS

_NPY_HEADER_MAX = 4096      # bytes an .npy member may hold beyond its data (its header)
_GATES = {"lstm": 4, "gru": 3}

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
    feature_norm: str = "global"        # channel_norm.FEATURE_NORMS: "running_cmn" first removes
                                        # the clip's channel/speaker mean (causal), then the z-score
    closures: ClosureSettings = DEFAULT_CLOSURES  # the closure steps' settings for this network
                                        # (file key "closures"; bench/tune_post.py --write)

    def normaliser(self) -> Callable[[np.ndarray], np.ndarray]:
        """A fresh normaliser for one clip or stream: call it on successive (n, 65) blocks of raw
        features in order; it returns the network's input (n, 65) float32. Blocks of any size give
        the same rows as one call on the whole clip."""
        cmn = RunningCMN(self.norm_mean) if self.feature_norm == "running_cmn" else None

        def normalise(feats: np.ndarray) -> np.ndarray:
            x = cmn(feats) if cmn is not None else feats
            return ((x - self.norm_mean) / self.norm_std).astype(np.float32)
        return normalise

    def normalise(self, feats: np.ndarray) -> np.ndarray:
        """(T, 65) raw features of one whole clip -> the network's input, float32."""
        return self.normaliser()(feats)


def default_path() -> str:
    return os.path.join(MODEL_DIR, DEFAULT_NAME + ".json")


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def expected_shapes(config: Dict) -> Dict[str, Tuple[int, ...]]:
    """Weight name -> shape for a NetConfig dict, without torch (nets.VisemeNet's state_dict
    layout; tests check the two agree). Raises ValueError on a config it cannot describe."""
    def intfield(name: str, default: int) -> int:
        v = config.get(name, default)
        if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= 1 << 14:
            raise ValueError(f"config {name} is {v!r}, expected a positive integer")
        return v

    hidden, layers = intfield("hidden", 256), intfield("layers", 3)
    vh, vl, fc = intfield("viseme_hidden", 256), intfield("viseme_layers", 3), intfield("fc", 256)
    before = config.get("context_before", CONTEXT_BEFORE)
    after = config.get("context_after", CONTEXT_AFTER)
    if (before, after) != (CONTEXT_BEFORE, CONTEXT_AFTER):
        raise ValueError(f"config context {before}/{after} frames, this version computes "
                         f"{CONTEXT_BEFORE}/{CONTEXT_AFTER}")
    cell = config.get("cell", "lstm")
    if cell not in ("lstm", "gru", "mlp"):
        raise ValueError(f"config cell is {cell!r}, expected lstm, gru or mlp")
    inputs = config.get("viseme_inputs", "zqx")
    if not isinstance(inputs, str) or not inputs or set(inputs) - set("zqx"):
        raise ValueError(f"config viseme_inputs is {inputs!r}, expected letters of 'zqx'")
    n_window = N_FEAT * (before + 1 + after)
    viseme_in = N_GROUPS * ("z" in inputs) + N_COORDS * ("q" in inputs) + N_FEAT * ("x" in inputs)
    shapes: Dict[str, Tuple[int, ...]] = {}

    def rnn(prefix: str, n_in: int, h: int, n_layers: int) -> None:
        for k in range(n_layers):
            k_in = n_in if k == 0 else h
            if cell == "mlp":
                shapes[f"{prefix}.net.{2 * k}.weight"] = (h, k_in)
                shapes[f"{prefix}.net.{2 * k}.bias"] = (h,)
            else:
                g = _GATES[cell] * h
                shapes.update({f"{prefix}.weight_ih_l{k}": (g, k_in), f"{prefix}.weight_hh_l{k}": (g, h),
                               f"{prefix}.bias_ih_l{k}": (g,), f"{prefix}.bias_hh_l{k}": (g,)})

    def decoder(prefix: str, n_in: int, n_out: int) -> None:
        shapes.update({f"{prefix}.0.weight": (fc, n_in), f"{prefix}.0.bias": (fc,),
                       f"{prefix}.2.weight": (n_out, fc), f"{prefix}.2.bias": (n_out,)})

    rnn("shared", n_window, hidden, layers)
    decoder("group_dec", hidden, N_GROUPS)
    decoder("lmk_dec", hidden, N_COORDS)
    for branch, n_out in (("act", N_RIG), ("val", N_RIG), ("jali", 2)):
        rnn(f"{branch}_rnn", viseme_in, vh, vl)
        decoder(f"{branch}_dec", vh, n_out)
    return shapes


def save(path_json: str, weights: Dict[str, np.ndarray], config: Dict, thresholds, norm_mean,
         norm_std, meta: Optional[Dict] = None, feature_norm: str = "global",
         closures: Optional[ClosureSettings] = None) -> None:
    """Write NAME.npz then NAME.json, each atomically (safe_io): a failed save leaves any earlier
    model as it was (the JSON, written last, names the checksum of the npz beside it). closures:
    every field is written (later defaults do not move a tuned model); None: no "closures" key."""
    npz = os.path.splitext(path_json)[0] + ".npz"
    with safe_io.atomic_write(npz, "wb") as f:
        np.savez(f, **{k: np.asarray(v, np.float16) for k, v in weights.items()})
    doc = {"schema": MODEL_SCHEMA, "sha256": _sha256(npz), "weights_file": os.path.basename(npz),
           "config": config, "channels": list(CHANNELS), "groups": list(PHONEME_GROUPS),
           "thresholds": [round(float(t), 4) for t in thresholds],
           "norm_mean": [float(x) for x in norm_mean], "norm_std": [float(x) for x in norm_std],
           "feature_norm": feature_norm}
    if closures is not None:
        doc["closures"] = closures._asdict()
    doc.update(meta or {})
    with safe_io.atomic_write(path_json) as f:
        json.dump(doc, f, indent=1, allow_nan=False)


# a model file's own fields, which a model made from others (visemenet average, widen) writes
# anew: save() writes the first five, and the evaluation scored other weights
_OWN_FIELDS = ("schema", "sha256", "weights_file", "channels", "groups", "evaluation")


def carried_meta(model: "Model") -> Dict:
    """The descriptive fields of `model` (name, training, tuning, ...) that a model made from it
    carries over: all but the file's own fields (_OWN_FIELDS)."""
    return {k: v for k, v in model.meta.items() if k not in _OWN_FIELDS}


def weights_path(path_json: str, model: "Model") -> str:
    """The .npz that the model file path_json (loaded as `model`) names, beside it."""
    return os.path.join(os.path.dirname(path_json), model.meta["weights_file"])


def check_derived_output(out_json: str, inputs) -> None:
    """Refuse, before anything is written, the output of a model made from the files `inputs`
    (the inputs' .json and .npz paths): out_json and the .npz beside it must be writable and
    neither may be an input. A missing folder is made (a new run folder)."""
    folder = os.path.dirname(os.path.abspath(out_json))
    if not os.path.exists(folder):
        safe_io.check_out_dir(folder)
    for out in (out_json, os.path.splitext(out_json)[0] + ".npz"):
        safe_io.check_output(out, inputs)


def save_copy(src_json: str, out_json: str, changes: Dict, tuning: Optional[Dict] = None) -> "Model":
    """A copy of the model file src_json at out_json with the top-level fields in `changes`
    replaced (e.g. {"thresholds": [...]}, {"closures": {...}}) and `tuning` {what: how} merged into
    its "tuning" record; the weights are untouched (their .npz is copied beside out_json when it
    is in another folder). Refuses to write onto src_json; returns the copy, loaded (so checked)."""
    if os.path.abspath(out_json) == os.path.abspath(src_json):
        raise ValueError(f"{out_json}: name a new file, not the model itself")
    with open(src_json) as f:
        doc = json.load(f)
    doc.update(changes)
    if tuning:
        doc.setdefault("tuning", {}).update(tuning)
    out_dir = os.path.dirname(os.path.abspath(out_json))
    npz = os.path.join(out_dir, doc["weights_file"])
    src_npz = os.path.join(os.path.dirname(os.path.abspath(src_json)), doc["weights_file"])
    if os.path.abspath(npz) != os.path.abspath(src_npz):
        with open(src_npz, "rb") as f, safe_io.atomic_write(npz, "wb") as g:
            g.write(f.read())
    safe_io.write_text(out_json, json.dumps(doc, indent=1, allow_nan=False) + "\n")
    return load(out_json)


def _vector(doc: Dict, name: str, n: int, path: str) -> np.ndarray:
    try:
        v = np.asarray(doc[name], np.float64)
    except (TypeError, ValueError):
        raise ModelError(f"{path}: {name} is not a list of numbers; the model file is corrupt, "
                         f"reinstall or retrain it") from None
    if v.shape != (n,):
        raise ModelError(f"{path}: expected {n} {name}, found shape {v.shape}; the model file "
                         f"does not match this version, reinstall or retrain it")
    if not np.isfinite(v).all():
        raise ModelError(f"{path}: {name} contains NaN or infinite values; the model file is "
                         f"corrupt, reinstall or retrain it")
    return v.astype(np.float32)


def _read_weights(npz: str, shapes: Dict[str, Tuple[int, ...]]) -> Dict[str, np.ndarray]:
    """The npz's arrays, checked before any data is decompressed: member names against the
    config, each member's declared size (from the zip's directory) and its .npy header's shape and
    dtype; then exactly that many bytes are read (zipfile never inflates past the declared size)."""
    def bad(msg: str) -> ModelError:
        return ModelError(f"{npz}: {msg}; reinstall the model or retrain it")

    fmt = np.lib.format
    weights = {}
    try:
        with zipfile.ZipFile(npz) as zf:
            infos = {(i.filename[:-4] if i.filename.endswith(".npy") else i.filename): i
                     for i in zf.infolist()}
            missing = sorted(set(shapes) - set(infos))
            extra = sorted(set(infos) - set(shapes))
            if missing or extra:
                parts = ([f"missing {', '.join(missing[:3])}"] if missing else []) + \
                        ([f"unexpected {', '.join(extra[:3])}"] if extra else [])
                raise bad(f"the weight names do not match the config ({'; '.join(parts)})")
            for name, shape in shapes.items():
                info = infos[name]
                limit = int(np.prod(shape)) * 8 + _NPY_HEADER_MAX      # float64 at most
                if info.file_size > limit:
                    raise bad(f"member {info.filename} declares {info.file_size} bytes, more "
                              f"than a {shape} array needs")
                with zf.open(info) as fh:
                    version = fmt.read_magic(fh)
                    if version == (1, 0):
                        got, fortran, dtype = fmt.read_array_header_1_0(fh)
                    elif version == (2, 0):
                        got, fortran, dtype = fmt.read_array_header_2_0(fh)
                    else:
                        raise bad(f"weight {name}: unsupported .npy version {version}")
                    if tuple(got) != shape:
                        raise bad(f"weight {name} has shape {tuple(got)}, the config needs {shape}")
                    if dtype.kind != "f":
                        raise bad(f"weight {name} is {dtype}, not floating point")
                    nbytes = int(np.prod(shape)) * dtype.itemsize
                    data = fh.read(nbytes)
                if len(data) != nbytes:
                    raise bad(f"weight {name} is truncated")
                a = np.frombuffer(data, dtype).reshape(shape, order="F" if fortran else "C")
                a = a.astype(np.float32)
                if not np.isfinite(a).all():
                    raise bad(f"weight {name} contains NaN or infinite values")
                weights[name] = a
    except ModelError:
        raise
    except (zipfile.BadZipFile, ValueError, OSError, EOFError) as ex:
        raise bad(f"cannot read the weights ({ex})") from None
    return weights


def load(path: Optional[str] = None) -> Model:
    """Read and check a model (module docstring); ModelError names the file and what to do."""
    path = path or default_path()
    if path.endswith(".npz"):
        path = os.path.splitext(path)[0] + ".json"
    if not os.path.exists(path):
        raise ModelError(f"{path}: no trained model file here; train one (`visemenet train`) or "
                         f"reinstall the package/add-on, which ships one")
    if not os.path.isfile(path):
        raise ModelError(f"{path}: not a regular file; give the model's .json file")
    try:
        with open(path) as f:
            doc = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as ex:
        raise ModelError(f"{path}: model metadata is corrupt (not JSON: {ex}); reinstall the model") from None
    if not isinstance(doc, dict):
        raise ModelError(f"{path}: model metadata is not a JSON object; reinstall the model")
    if doc.get("schema") != MODEL_SCHEMA:
        raise ModelError(f"{path}: model schema is {doc.get('schema')!r}, this version reads "
                         f"{MODEL_SCHEMA!r}; use a matching model file")
    for k in ("sha256", "weights_file", "config", "channels", "thresholds", "norm_mean", "norm_std"):
        if k not in doc:
            raise ModelError(f"{path}: model metadata lacks {k!r}; the file is incomplete, "
                             f"reinstall or retrain the model")
    if not isinstance(doc["channels"], list) or list(doc["channels"]) != list(CHANNELS):
        raise ModelError(f"{path}: the model's channel list differs from this version's schema")
    wf = doc["weights_file"]
    if not isinstance(wf, str) or os.path.basename(wf) != wf or not wf.endswith(".npz"):
        # only a file beside the JSON: a model file must not point anywhere else on the disk
        raise ModelError(f"{path}: weights_file {wf!r} must be the name of an .npz beside it; "
                         f"reinstall the model")
    if not isinstance(doc["config"], dict):
        raise ModelError(f"{path}: config is not an object; reinstall or retrain the model")
    try:
        shapes = expected_shapes(doc["config"])
    except ValueError as ex:
        raise ModelError(f"{path}: {ex}; this version cannot run the model, retrain it") from None
    thr = _vector(doc, "thresholds", N_RIG, path)
    if thr.min() < 0 or thr.max() > 1:
        raise ModelError(f"{path}: thresholds must be in [0, 1]; the model file is corrupt, "
                         f"reinstall or retrain it")
    mean = _vector(doc, "norm_mean", N_FEAT, path)
    std = _vector(doc, "norm_std", N_FEAT, path)
    if std.min() <= 0:
        raise ModelError(f"{path}: norm_std has values <= 0 (a division by zero); the model file "
                         f"is corrupt, reinstall or retrain it")
    npz = os.path.join(os.path.dirname(path), wf)
    if not os.path.isfile(npz):
        raise ModelError(f"{npz}: weights file missing; reinstall the model")
    if _sha256(npz) != doc["sha256"]:
        raise ModelError(f"{npz}: checksum mismatch, the weights file is corrupt or was changed; "
                         f"reinstall the model")
    feature_norm = doc.get("feature_norm", "global")    # absent in models before issue 13
    if not isinstance(feature_norm, str) or feature_norm not in FEATURE_NORMS:
        raise ModelError(f"{path}: feature_norm {feature_norm!r} is not one this version computes "
                         f"({', '.join(FEATURE_NORMS)}); use a matching version or retrain")
    closures = _closures(doc.get("closures"), path)
    weights = _read_weights(npz, shapes)
    meta = {k: v for k, v in doc.items()
            if k not in ("thresholds", "norm_mean", "norm_std", "config", "feature_norm", "closures")}
    return Model(weights, doc["config"], thr, mean, std, meta, path, feature_norm, closures)


def _closures(doc: Optional[Dict], path: str) -> ClosureSettings:
    """The file's "closures" object -> ClosureSettings (fields it leaves out: the defaults, except
    that a record without "dip_db" or "lead_frames" gets 0: it was tuned before round 30's dip
    events or round 33's lead events existed, and later defaults must not move a tuned model);
    each value a number >= 0 of its default's type (a whole number for the frame counts). No
    record at all: the defaults, as a freshly trained model has."""
    if doc is None:
        return DEFAULT_CLOSURES
    if not isinstance(doc, dict):
        raise ModelError(f"{path}: closures is not an object; the model file is corrupt, reinstall it")
    unknown = sorted(set(doc) - set(ClosureSettings._fields))
    if unknown:
        raise ModelError(f"{path}: closures has unknown settings {', '.join(unknown)} (this version "
                         f"knows {', '.join(ClosureSettings._fields)}); use a matching version")
    out = {}
    for k, v in doc.items():
        kind = type(getattr(DEFAULT_CLOSURES, k))
        ok = (isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v) and v >= 0
              and (kind is float or float(v).is_integer()))
        if not ok:
            raise ModelError(f"{path}: closures {k} = {v!r} must be a "
                             f"{'whole ' if kind is int else ''}number >= 0; the model file is "
                             f"corrupt, reinstall or retune it")
        out[k] = kind(v)
    out.setdefault("dip_db", 0.0)
    out.setdefault("lead_frames", 0)        # tuned before round 33's lead events
    return DEFAULT_CLOSURES._replace(**out)


def available(path: Optional[str] = None) -> bool:
    return os.path.exists(path or default_path())
