"""The VisemeNet network in torch (training and the reference for the numpy engine).

Paper section 4. Input per frame: the 1560-dim window of normalised features (frames t-12..t+11).
  shared:  3 unidirectional LSTM layers (hidden) over the window
  phoneme-group decoder: FC(fc) + ReLU + FC(21)  -> z_t (pre-softmax logits)
  landmark decoder:      FC(fc) + ReLU + FC(76)  -> q_t (displacements from the neutral face)
  viseme stage input: [z_t, q_t, x_t (the current frame's 65 features)], three separate 3-layer
  LSTMs, each with FC(fc) + ReLU + FC: 29 activation logits (sigmoid), 29 rig values, 2 JA/LI.
Ablations (section 6) are config switches: `viseme_inputs` (which of z, q, x feed the viseme stage)
and `cell` ("lstm", "gru", or "mlp": the sliding-window network without memory).

Torch is only needed for training; torch is imported here, never by the engine.
"""
from __future__ import annotations

import functools
from dataclasses import asdict, dataclass
from typing import Dict, Optional, Tuple

import numpy as np
import torch
from torch import nn

from .features import CONTEXT_AFTER, CONTEXT_BEFORE, N_FEAT
from .landmarks import N_COORDS
from .schema import N_GROUPS, N_RIG


@dataclass
class NetConfig:
    hidden: int = 256            # LSTM state size, shared stage
    layers: int = 3              # LSTM layers, shared stage
    viseme_hidden: int = 256     # LSTM state size, each viseme-stage branch
    viseme_layers: int = 3
    fc: int = 256                # width of the decoders' hidden FC layer
    cell: str = "lstm"           # "lstm" (paper), "gru" or "mlp" (sliding-window ablation)
    viseme_inputs: str = "zqx"   # z: group logits, q: landmarks, x: current features
    forget_bias: Optional[float] = None   # LSTM forget-gate bias at init (None: torch's default)
    context_before: int = CONTEXT_BEFORE
    context_after: int = CONTEXT_AFTER

    @property
    def n_window(self) -> int:
        return N_FEAT * (self.context_before + 1 + self.context_after)

    @property
    def viseme_in(self) -> int:
        return (N_GROUPS * ("z" in self.viseme_inputs) + N_COORDS * ("q" in self.viseme_inputs)
                + N_FEAT * ("x" in self.viseme_inputs))

    def to_dict(self) -> Dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Dict) -> "NetConfig":
        """Inverse of to_dict; ignores keys this version does not know (older/newer model files)."""
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


class Decoder(nn.Sequential):
    def __init__(self, n_in: int, n_hidden: int, n_out: int):
        super().__init__(nn.Linear(n_in, n_hidden), nn.ReLU(), nn.Linear(n_hidden, n_out))


class FrameMLP(nn.Module):
    """The sliding-window ablation: per-frame FC + ReLU layers instead of recurrent ones (it sees
    only the 24-frame input window, no memory). Returns (h, None) like nn.LSTM."""

    def __init__(self, n_in: int, hidden: int, layers: int):
        super().__init__()
        mods = []
        for k in range(layers):
            mods += [nn.Linear(n_in if k == 0 else hidden, hidden), nn.ReLU()]
        self.net = nn.Sequential(*mods)

    def forward(self, x):
        return self.net(x), None


def _rnn(cfg: NetConfig, n_in: int, hidden: int, layers: int) -> nn.Module:
    if cfg.cell == "mlp":
        return FrameMLP(n_in, hidden, layers)
    cls = {"lstm": nn.LSTM, "gru": nn.GRU}[cfg.cell]
    rnn = cls(n_in, hidden, layers, batch_first=True)
    if cfg.cell == "lstm" and cfg.forget_bias is not None:
        # a positive forget-gate bias makes the cells remember from the start, which speeds up
        # learning of timing (Jozefowicz et al. 2015); torch's gate order is i, f, g, o
        with torch.no_grad():
            for k in range(layers):
                getattr(rnn, f"bias_ih_l{k}")[hidden:2 * hidden] = cfg.forget_bias
                getattr(rnn, f"bias_hh_l{k}")[hidden:2 * hidden] = 0.0
    return rnn


