"""Weight averaging: one model file whose weights are the weighted mean of several models'.

    visemenet average OUT.json MODEL.json[:W] MODEL.json[:W] ...

docs/model.md's rounds 11-13 average a continued run with the model it started from
(r2s01 + b1 ...): the continuation moves a few real voices, the mean keeps most of the start's
TTS numbers. Averaging is only meaningful between runs of one lineage (a warm start, so the
hidden units correspond), and only between models that read their inputs alike: the inputs'
configuration, feature normalisation and statistics must be equal, or this refuses.

The mean is taken in float64 over the float32 weights (the fp16 files' values) and saved as
fp16 like every model file (model_io.save). Thresholds, the closure gates and the descriptive
fields (name, training, tuning) come from the first model; its `evaluation` is dropped (it scored
other weights). Refit the thresholds of the result afterwards (bench/tune_thresholds.py), as the
weights moved. `averaged_from` records the inputs: their paths as given, sha256 and shares.
"""
from __future__ import annotations

import math
from typing import List, NamedTuple, Sequence

import numpy as np

from .. import model_io


class Part(NamedTuple):
    """One input of an average."""
    path: str          # a model .json file
    weight: float      # its share before normalising (> 0)


def parse_part(text: str) -> Part:
    """'MODEL.json' (weight 1) or 'MODEL.json:W'."""
    path, sep, w = text.rpartition(":")
    if not sep or not path.endswith(".json"):
        return Part(text, 1.0)
    try:
        weight = float(w)
    except ValueError:
        raise ValueError(f"{text}: the weight after ':' must be a number, e.g. MODEL.json:0.5") from None
    if not (weight > 0 and math.isfinite(weight)):
        raise ValueError(f"{text}: the weight must be a finite number above 0")
    return Part(path, weight)


def average(out_json: str, parts: Sequence[Part]) -> model_io.Model:
    """Write the weighted mean of the parts' weights to out_json (+ its .npz); returns it loaded."""
    if len(parts) < 2:
        raise ValueError("average needs at least two models")
    if not out_json.endswith(".json"):
        raise ValueError(f"{out_json}: the output must be a model .json file (its .npz is written "
                         "beside it)")
    total = sum(p.weight for p in parts)
    if not math.isfinite(total):
        raise ValueError(f"the weights add up to {total}; give smaller shares, e.g. 1 and 3")
    models = [model_io.load(p.path) for p in parts]
    first = models[0]
    for p, m in zip(parts[1:], models[1:]):
        if m.config != first.config:
            raise ValueError(f"{p.path}: its network configuration differs from {parts[0].path}'s; "
                             "only runs of one architecture (a warm start) can be averaged")
        if (m.feature_norm != first.feature_norm or not np.array_equal(m.norm_mean, first.norm_mean)
                or not np.array_equal(m.norm_std, first.norm_std)):
            raise ValueError(f"{p.path}: its input normalisation differs from {parts[0].path}'s; "
                             "average only runs that continue one model")
    # neither the output nor the .npz beside it may be an input's file (a copy written by
    # tune_thresholds --write names its original's .npz)
    model_io.check_derived_output(out_json, [f for p, m in zip(parts, models)
                                             for f in (p.path, model_io.weights_path(p.path, m))])
    shares = [p.weight / total for p in parts]
    weights = {k: sum(w * m.weights[k].astype(np.float64) for w, m in zip(shares, models))
               for k in first.weights}
    meta = model_io.carried_meta(first)
    meta["averaged_from"] = [{"path": p.path, "sha256": m.meta.get("sha256"), "weight": round(w, 6)}
                             for p, m, w in zip(parts, models, shares)]
    model_io.save(out_json, weights, first.config, first.thresholds, first.norm_mean,
                  first.norm_std, meta=meta, feature_norm=first.feature_norm,
                  closures=first.closures)      # the first part's, as its thresholds
    return model_io.load(out_json)


def add_parser(sub) -> None:
    p = sub.add_parser("average", help="weighted mean of the weights of models of one lineage "
                                       "(then refit its thresholds)")
    p.add_argument("out", metavar="OUT.json", help="the new model file (its .npz is written beside it)")
    p.add_argument("parts", nargs="+", metavar="MODEL.json[:W]",
                   help="the models to average, each with an optional weight (default 1)")
    p.set_defaults(func=_run)


def _run(args) -> int:
    parts: List[Part] = [parse_part(t) for t in args.parts]
    m = average(args.out, parts)
    shares = ", ".join(f"{p.path} {w['weight']:.3f}" for p, w in zip(parts, m.meta["averaged_from"]))
    print(f"wrote {args.out} (sha256 {m.meta['sha256'][:12]}): {shares}")
    return 0
