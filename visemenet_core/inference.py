"""The inference-engine seam: what every engine returns (EngineOutputs), what an engine offers
(InferenceEngine), and the one registry of engines by name (ENGINES) that pipeline and the
`visemenet infer --engine` option are built from.

Frames are the features' 10 ms frames: row t of every output is frame t (t / 100 s).
"""
from __future__ import annotations

from typing import Callable, Dict, Iterable, NamedTuple, Optional, Protocol, Tuple

import numpy as np

from . import model_io
from .model_io import Model


class EngineOutputs(NamedTuple):
    """The network's outputs for T frames; a field that was not asked for is None."""
    groups: Optional[np.ndarray]        # (T, 21) float32 phoneme-group logits (schema.PHONEME_GROUPS)
    landmarks: Optional[np.ndarray]     # (T, 76) float32 lower-face landmarks, x/y per landmark
    activations: Optional[np.ndarray]   # (T, 29) float32 probability in [0, 1] that a control is on
    values: Optional[np.ndarray]        # (T, 29) float32 rig control values, unclipped
    jali: Optional[np.ndarray]          # (T, 2) float32 JA (jaw) and LI (lip) fields, unclipped

    def __getitem__(self, key):
        # the paper's one-letter names (z q a v j), for readers not yet moved to the field
        # names (postprocess.to_dense, training/cli.py); new code reads the fields
        if isinstance(key, str):
            return getattr(self, LETTERS[key])
        return tuple.__getitem__(self, key)


OUTPUTS: Tuple[str, ...] = EngineOutputs._fields
LETTERS: Dict[str, str] = dict(zip("zqavj", OUTPUTS))


def output_names(outputs: Iterable[str]) -> Tuple[str, ...]:
    """Field names of EngineOutputs from field names or the legacy letters; ValueError names the
    valid ones."""
    names = tuple(LETTERS.get(o, o) for o in outputs)
    bad = [o for o in names if o not in OUTPUTS]
    if bad:
        raise ValueError(f"unknown engine output(s) {', '.join(bad)}: choose from {', '.join(OUTPUTS)}")
    return names


def outputs_of(arrays: Dict[str, np.ndarray]) -> EngineOutputs:
    """EngineOutputs from {field name: array}; the missing fields are None."""
    return EngineOutputs(**{f: arrays.get(f) for f in OUTPUTS})


def check_cancel(cancel: Optional[Callable[[], bool]]) -> None:
    """Raise InterruptedError("cancelled") when cancel() says so (the one way a job stops)."""
    if cancel is not None and cancel():
        raise InterruptedError("cancelled")


class InferenceEngine(Protocol):
    """An engine: the model it runs and an offline, chunked run over a clip's features."""
    model: Model

    def run(self, feats: np.ndarray, *, progress: Optional[Callable[[float], None]] = None,
            cancel: Optional[Callable[[], bool]] = None,
            outputs: Iterable[str] = OUTPUTS) -> EngineOutputs:
        """(T, 65) raw features -> EngineOutputs of T rows; progress(f) with f in [0, 1];
        InterruptedError once cancel() returns True."""
        ...


class EngineChoice(NamedTuple):
    """One entry of ENGINES."""
    help: str                                   # one line for the CLI's --engine help
    load: Callable[[Model], InferenceEngine]    # model -> engine; ValueError says what is missing


def _numpy(model: Model) -> InferenceEngine:
    from .engine import Engine
    return Engine(model)


def _torch(model: Model) -> InferenceEngine:
    try:
        from .torch_engine import TorchEngine
        return TorchEngine(model)
    except ImportError as ex:      # pragma: no cover - torch is optional
        raise ValueError(f"engine 'torch' needs PyTorch ({ex}); use the numpy engine") from None


ENGINES: Dict[str, EngineChoice] = {
    "numpy": EngineChoice("fp32 numpy, what Blender runs (default)", _numpy),
    "torch": EngineChoice("bf16 torch, needs PyTorch; faster on CPUs with AMX (pipelines, not Blender)",
                          _torch),
}
DEFAULT_ENGINE = "numpy"


def load_engine(name: str = DEFAULT_ENGINE, model: Optional[str] = None) -> InferenceEngine:
    """The engine `name` of ENGINES for a model file (default: the packaged model).
    Raises ValueError (unknown engine, or its library missing), model_io.ModelError."""
    if name not in ENGINES:
        raise ValueError(f"unknown engine {name!r}: choose one of {', '.join(ENGINES)}")
    return ENGINES[name].load(model_io.load(model))
