"""numpy inference engine (no torch): what runs inside Blender.

Offline: the clip is cut into chunks of CHUNK frames, each preceded by WARMUP frames of context
that only warm up the LSTM state; up to BATCH chunks run together, so the recurrent products are
matrix-matrix. Memory is bounded by one batch of chunks, whatever the clip length.
Streaming: `Streamer` takes audio in any block size and returns outputs for frame t once the
features of frame t+11 exist (the paper's 120 ms lag), carrying the LSTM state frame to frame.

LSTM weights follow torch's layout (gates i, f, g, o); they are reordered once to (i, f, o, g) so
one sigmoid covers three gates.
"""
from __future__ import annotations

from typing import Callable, Dict, List, Optional

import numpy as np

from . import features as F
from .model_io import Model

CHUNK = 400
WARMUP = 100
BATCH = 16


def _sigmoid(x):
    return 0.5 * (1.0 + np.tanh(0.5 * x))


class _LSTM:
    """A stack of LSTM layers from torch-named weights: prefix.weight_ih_l{k} ..."""

    def __init__(self, w: Dict[str, np.ndarray], prefix: str):
        self.layers = []
        k = 0
        while f"{prefix}.weight_ih_l{k}" in w:
            wih, whh = w[f"{prefix}.weight_ih_l{k}"], w[f"{prefix}.weight_hh_l{k}"]
            b = w[f"{prefix}.bias_ih_l{k}"] + w[f"{prefix}.bias_hh_l{k}"]
            H = whh.shape[1]
            order = np.r_[0:2 * H, 3 * H:4 * H, 2 * H:3 * H]     # i f g o -> i f o g
            self.layers.append((np.ascontiguousarray(wih[order].T), np.ascontiguousarray(whh[order].T),
                                b[order].astype(np.float32), H))
            k += 1
        if not self.layers:
            raise KeyError(f"no LSTM weights under {prefix!r}")

    def state(self, batch: int):
        return [(np.zeros((batch, H), np.float32), np.zeros((batch, H), np.float32))
                for (_, _, _, H) in self.layers]

    def run(self, x: np.ndarray) -> np.ndarray:
        """x (B, T, D) -> top layer h (B, T, H), from zero state."""
        B, T, _ = x.shape
        h_seq = x
        for wih, whh, b, H in self.layers:
            xp = (h_seq.reshape(B * T, -1) @ wih + b).reshape(B, T, 4 * H)
            h = np.zeros((B, H), np.float32)
            c = np.zeros((B, H), np.float32)
            out = np.empty((B, T, H), np.float32)
            for t in range(T):
                g = xp[:, t] + h @ whh
                s = _sigmoid(g[:, :3 * H])
                c = s[:, H:2 * H] * c + s[:, :H] * np.tanh(g[:, 3 * H:])
                h = s[:, 2 * H:] * np.tanh(c)
                out[:, t] = h
            h_seq = out
        return h_seq

    def step(self, x: np.ndarray, state) -> np.ndarray:
        """One frame for (B, D) input; updates `state` in place; returns top h (B, H)."""
        h_in = x
        for li, (wih, whh, b, H) in enumerate(self.layers):
            h, c = state[li]
            g = h_in @ wih + b + h @ whh
            s = _sigmoid(g[:, :3 * H])
            c = s[:, H:2 * H] * c + s[:, :H] * np.tanh(g[:, 3 * H:])
            h = s[:, 2 * H:] * np.tanh(c)
            state[li] = (h, c)
            h_in = h
        return h_in


class _MLP:
    def __init__(self, w, prefix):
        self.w1, self.b1 = w[f"{prefix}.0.weight"].T.copy(), w[f"{prefix}.0.bias"]
        self.w2, self.b2 = w[f"{prefix}.2.weight"].T.copy(), w[f"{prefix}.2.bias"]

    def __call__(self, h):
        return np.maximum(h @ self.w1 + self.b1, 0.0) @ self.w2 + self.b2


