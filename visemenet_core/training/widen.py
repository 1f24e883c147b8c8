"""Function-preserving widening: a trained model -> the same network with more LSTM units and
decoder units, computing the same outputs.

    visemenet widen OUT.json MODEL.json --hidden 256 [--viseme-hidden H] [--fc F] [--units fresh|copy]

Why: a wider network trained from scratch on two CPU cores never catches up with the packaged
model's many hours of training (docs/model.md). A widened copy starts from the packaged model's
outputs, so a continuation (`visemenet train --init OUT.json`) can spend the extra units on what
the narrow network trades away, and can then be distilled back into the packaged width
(`--teacher`).

Two ways to add the units (per LSTM layer of old width H, new width H2 >= H; the decoders'
hidden layer `fc` likewise, ReLU units instead of LSTM cells):
- `fresh` (default): the new units' incoming weights and biases are drawn as torch initialises
  an LSTM (uniform within 1/sqrt(H2)), and every weight that reads a new unit (the next layer's
  input weights, the recurrent weights, the decoders' first layer) is 0. The old units never see
  the new ones, so the outputs are the original's exactly; the new units compute new features of
  the input from the first step, and their outgoing weights get gradients at once.
- `copy` (Net2WiderNet, Chen et al. 2016): new unit j copies old unit m[j]'s incoming weights
  (m repeats 0..H-1), so its state equals the old unit's; the old unit's outgoing weights are split
  among its copies in random shares that add up to 1, plus `noise` on the copies' incoming
  weights (relative to each matrix's spread) to break the symmetry. Measured (round 26): under Adam
  at lr 5e-5 the copies stay together (after 500 steps their incoming weights differed by 0.0007
  on average, no more than the initial 1% noise): Adam's per-weight step size undoes the shares'
  different gradient scales, so the extra units add little.

The widened weights are saved as fp16 like every model file, so outputs match the original to
fp16 rounding (plus the noise's effect in `copy` mode). Thresholds, closure gates, feature
normalisation and the descriptive fields are the original's; `widened_from` records its path,
sha256, the new widths and how the units were added.
"""
from __future__ import annotations

from typing import Dict, NamedTuple, Tuple

import numpy as np

from .. import model_io

# (LSTM module, the decoder it feeds) for each stack; the shared stage feeds two decoders
_STACKS = (("shared", ("group_dec", "lmk_dec"), "hidden", "layers"),
           ("act_rnn", ("act_dec",), "viseme_hidden", "viseme_layers"),
           ("val_rnn", ("val_dec",), "viseme_hidden", "viseme_layers"),
           ("jali_rnn", ("jali_dec",), "viseme_hidden", "viseme_layers"))


class Widths(NamedTuple):
    """The widths of a widened network (each at least the original's)."""
    hidden: int           # LSTM units per layer, shared stage
    viseme_hidden: int    # LSTM units per layer, each viseme-stage stack
    fc: int               # hidden units of every decoder


UNITS = ("fresh", "copy")      # how new units are made (see the module docstring)


class _Split(NamedTuple):
    """How one widened layer's units map onto the original's."""
    source: np.ndarray    # (H2,) int: the original unit each new unit copies (fresh: any)
    share: np.ndarray     # (H2,) float: its share of the original unit's outgoing weights
                          # (fresh: 1 for the old units, 0 for the new ones)
    fresh: bool           # the new units' incoming weights are drawn anew


def _split(h_old: int, h_new: int, rng: np.random.Generator, units: str) -> _Split:
    if h_new < h_old:
        raise ValueError(f"a widened layer cannot have fewer units ({h_new}) than the "
                         f"model's ({h_old}); give a width of at least {h_old}")
    source = np.arange(h_new) % h_old
    share = np.ones(h_new)
    if units == "fresh":
        share[h_old:] = 0.0
        return _Split(source, share, True)
    copies = np.bincount(source, minlength=h_old)
    for u in np.flatnonzero(copies > 1):
        idx = np.flatnonzero(source == u)
        raw = rng.uniform(0.5, 1.5, len(idx))          # shares within a factor 3 of each other
        share[idx] = raw / raw.sum()
    return _Split(source, share, False)


def _rows(w: np.ndarray, sp: _Split, gates: int) -> np.ndarray:
    """Copy the rows of (gates*H, ...) per unit: -> (gates*H2, ...)."""
    h = w.shape[0] // gates
    return w.reshape(gates, h, *w.shape[1:])[:, sp.source].reshape(gates * len(sp.source), *w.shape[1:])


def _cols(w: np.ndarray, sp: _Split) -> np.ndarray:
    """Split the columns of (..., H) among the copies: -> (..., H2)."""
    return w[:, sp.source] * sp.share[None, :]


