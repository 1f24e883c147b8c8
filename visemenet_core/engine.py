"""numpy inference engine (no torch): what runs inside Blender.

Offline: the clip is cut into chunks of CHUNK frames, each preceded by WARMUP frames of context
that only warm up the LSTM state; chunks run together in batches, so the recurrent products are
matrix-matrix, and WORKERS batches run side by side in threads. Memory is bounded by BATCH chunks
in flight, whatever the clip length.
The shared stage's layer-0 projections of the 24-frame windows are a correlation along time and
are computed as one, in DFT blocks (_WindowProjection), at a fifth of the direct product's cost.
Streaming: `Streamer` takes audio in any block size and returns outputs for frame t once the
features of frame t+11 exist (the paper's 120 ms lag), carrying the LSTM state frame to frame.

LSTM weights follow torch's layout (gates i, f, g, o); they are reordered once to (i, f, o, g) and
pre-scaled so that one exp per step gives all four gates (see _LSTM). exp, not tanh: numpy's float32
exp is vectorised on every x86 CPU, its tanh only where Intel's SVML is (AVX-512). On an AVX2-only
EPYC one tanh of a step's gates took 391 us against exp's 79 us, and the cell was 40% of a clip's
network time.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass
from typing import Callable, Dict, Iterable, List, Optional

import numpy as np

from . import blas_threads, features as F
from .inference import OUTPUTS, EngineOutputs, check_cancel, output_names, outputs_of
from .model_io import Model

CHUNK = 400
WARMUP = 100
BATCH = 80          # chunks in flight (all workers): a recurrent GEMM costs about the same for 16
                    # or 64 rows; 80 runs a 5-minute clip (75 chunks) as one batch per worker
PROJ_BLOCK = 100    # time steps whose input projections are computed together
WINDOW_BLOCK = 4096  # frames whose window projections are computed together (_WindowProjection)
DFT_BLOCK = 128     # frames per DFT block of _WindowProjection (105 outputs each with a 24-frame
                    # window); 64-128 cost the same here, 256 half as much again
TICK = 25           # LSTM steps between cancel checks
# batches run side by side in threads, BLAS at one thread meanwhile (blas_threads): numpy releases
# the GIL in its GEMMs and ufuncs, so the per-step work of the batches overlaps. 300 s on 2 idle
# cores: 2.6-3.4 s, against 3.5-4.0 s for one batch at a time with BLAS threads (docs/bench.md)
WORKERS = max(1, min(4, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity")
                     else os.cpu_count() or 1))
POLL_S = 0.05       # seconds at most between the calling thread's progress and cancel calls
# exp's argument is clamped here: exp(80) = 5.5e34 is finite in float32 and sigmoid(-80) = 2e-35,
# so a saturated gate is exact and raises no overflow (numpy's errstate did not silence it in
# worker threads: numpy 1.26, checked)
EXP_MAX = 80.0


@dataclass(frozen=True)
class Span:
    """One chunk of a clip: frames [a, b) go through the network, [start, b) are kept
    (a .. start is the warm-up that the previous chunk already output)."""
    a: int
    start: int
    b: int


def plan(n_frames: int, chunk: int = CHUNK, warmup: int = WARMUP, batch: int = BATCH,
         min_batches: int = 1) -> List[List[Span]]:
    """The chunks of an n_frames clip, in batches of at most `batch`, balanced (75 chunks at
    batch 64 -> 38 + 37, not 64 + 11); the number of batches is a multiple of `min_batches` where
    there are that many chunks (the engine's workers each take one at a time). Shared by this
    engine and torch_engine."""
    starts = list(range(0, n_frames, chunk))
    if not starts:
        return []
    n_batches = _ceil_div(len(starts), batch)
    n_batches = min(len(starts), _ceil_div(n_batches, min_batches) * min_batches)
    sizes = [len(starts) // n_batches + (i < len(starts) % n_batches) for i in range(n_batches)]
    bounds = np.cumsum([0] + sizes)
    return [[Span(max(0, s - warmup), s, min(n_frames, s + chunk)) for s in starts[i:j]]
            for i, j in zip(bounds[:-1], bounds[1:])]


def _ceil_div(a: int, b: int) -> int:
    return -(-a // b)


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(np.minimum(-x, EXP_MAX)))


class _LSTM:
    """S parallel LSTM stacks that read the same input (S = 1 for the shared stage, 3 for the
    viseme stage), from torch-named weights: prefix.weight_ih_l{k} ...

    Per layer: W_ih (S, D, 4H), W_hh (S, H, 4H), b (S, 4H), gates reordered to (i, f, o, g) with the
    sigmoid gates' rows pre-scaled by -1 and the g gate's by -2, so that one exp per step gives all
    four: sigmoid(x) = 1 / (1 + exp(-x)) and tanh(x) = 2 sigmoid(2x) - 1.
    """

    def __init__(self, w: Dict[str, np.ndarray], prefixes):
        self.S = len(prefixes)
        self.layers = []
        k = 0
        while f"{prefixes[0]}.weight_ih_l{k}" in w:
            wih, whh, bs = [], [], []
            for p in prefixes:
                H = w[f"{p}.weight_hh_l{k}"].shape[1]
                order = np.r_[0:2 * H, 3 * H:4 * H, 2 * H:3 * H]     # i f g o -> i f o g
                scale = np.r_[np.full(3 * H, -1.0), np.full(H, -2.0)].astype(np.float32)
                wih.append((w[f"{p}.weight_ih_l{k}"][order] * scale[:, None]).T)
                whh.append((w[f"{p}.weight_hh_l{k}"][order] * scale[:, None]).T)
                bs.append((w[f"{p}.bias_ih_l{k}"] + w[f"{p}.bias_hh_l{k}"])[order] * scale)
            self.layers.append((np.ascontiguousarray(np.stack(wih), np.float32),
                                np.ascontiguousarray(np.stack(whh), np.float32),
                                np.stack(bs).astype(np.float32), H))
            k += 1
        if not self.layers:
            raise KeyError(f"no LSTM weights under {prefixes[0]!r}")
        wih0 = self.layers[0][0]
        # layer 0's S input matrices side by side (D, S * 4H): project0's one GEMM for all stacks
        self.wih0_cat = np.ascontiguousarray(wih0.transpose(1, 0, 2).reshape(wih0.shape[1], -1))

    def state(self, batch: int):
        return [(np.zeros((self.S, batch, H), np.float32), np.zeros((self.S, batch, H), np.float32))
                for (_, _, _, H) in self.layers]

    @staticmethod
    def _cell(g, c, H):
        """g (..., 4H) pre-scaled gate inputs (overwritten), c (..., H) -> (h, c)."""
        np.minimum(g, EXP_MAX, out=g)
        r = np.exp(g, out=g)
        r += 1.0
        np.reciprocal(r, out=r)          # sigmoid of i, f, o; sigmoid(2x) of g
        tg = r[..., 3 * H:]
        tg *= 2.0
        tg -= 1.0                        # tanh of g
        c = r[..., H:2 * H] * c
        c += r[..., :H] * tg
        tc = c * -2.0
        np.minimum(tc, EXP_MAX, out=tc)
        np.exp(tc, out=tc)
        tc += 1.0
        np.divide(2.0, tc, out=tc)
        tc -= 1.0                        # tanh(c)
        return r[..., 2 * H:3 * H] * tc, c

    def project0(self, x: np.ndarray) -> np.ndarray:
        """Layer-0 input projections (bias included) of (N, D) rows -> (N, S, 4H), one GEMM."""
        _, _, b, H = self.layers[0]
        return (x @ self.wih0_cat).reshape(len(x), self.S, 4 * H) + b[None]

    def run(self, layer0: Callable[[int, int], np.ndarray], B: int, T: int,
            tick: Optional[Callable[[int], None]] = None) -> np.ndarray:
        """layer0(t0, t1) -> (B, t1 - t0, S, 4H) layer-0 input projections of steps t0..t1-1 (bias
        included; see project0) -> top layer h (S, B, T, H), from zero state. tick(n) is called
        every TICK time steps with the steps done since the last call. Projections are made one
        block of PROJ_BLOCK steps at a time, so a batch never holds all of them.

        Layer by layer: each layer's input projections for a block of steps are one GEMM; only
        the recurrent product runs per step. (A wavefront over the layers, one batched GEMM per step
        for all layers, was measured slower here: it moves the input projections of layers >= 1
        into the small per-step GEMMs.)"""
        h_seq = None
        for li, (wih, whh, b, H) in enumerate(self.layers):
            h = np.zeros((self.S, B, H), np.float32)
            c = np.zeros((self.S, B, H), np.float32)
            out = np.empty((self.S, B, T, H), np.float32)
            g = np.empty((self.S, B, 4 * H), np.float32)
            for t0 in range(0, T, PROJ_BLOCK):
                t1 = min(T, t0 + PROJ_BLOCK)
                # input projections for a block of steps: one GEMM, memory bounded by the block
                if li == 0:
                    xp = layer0(t0, t1).transpose(2, 0, 1, 3)       # (S, B, n, 4H), a view
                else:
                    xp = np.matmul(h_seq[:, :, t0:t1].reshape(self.S, B * (t1 - t0), -1), wih)
                    xp = xp.reshape(self.S, B, t1 - t0, 4 * H)
                    xp += b[:, None, None, :]
                for t in range(t0, t1):
                    np.matmul(h, whh, out=g)
                    g += xp[:, :, t - t0]
                    h, c = self._cell(g, c, H)
                    out[:, :, t] = h
                    if tick is not None and t % TICK == TICK - 1:
                        tick(TICK)
            h_seq = out
        return h_seq

    def step(self, x: np.ndarray, state) -> np.ndarray:
        """One frame for (B, D) input; updates `state` in place; returns top h (S, B, H)."""
        h_in = x
        for li, (wih, whh, b, H) in enumerate(self.layers):
            h, c = state[li]
            g = np.matmul(h_in, wih) if h_in.ndim == 3 else np.matmul(h_in[None], wih)
            g += np.matmul(h, whh)
            g += b[:, None, :]
            h, c = self._cell(g, c, H)
            state[li] = (h, c)
            h_in = h
        return h_in


class _WindowProjection:
    """The shared stage's layer-0 input projections of the context windows, as a correlation along
    time computed in DFT blocks:

        P[t] = b + sum_k W_k x[t - before + k],   k = 0 .. before + after  (W_k: tap k's (4H, 65))

    equal to project0(context_window_range(x, a, b)) to float32 rounding (about 1e-6 of the
    projections' scale). Why: the direct product is 24 x 65 x 4H multiply-adds per frame, over a
    quarter of the whole network's (2.9 M per frame, warm-up included, for the packaged model); here
    a block of L = DFT_BLOCK frames gives L - 23 outputs from 65 complex products of (65, 4H) plus the
    two transforms, about a fifth of that. The transforms are float32 matmuls with DFT matrices, not
    numpy.fft (float64 only before numpy 2), so all of it runs in BLAS. For 4096 frames on this
    machine, one thread: 75 ms direct, 22 ms here (4H = 512); 141 ms and 55 ms at 4H = 1024."""

    def __init__(self, w_cat: np.ndarray, bias: np.ndarray, before: int, after: int,
                 block: int = DFT_BLOCK):
        """w_cat (K * n_feat, N): the layer's input weights, rows in window order (oldest frame
        first, as context_window_range); bias (N,); K = before + 1 + after <= block."""
        K = before + 1 + after
        if K > block:
            raise ValueError(f"a DFT block of {block} frames is shorter than the {K}-frame window")
        n_feat, N = w_cat.shape[0] // K, w_cat.shape[1]
        L, n_freq = block, block // 2 + 1
        self.before, self.L, self.n_freq, self.N = before, L, n_freq, N
        self.M = L - K + 1                   # outputs per block (the rest would wrap around)
        ang = 2 * np.pi * np.outer(np.arange(n_freq), np.arange(L)) / L             # (F, L)
        # forward real DFT as one matmul: rows 0 .. F-1 the real parts, F .. 2F-1 the imaginary
        self.fwd = np.concatenate([np.cos(ang), -np.sin(ang)]).astype(np.float32)     # (2F, L)
        taps = w_cat.reshape(K, n_feat, N).astype(np.float64)
        w_f = np.tensordot(np.exp(-1j * ang[:, :K]), taps, axes=(1, 0))              # (F, n_feat, N)
        self.w_f = np.ascontiguousarray(np.conj(w_f)).astype(np.complex64)   # correlation, not convolution
        # inverse of a real signal's half spectrum, outputs 0 .. M-1 only: bins 1 .. F-2 count twice
        amp = np.full(n_freq, 2.0)
        amp[0] = 1.0
        if L % 2 == 0:
            amp[-1] = 1.0
        ang_i = 2 * np.pi * np.outer(np.arange(self.M), np.arange(n_freq)) / L      # (M, F)
        self.inv = (np.concatenate([amp * np.cos(ang_i), -amp * np.sin(ang_i)], 1) / L).astype(np.float32)
        self.bias = np.asarray(bias, np.float32)

    def __call__(self, x: np.ndarray, a: int, b: int) -> np.ndarray:
        """x (T, n_feat) normalised features -> (b - a, N) projections of frames a .. b-1 (bias
        included), the window's edges replicated at x's own ends only, as context_window_range."""
        T, D = x.shape
        M, L, n_freq, N = self.M, self.L, self.n_freq, self.N
        nb = _ceil_div(b - a, M)
        # block i's L input frames start at a - before + i M (clipped: edges replicated)
        rows = np.clip(a - self.before + np.arange(nb)[:, None] * M + np.arange(L), 0, T - 1)
        seg = x[rows.T]                                                               # (L, nb, D)
        spec = self.fwd @ seg.reshape(L, nb * D)                                      # (2F, nb D)
        x_f = np.empty((n_freq, nb, D), np.complex64)
        x_f.real = spec[:n_freq].reshape(n_freq, nb, D)
        x_f.imag = spec[n_freq:].reshape(n_freq, nb, D)
        p_f = np.matmul(x_f, self.w_f)                                                # (F, nb, N)
        parts = np.concatenate([p_f.real, p_f.imag]).reshape(2 * n_freq, nb * N)
        p = (self.inv @ parts).reshape(M, nb, N).transpose(1, 0, 2).reshape(nb * M, N)[:b - a]
        p += self.bias                   # in place: p is the matmul's own output (or its copy)
        return p


class _MLP:
    def __init__(self, w, prefix):
        self.w1, self.b1 = w[f"{prefix}.0.weight"].T.copy(), w[f"{prefix}.0.bias"]
        self.w2, self.b2 = w[f"{prefix}.2.weight"].T.copy(), w[f"{prefix}.2.bias"]

    def __call__(self, h):
        return np.maximum(h @ self.w1 + self.b1, 0.0) @ self.w2 + self.b2


class Engine:
    """The trained network in numpy (an inference.InferenceEngine). Inputs are raw features;
    normalisation (Model.normalise) is applied here."""

    def __init__(self, model: Model):
        cfg = model.config
        if cfg.get("cell", "lstm") != "lstm":
            raise ValueError("the numpy engine runs LSTM models only")
        w = model.weights
        self.model = model
        self.before, self.after = cfg["context_before"], cfg["context_after"]
        self.inputs = cfg.get("viseme_inputs", "zqx")
        self.shared = _LSTM(w, ["shared"])
        _, _, b0, _ = self.shared.layers[0]
        self.window_projection = _WindowProjection(self.shared.wih0_cat, b0[0], self.before,
                                                   self.after)
        self.group_dec, self.lmk_dec = _MLP(w, "group_dec"), _MLP(w, "lmk_dec")
        self.viseme = _LSTM(w, ["act_rnn", "val_rnn", "jali_rnn"])    # three stacks, one input
        self.act_dec, self.val_dec, self.jali_dec = (_MLP(w, n) for n in ("act_dec", "val_dec", "jali_dec"))

    def normalise(self, feats: np.ndarray) -> np.ndarray:
        return self.model.normalise(feats)

    def _viseme_in(self, z, q, x):
        return np.concatenate([t for k, t in (("z", z), ("q", q), ("x", x)) if k in self.inputs], -1)

    def _forward(self, p_all: np.ndarray, rows: np.ndarray, x: np.ndarray, keep,
                 tick=None) -> Dict[str, np.ndarray]:
        """p_all (N, 1, 4H) shared layer-0 projections of the batch's frames; rows (B, T) the row
        of p_all for each chunk step (-1: padding after a short last chunk); x (B, T, 65)
        normalised features; keep: per chunk (offset, count) of the frames to return -> {EngineOutputs
        field: (sum of counts, n)}, chunks in order. The shared decoders run on every frame (the viseme
        stage reads them); the viseme decoders only on the kept frames."""
        B, T = rows.shape
        pad = np.concatenate([p_all, np.zeros((1,) + p_all.shape[1:], np.float32)])

        def shared0(t0, t1):
            return pad[rows[:, t0:t1]]            # row -1 is the zero row at the end

        h = self.shared.run(shared0, B, T, tick)[0]
        z, q = self.group_dec(h), self.lmk_dec(h)
        vin = self._viseme_in(z, q, x)
        S = self.viseme.S

        def viseme0(t0, t1):
            v = vin[:, t0:t1]
            return self.viseme.project0(v.reshape(-1, v.shape[-1])).reshape(B, t1 - t0, S, -1)

        ha, hv, hj = self.viseme.run(viseme0, B, T, tick)

        def kept(y):
            return np.concatenate([y[r, off:off + n] for r, (off, n) in enumerate(keep)])
        return {"groups": kept(z), "landmarks": kept(q), "activations": _sigmoid(self.act_dec(kept(ha))),
                "values": self.val_dec(kept(hv)), "jali": self.jali_dec(kept(hj))}

    def run_sequence(self, feats: np.ndarray) -> EngineOutputs:
        """One long sequence, no chunking (the reference for the chunked mode)."""
        T = len(feats)
        return self.run(feats, chunk=max(T, 1), warmup=0, batch=1)

    def run(self, feats: np.ndarray, chunk: int = CHUNK, warmup: int = WARMUP, batch: int = BATCH,
            progress: Optional[Callable[[float], None]] = None,
            cancel: Optional[Callable[[], bool]] = None,
            outputs: Iterable[str] = OUTPUTS, workers: int = WORKERS) -> EngineOutputs:
        """Offline, chunked: (T, 65) raw features -> EngineOutputs of (T, n) arrays; `outputs`
        names the fields to compute into the result, the others are None (an hour of landmarks
        alone is 110 MB). `workers` batches of up to batch / workers chunks run side by side in
        threads, so memory is bounded by `batch` chunks whatever the workers; progress and cancel
        are called from the calling thread only (when a batch is done, at least every POLL_S), so a
        caller may touch bpy in them."""
        wanted = output_names(outputs)
        x = self.normalise(feats)
        T = len(x)
        workers = max(1, workers)
        batches = plan(T, chunk, warmup, _ceil_div(batch, workers), min_batches=workers)
        L = chunk + warmup
        total = len(batches) * L * (len(self.shared.layers) + len(self.viseme.layers))
        done = [0] * len(batches)          # LSTM steps per batch, each written by its own worker
        stop = threading.Event()
        outs: Dict[str, np.ndarray] = {}

        caller_err = np.geterr()           # numpy's error state is per thread: the workers take
                                           # the caller's (pipeline's errstate: check_finite reports)

        def one(i: int) -> Dict[str, np.ndarray]:
            def tick(n: int) -> None:      # in the worker, every TICK steps: a prompt cancel
                done[i] += n
                if stop.is_set():
                    raise InterruptedError("cancelled")
            with np.errstate(**caller_err):
                return self._batch(x, batches[i], L, tick)

        # BLAS at one thread for one worker too: one rule, and a lone worker is a one-core machine
        # or a clip of one batch (a few seconds), where BLAS threads gain little
        with blas_threads.one_thread(), ThreadPoolExecutor(max(1, min(workers, len(batches)))) as pool:
            pending = {pool.submit(one, i): i for i in range(len(batches))}
            try:
                while pending:
                    # a poll: back when a batch is done or after POLL_S, whichever is first
                    finished, _ = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
                    for fut in finished:
                        group = batches[pending.pop(fut)]
                        for k, v in fut.result().items():
                            if k in wanted:
                                if k not in outs:
                                    outs[k] = np.empty((T, v.shape[-1]), np.float32)
                                outs[k][group[0].start:group[-1].b] = v   # kept rows: start .. b-1
                    if progress is not None:
                        progress(min(1.0, sum(done) / total))
                    check_cancel(cancel)
            except BaseException:
                stop.set()                   # running workers stop at their next tick,
                pool.shutdown(wait=True, cancel_futures=True)   # queued ones never start
                raise
        if progress is not None:
            progress(1.0)
        return outputs_of(outs)

    def _batch(self, x: np.ndarray, group: List[Span], L: int, tick) -> Dict[str, np.ndarray]:
        """One batch of chunks (x: the clip's normalised features) -> _forward's outputs."""
        # the batch's chunks cover one contiguous range of frames: project its windows once
        # (warm-up frames overlap the previous chunk and are not projected twice)
        A, E = group[0].a, group[-1].b
        p_all = np.concatenate([self.window_projection(x, a, min(E, a + WINDOW_BLOCK))
                                for a in range(A, E, WINDOW_BLOCK)])[:, None, :]   # (N, 1, 4H)
        n_steps = min(L, E - A)
        rows = np.full((len(group), n_steps), -1, np.int64)
        xb = np.zeros((len(group), n_steps, x.shape[1]), np.float32)
        keep = []
        for r, c in enumerate(group):
            rows[r, :c.b - c.a] = np.arange(c.a - A, c.b - A)
            xb[r, :c.b - c.a] = x[c.a:c.b]
            keep.append((c.start - c.a, c.b - c.start))
        return self._forward(p_all, rows, xb, keep, tick)

    def streamer(self) -> "Streamer":
        return Streamer(self)


class Streamer:
    """Push audio (16 kHz mono float32, any block size); get output rows (EngineOutputs of (n,)
    arrays, one per frame) with 12-frame lag.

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
        self.states = {"shared": engine.shared.state(1), "viseme": engine.viseme.state(1)}
        self.normalise = engine.model.normaliser()   # this stream's own (running) normalisation

    def _emit(self, t: int) -> EngineOutputs:
        e = self.e
        # window of frames t-12..t+11 with the start edge replicated
        base = self.n_feat - len(self.feats)
        rows = [self.feats[min(max(i, 0), self.n_feat - 1) - base] if i >= 0 else self.first
                for i in range(t - e.before, t + e.after + 1)]
        xw = np.concatenate(rows)[None]
        x = self.feats[t - base][None]
        h = e.shared.step(xw, self.states["shared"])[0]
        z, q = e.group_dec(h), e.lmk_dec(h)
        ha, hv, hj = e.viseme.step(e._viseme_in(z, q, x), self.states["viseme"])
        out = EngineOutputs(groups=z[0], landmarks=q[0], activations=_sigmoid(e.act_dec(ha))[0],
                            values=e.val_dec(hv)[0], jali=e.jali_dec(hj)[0])
        # keep only what future windows need
        need = self.n_out + 1 - e.before
        while len(self.feats) > 1 and self.n_feat - len(self.feats) < need:
            self.feats.pop(0)
        return out

    def _add_features(self, frames: np.ndarray) -> List[EngineOutputs]:
        out = []
        for f in self.normalise(F.compute_frames(frames)):
            if self.first is None:
                self.first = f
            self.feats.append(f)
            self.n_feat += 1
            while self.n_out + self.e.after < self.n_feat:
                out.append(self._emit(self.n_out))
                self.n_out += 1
        return out

    def push(self, samples: np.ndarray) -> List[EngineOutputs]:
        x = np.asarray(samples, np.float32)
        if len(x) == 0:
            return []
        x = F.dither(x, self.n_samples)          # the offline features' dither at these positions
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

    def flush(self) -> List[EngineOutputs]:
        """End of clip: zero-pad as the offline features do, then replicate the last frame."""
        total = F.n_frames(self.n_samples)
        out = []
        missing = total - self.n_feat
        if missing > 0:
            pad = np.zeros((missing - 1) * F.HOP + F.WIN - len(self.buf), np.float32)
            buf = np.concatenate([self.buf, pad])
            frames = np.lib.stride_tricks.sliding_window_view(buf, F.WIN)[::F.HOP][:missing]
            out += self._add_features(frames)
        while self.n_out < self.n_feat:
            out.append(self._emit(self.n_out))
            self.n_out += 1
        return out