class Engine:
    """The trained network in numpy. Inputs are raw features; normalisation is applied here."""

    def __init__(self, model: Model):
        cfg = model.config
        if cfg.get("cell", "lstm") != "lstm":
            raise ValueError("the numpy engine runs LSTM models only")
        w = model.weights
        self.model = model
        self.before, self.after = cfg["context_before"], cfg["context_after"]
        self.inputs = cfg.get("viseme_inputs", "zqx")
        self.mean, self.std = model.norm_mean, model.norm_std
        self.shared = _LSTM(w, "shared")
        self.group_dec, self.lmk_dec = _MLP(w, "group_dec"), _MLP(w, "lmk_dec")
        self.act_rnn, self.val_rnn, self.jali_rnn = (_LSTM(w, n) for n in ("act_rnn", "val_rnn", "jali_rnn"))
        self.act_dec, self.val_dec, self.jali_dec = (_MLP(w, n) for n in ("act_dec", "val_dec", "jali_dec"))

    def normalise(self, feats: np.ndarray) -> np.ndarray:
        return ((feats - self.mean) / self.std).astype(np.float32)

    def _viseme_in(self, z, q, x):
        return np.concatenate([t for k, t in (("z", z), ("q", q), ("x", x)) if k in self.inputs], -1)

    def _forward(self, xw: np.ndarray, x: np.ndarray) -> Dict[str, np.ndarray]:
        """(B, T, 1560), (B, T, 65) normalised -> outputs, each (B, T, n)."""
        h = self.shared.run(xw)
        z, q = self.group_dec(h), self.lmk_dec(h)
        vin = self._viseme_in(z, q, x)
        return {"z": z, "q": q, "a": _sigmoid(self.act_dec(self.act_rnn.run(vin))),
                "v": self.val_dec(self.val_rnn.run(vin)), "j": self.jali_dec(self.jali_rnn.run(vin))}

    def run_sequence(self, feats: np.ndarray) -> Dict[str, np.ndarray]:
        """One long sequence, no chunking (the reference for the chunked mode)."""
        x = self.normalise(feats)
        xw = F.context_window(x, self.before, self.after)
        return {k: v[0] for k, v in self._forward(xw[None], x[None]).items()}

    def run(self, feats: np.ndarray, chunk: int = CHUNK, warmup: int = WARMUP, batch: int = BATCH,
            progress: Optional[Callable[[float], None]] = None,
            cancel: Optional[Callable[[], bool]] = None) -> Dict[str, np.ndarray]:
        """Offline, chunked: (T, 65) raw features -> dict of (T, n) outputs
        (z logits, q landmarks, a activation probabilities, v rig values, j JA/LI)."""
        x = self.normalise(feats)
        T = len(x)
        starts = list(range(0, T, chunk))
        outs: Dict[str, np.ndarray] = {}
        L = chunk + warmup
        for bi in range(0, len(starts), batch):
            if cancel is not None and cancel():
                raise InterruptedError("cancelled")
            group = starts[bi:bi + batch]
            xb = np.zeros((len(group), L, x.shape[1]), np.float32)
            xwb = np.zeros((len(group), L, x.shape[1] * (self.before + 1 + self.after)), np.float32)
            keep = []
            for r, s in enumerate(group):
                a, b = max(0, s - warmup), min(T, s + chunk)
                win = self._edge_window(x, a, b)    # global indices: edges only at clip ends
                xb[r, :b - a] = x[a:b]
                xwb[r, :b - a] = win
                keep.append((r, s - a, min(chunk, T - s), s))
            out = self._forward(xwb, xb)
            for k, v in out.items():
                if k not in outs:
                    outs[k] = np.empty((T, v.shape[-1]), np.float32)
                for r, off, n, s in keep:
                    outs[k][s:s + n] = v[r, off:off + n]
            if progress is not None:
                progress(min(1.0, (bi + len(group)) / len(starts)))
        return outs

    def _edge_window(self, x: np.ndarray, a: int, b: int) -> np.ndarray:
        idx = np.clip(np.arange(a - self.before, b + self.after), 0, len(x) - 1)
        return F.context_window(x[idx], self.before, self.after)[self.before:self.before + b - a]

    def streamer(self) -> "Streamer":
        return Streamer(self)