def _new_rows(w: np.ndarray, h_old: int, sp: _Split, gates: int, noise: float,
              rng: np.random.Generator, fan: int) -> np.ndarray:
    """The new units' rows (units >= h_old) of (gates*H2, ...) weights or biases: fresh, drawn
    as torch draws them (uniform within 1/sqrt(fan): an LSTM's hidden size, a Linear's inputs);
    copies, noise scaled by the matrix's spread."""
    h2 = len(sp.source)
    if h2 == h_old or (not sp.fresh and noise <= 0):
        return w
    v = w.copy().reshape(gates, h2, -1)
    if sp.fresh:
        bound = 1.0 / np.sqrt(fan)
        v[:, h_old:] = rng.uniform(-bound, bound, v[:, h_old:].shape)
    else:
        v[:, h_old:] += rng.normal(0.0, noise * float(np.std(w)), v[:, h_old:].shape)
    return v.reshape(w.shape)


def widen_weights(weights: Dict[str, np.ndarray], config: Dict, widths: Widths,
                  seed: int = 0, noise: float = 0.0, units: str = "fresh") -> Dict[str, np.ndarray]:
    """The original's weights (torch names, as in a model file) -> the widened network's.
    config: the model's NetConfig dict (cell must be "lstm"). units: UNITS. noise (copy only):
    std of the noise on the copies' incoming rows, relative to each matrix's std (0: exactly the
    same function)."""
    if units not in UNITS:
        raise ValueError(f"units {units!r}: give one of {', '.join(UNITS)}")
    if not 0 <= noise < np.inf:
        raise ValueError(f"noise {noise}: give a finite number of 0 or more (e.g. 0.01)")
    if noise and units != "copy":
        raise ValueError("noise applies to copied units only: give --units copy, or drop --noise")
    if config.get("cell", "lstm") != "lstm":
        raise ValueError(f"widening handles LSTM models; this one has cell {config.get('cell')!r}")
    rng = np.random.default_rng(seed)
    w = {k: np.asarray(v, np.float64) for k, v in weights.items()}
    out: Dict[str, np.ndarray] = {}
    new_width = {"hidden": widths.hidden, "viseme_hidden": widths.viseme_hidden}
    fc_split = _split(int(config["fc"]), widths.fc, rng, units)
    for rnn, decoders, width_key, layers_key in _STACKS:
        h_old, h_new = int(config[width_key]), new_width[width_key]
        prev = None                                     # the split of the layer below
        for k in range(int(config[layers_key])):
            sp = _split(h_old, h_new, rng, units)
            w_ih = _rows(w[f"{rnn}.weight_ih_l{k}"], sp, 4)
            if prev is not None:
                w_ih = _cols(w_ih, prev)
            w_hh = _cols(_rows(w[f"{rnn}.weight_hh_l{k}"], sp, 4), sp)
            out[f"{rnn}.weight_ih_l{k}"] = _new_rows(w_ih, h_old, sp, 4, noise, rng, h_new)
            out[f"{rnn}.weight_hh_l{k}"] = _new_rows(w_hh, h_old, sp, 4, noise, rng, h_new)
            for b in ("bias_ih", "bias_hh"):
                out[f"{rnn}.{b}_l{k}"] = _new_rows(_rows(w[f"{rnn}.{b}_l{k}"], sp, 4), h_old, sp, 4,
                                                   0.0, rng, h_new)
            prev = sp
        for dec in decoders:
            first = _cols(w[f"{dec}.0.weight"], prev)                     # (fc, H) -> (fc, H2)
            n_fc, n_in = int(config["fc"]), first.shape[1]
            out[f"{dec}.0.weight"] = _new_rows(_rows(first, fc_split, 1), n_fc, fc_split, 1, noise,
                                               rng, n_in)
            out[f"{dec}.0.bias"] = _new_rows(_rows(w[f"{dec}.0.bias"], fc_split, 1), n_fc, fc_split,
                                             1, 0.0, rng, n_in)
            out[f"{dec}.2.weight"] = _cols(w[f"{dec}.2.weight"], fc_split)
            out[f"{dec}.2.bias"] = w[f"{dec}.2.bias"]
    missing = set(w) - set(out)
    if missing:
        raise ValueError(f"widening does not know the weights {sorted(missing)}; this model's "
                         "architecture is not the one this version builds")
    return out


