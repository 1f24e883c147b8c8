"""Optional torch backend for offline inference (pipelines, batch farms; never inside Blender).

Same interface and chunking as engine.Engine.run (engine.plan: chunks of CHUNK frames after
WARMUP frames of warm-up, at most BATCH chunks per batch, so memory stays bounded), but the
network runs in torch with bf16 autocast: on a CPU with AMX bf16 the GEMMs are several times faster than numpy's fp32.
Outputs differ from the fp32 numpy engine by bf16 rounding (measured in docs/bench.md);
the numpy engine stays the default so that the CLI and the add-on give the same keys.

    pipeline.animate(path, engine="torch")      visemenet infer --engine torch ...
"""
from __future__ import annotations

from typing import Callable, Dict, Iterable, Optional

import numpy as np

from . import features as F
from .engine import CHUNK, WARMUP, plan
from .inference import LETTERS, OUTPUTS, EngineOutputs, check_cancel, output_names, outputs_of
from .model_io import Model

BATCH = 16          # chunks per batch (torch runs the recurrence efficiently at any batch)


class TorchEngine:
    """The trained network in torch (an inference.InferenceEngine); bf16 autocast by default."""

    def __init__(self, model: Model, bf16: bool = True, threads: Optional[int] = None):
        import torch
        from . import nets
        self.torch = torch
        self.model = model
        self.bf16 = bf16 and nets.bf16_autocast_works()   # fp32 where this CPU has no bf16 LSTM
        if threads:
            torch.set_num_threads(threads)
        self.net = nets.from_model(model)
        self.before, self.after = self.net.cfg.context_before, self.net.cfg.context_after

    def run(self, feats: np.ndarray, chunk: int = CHUNK, warmup: int = WARMUP, batch: int = BATCH,
            progress: Optional[Callable[[float], None]] = None,
            cancel: Optional[Callable[[], bool]] = None,
            outputs: Iterable[str] = OUTPUTS) -> EngineOutputs:
        """(T, 65) raw features -> EngineOutputs of (T, n) arrays, as engine.Engine.run."""
        torch = self.torch
        wanted = output_names(outputs)
        letter = {name: k for k, name in LETTERS.items()}     # the torch net's output keys
        x = self.model.normalise(feats)
        T = len(x)
        batches = plan(T, chunk, warmup, batch)
        outs: Dict[str, np.ndarray] = {}
        L = chunk + warmup
        K = self.before + 1 + self.after
        for bi, group in enumerate(batches):
            check_cancel(cancel)
            xb = np.zeros((len(group), L, x.shape[1]), np.float32)
            xwb = np.zeros((len(group), L, x.shape[1] * K), np.float32)
            for r, c in enumerate(group):
                xb[r, :c.b - c.a] = x[c.a:c.b]
                # edges replicated only at the clip's ends, as the numpy engine
                xwb[r, :c.b - c.a] = F.context_window_range(x, c.a, c.b, self.before, self.after)
            with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bf16):
                out = self.net(torch.from_numpy(xwb), torch.from_numpy(xb))
            for k in wanted:
                v = out[letter[k]].float().numpy()
                if k == "activations":
                    v = 1.0 / (1.0 + np.exp(-v))
                if k not in outs:
                    outs[k] = np.empty((T, v.shape[-1]), np.float32)
                for r, c in enumerate(group):
                    outs[k][c.start:c.b] = v[r, c.start - c.a:c.b - c.a]
            if progress is not None:
                progress(min(1.0, (bi + 1) / len(batches)))
        return outputs_of(outs)