class VisemeNet(nn.Module):
    def __init__(self, cfg: NetConfig = NetConfig()):
        super().__init__()
        self.cfg = cfg
        self.shared = _rnn(cfg, cfg.n_window, cfg.hidden, cfg.layers)
        self.group_dec = Decoder(cfg.hidden, cfg.fc, N_GROUPS)
        self.lmk_dec = Decoder(cfg.hidden, cfg.fc, N_COORDS)
        vh, vl = cfg.viseme_hidden, cfg.viseme_layers
        self.act_rnn = _rnn(cfg, cfg.viseme_in, vh, vl)
        self.act_dec = Decoder(vh, cfg.fc, N_RIG)
        self.val_rnn = _rnn(cfg, cfg.viseme_in, vh, vl)
        self.val_dec = Decoder(vh, cfg.fc, N_RIG)
        self.jali_rnn = _rnn(cfg, cfg.viseme_in, vh, vl)
        self.jali_dec = Decoder(vh, cfg.fc, 2)

    def shared_stage(self, xw: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        h, _ = self.shared(xw)
        return self.group_dec(h), self.lmk_dec(h)

    def viseme_stage(self, z: torch.Tensor, q: torch.Tensor, x: torch.Tensor):
        parts = [t for k, t in (("z", z), ("q", q), ("x", x)) if k in self.cfg.viseme_inputs]
        v_in = torch.cat(parts, dim=-1)
        a = self.act_dec(self.act_rnn(v_in)[0])
        v = self.val_dec(self.val_rnn(v_in)[0])
        j = self.jali_dec(self.jali_rnn(v_in)[0])
        return a, v, j

    def forward(self, xw: torch.Tensor, x: torch.Tensor) -> Dict[str, torch.Tensor]:
        """xw: (B, T, 1560) windowed normalised features; x: (B, T, 65) the current frames.
        Returns group logits (B,T,21), landmarks (B,T,76), activation logits (B,T,29),
        rig values (B,T,29), JA/LI (B,T,2)."""
        z, q = self.shared_stage(xw)
        a, v, j = self.viseme_stage(z, q, x)
        return {"z": z, "q": q, "a": a, "v": v, "j": j}


@functools.lru_cache(maxsize=1)
def bf16_autocast_works() -> bool:
    """Whether torch's CPU bf16 autocast runs an LSTM here. oneDNN has no bf16 LSTM on a CPU
    without AVX-512 BF16 or AMX (an AVX2-only AMD EPYC: "could not create a primitive descriptor
    for the LSTM forward propagation primitive"), so training and the torch engine fall back to
    fp32 there. Probed once per process with a 1-frame LSTM, forward and backward."""
    lstm = nn.LSTM(2, 2, batch_first=True)
    try:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            y, _ = lstm(torch.zeros(1, 1, 2))
        y.float().sum().backward()
    except RuntimeError:
        return False
    return True


def from_model(model) -> VisemeNet:
    """The torch network of a loaded model file (model_io.Model), weights in fp32, eval mode."""
    net = VisemeNet(NetConfig.from_dict(model.config))
    net.load_state_dict({k: torch.from_numpy(np.asarray(v, np.float32))
                         for k, v in model.weights.items()})
    return net.eval()


def warm_start(model, cfg: NetConfig) -> Tuple[VisemeNet, Tuple[str, ...]]:
    """A network of `cfg` holding every weight of the model file `model` (model_io.Model) that has
    the same name and shape, e.g. a student with fewer viseme layers than its teacher (the shared
    stage, the decoders and each viseme stack's first layers carry over) -> (the network in eval
    mode, the names of the parameters it starts fresh, at their initialisation)."""
    net = VisemeNet(cfg)
    state = net.state_dict()
    fresh = []
    for k, v in state.items():
        w = model.weights.get(k)
        if w is not None and tuple(w.shape) == tuple(v.shape):
            state[k] = torch.from_numpy(np.asarray(w, np.float32))
        else:
            fresh.append(k)
    net.load_state_dict(state)
    return net.eval(), tuple(fresh)


def window(x: torch.Tensor, before: int = CONTEXT_BEFORE, after: int = CONTEXT_AFTER) -> torch.Tensor:
    """(B, T, 65) -> (B, T, 24*65): frames t-12..t+11, edges replicated (as features.context_window)."""
    B, T, D = x.shape
    left = x[:, :1].expand(B, before, D)
    right = x[:, -1:].expand(B, after, D)
    xp = torch.cat([left, x, right], dim=1)
    w = xp.unfold(1, before + 1 + after, 1)          # (B, T, D, K)
    return w.permute(0, 1, 3, 2).reshape(B, T, (before + 1 + after) * D)