def widen(out_json: str, src_json: str, widths: Widths, seed: int = 0,
          noise: float = 0.0, units: str = "fresh") -> model_io.Model:
    """Write the widened copy of the model file src_json to out_json (+ its .npz); returns it
    loaded."""
    if not out_json.endswith(".json"):
        raise ValueError(f"{out_json}: the output must be a model .json file (its .npz is written "
                         "beside it)")
    m = model_io.load(src_json)
    config = dict(m.config)
    weights = widen_weights(m.weights, config, widths, seed=seed, noise=noise, units=units)
    model_io.check_derived_output(out_json, [src_json, model_io.weights_path(src_json, m)])
    config.update(widths._asdict())
    meta = model_io.carried_meta(m)
    meta["widened_from"] = {"path": src_json, "sha256": m.meta.get("sha256"),
                            "widths": widths._asdict(),
                            "widths_before": {k: int(m.config[k]) for k in Widths._fields},
                            "units": units, "seed": seed,
                            "noise": noise if units == "copy" else None}
    model_io.save(out_json, weights, config, m.thresholds, m.norm_mean, m.norm_std, meta=meta,
                  feature_norm=m.feature_norm, closures=m.closures)
    return model_io.load(out_json)


def add_parser(sub) -> None:
    p = sub.add_parser("widen", help="a wider copy of a model computing the same outputs "
                                     "(to continue training with more units)")
    p.add_argument("out", metavar="OUT.json", help="the new model file (its .npz is written beside it)")
    p.add_argument("model", metavar="MODEL.json", help="the model to widen")
    p.add_argument("--hidden", type=int, default=None,
                   help="LSTM units per layer, shared stage (default: the model's)")
    p.add_argument("--viseme-hidden", type=int, default=None,
                   help="LSTM units per layer, each viseme stack (default: the model's)")
    p.add_argument("--fc", type=int, default=None, help="decoder hidden units (default: the model's)")
    p.add_argument("--units", choices=UNITS, default="fresh",
                   help="fresh (default): new units with their own weights, unseen by the old ones; "
                        "copy: copies of the old units (Net2WiderNet)")
    p.add_argument("--noise", type=float, default=None,
                   help="--units copy: noise on the copies' incoming weights, relative to each "
                        "matrix's std (default 0.01: breaks the copies' symmetry; 0: exactly the "
                        "same function)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_run)


def _run(args) -> int:
    m = model_io.load(args.model)
    keep = lambda v, key: int(m.config[key]) if v is None else v
    widths = Widths(hidden=keep(args.hidden, "hidden"),
                    viseme_hidden=keep(args.viseme_hidden, "viseme_hidden"), fc=keep(args.fc, "fc"))
    noise = (0.01 if args.units == "copy" else 0.0) if args.noise is None else args.noise
    out = widen(args.out, args.model, widths, seed=args.seed, noise=noise, units=args.units)
    n = sum(int(np.prod(v.shape)) for v in out.weights.values())
    print(f"wrote {args.out} (sha256 {out.meta['sha256'][:12]}): hidden {widths.hidden}, "
          f"viseme_hidden {widths.viseme_hidden}, fc {widths.fc}, {args.units} units; "
          f"{n / 1e6:.2f} M parameters")
    return 0


def new_unit_masks(shapes: Dict[str, Tuple[int, ...]], config: Dict,
                   widened_from: Dict) -> Dict[str, np.ndarray]:
    """Which weights of a widened model belong to its new units. shapes: {weight name: shape} of
    the widened network; config: its NetConfig dict; widened_from: its model file's record ->
    {weight name: bool array of that shape}, True at a new unit's incoming weights and bias and at
    every weight that reads a new unit. `visemenet train --new-unit-lr K` steps these K times as
    far as the others: the old weights keep the model's function at a continuation's low rate
    while the new ones learn at a fresh network's."""
    old = widened_from["widths_before"]
    masks = {name: np.zeros(shape, bool) for name, shape in shapes.items()}
    fc_old = int(old["fc"])
    for rnn, decoders, width_key, layers_key in _STACKS:
        h_old, h = int(old[width_key]), int(config[width_key])
        for k in range(int(config[layers_key])):
            for name in (f"{rnn}.weight_ih_l{k}", f"{rnn}.weight_hh_l{k}",
                         f"{rnn}.bias_ih_l{k}", f"{rnn}.bias_hh_l{k}"):
                m = masks[name].reshape(4, h, -1)            # a view: rows per gate and unit
                m[:, h_old:] = True                          # the new units' own rows
                if name.startswith(f"{rnn}.weight_hh") or (k > 0 and "weight_ih" in name):
                    m[:, :, h_old:] = True                   # the columns that read new units
        for dec in decoders:
            masks[f"{dec}.0.weight"][fc_old:] = True
            masks[f"{dec}.0.weight"][:, h_old:] = True
            masks[f"{dec}.0.bias"][fc_old:] = True
            masks[f"{dec}.2.weight"][:, fc_old:] = True
    return masks