class Streamer:
    """Push audio (16 kHz mono float32, any block size); get output rows with 12-frame lag.

    Output rows equal the offline single-sequence outputs (and the chunked ones after warm-up):
    frame t is emitted once the features of frame t+11 exist; `flush()` ends the clip.
    """

    def __init__(self, engine: Engine):
        self.e = engine
        self.prev_sample = None          # last raw sample, for pre-emphasis continuity
        self.buf = np.zeros(0, np.float32)   # pre-emphasised samples not yet fully consumed
        self.n_samples = 0
        self.feats: List[np.ndarray] = []    # normalised features, kept as needed for the window
        self.first = None
        self.n_out = 0
        self.n_feat = 0
        self.states = {n: getattr(engine, n).state(1) for n in ("shared", "act_rnn", "val_rnn", "jali_rnn")}

    def _emit(self, t: int) -> Dict[str, np.ndarray]:
        e = self.e
        # window of frames t-12..t+11 with the start edge replicated
        base = self.n_feat - len(self.feats)
        rows = [self.feats[min(max(i, 0), self.n_feat - 1) - base] if i >= 0 else self.first
                for i in range(t - e.before, t + e.after + 1)]
        xw = np.concatenate(rows)[None]
        x = self.feats[t - base][None]
        h = e.shared.step(xw, self.states["shared"])
        z, q = e.group_dec(h), e.lmk_dec(h)
        vin = e._viseme_in(z, q, x)
        out = {"z": z[0], "q": q[0],
               "a": _sigmoid(e.act_dec(e.act_rnn.step(vin, self.states["act_rnn"])))[0],
               "v": e.val_dec(e.val_rnn.step(vin, self.states["val_rnn"]))[0],
               "j": e.jali_dec(e.jali_rnn.step(vin, self.states["jali_rnn"]))[0]}
        # keep only what future windows need
        need = self.n_out + 1 - e.before
        while len(self.feats) > 1 and self.n_feat - len(self.feats) < need:
            self.feats.pop(0)
        return out

    def _add_features(self, frames: np.ndarray) -> List[Dict[str, np.ndarray]]:
        out = []
        for f in self.e.normalise(F.compute_frames(frames)):
            if self.first is None:
                self.first = f
            self.feats.append(f)
            self.n_feat += 1
            while self.n_out + self.e.after < self.n_feat:
                out.append(self._emit(self.n_out))
                self.n_out += 1
        return out

    def push(self, samples: np.ndarray) -> List[Dict[str, np.ndarray]]:
        x = np.asarray(samples, np.float32)
        if len(x) == 0:
            return []
        pe = np.empty_like(x)
        pe[0] = x[0] - F.PREEMPH * self.prev_sample if self.prev_sample is not None else x[0]
        pe[1:] = x[1:] - F.PREEMPH * x[:-1]
        self.prev_sample = x[-1]
        self.n_samples += len(x)
        self.buf = np.concatenate([self.buf, pe])
        n = 0 if len(self.buf) < F.WIN else 1 + (len(self.buf) - F.WIN) // F.HOP
        if n == 0:
            return []
        frames = np.lib.stride_tricks.sliding_window_view(self.buf, F.WIN)[::F.HOP][:n]
        out = self._add_features(frames)
        self.buf = self.buf[n * F.HOP:]
        return out

    def flush(self) -> List[Dict[str, np.ndarray]]:
        """End of clip: zero-pad as the offline features do, then replicate the last frame."""
        total = F.n_frames(self.n_samples)
        out = []
        missing = total - self.n_feat
        if missing > 0:
            pad = np.zeros((missing - 1) * F.HOP + F.WIN - len(self.buf) + 0, np.float32)
            buf = np.concatenate([self.buf, pad])
            frames = np.lib.stride_tricks.sliding_window_view(buf, F.WIN)[::F.HOP][:missing]
            out += self._add_features(frames)
        while self.n_out < self.n_feat:
            out.append(self._emit(self.n_out))
            self.n_out += 1
        return out
