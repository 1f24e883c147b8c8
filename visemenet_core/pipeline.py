"""Audio -> Animation: the one entry point the CLI, the exporters and the Blender add-on call.

    load/resample -> features (65 per 10 ms) -> numpy engine (chunked) -> post-processing
    -> dense 100 fps curves -> sparse keys (keys/reduce.py)
With `text`, the transcript mode runs instead: forced alignment -> procedural JALI animator.
"""
from __future__ import annotations

from functools import lru_cache
from typing import Callable, Optional

import numpy as np

from . import audio as audio_mod
from . import blas_threads, features, model_io, postprocess
from .inference import DEFAULT_ENGINE, EngineOutputs, InferenceEngine, load_engine
from .result import Animation
from .schema import CHANNELS, DENSE_FPS


@lru_cache(maxsize=4)
def _engine(path: Optional[str], name: str) -> InferenceEngine:
    return load_engine(name, path)


def get_engine(model: Optional[str] = None, engine: str = DEFAULT_ENGINE) -> InferenceEngine:
    """The inference engine for a model file (default: the packaged model); cached.
    engine: a name of inference.ENGINES ("numpy": fp32, what Blender runs; "torch": bf16)."""
    return _engine(model, engine)


def check_finite(out: EngineOutputs, dense: np.ndarray, model_path: str) -> None:
    """The engine's outputs and the post-processed curves, checked before anything is written:
    weights that pass model_io's checks (finite, right shapes) can still overflow float32 in the
    network (an inf, or inf - inf = NaN), and post-processing's clipping would turn an inf into a
    silent 1. Raises model_io.ModelError naming the model file and the output."""
    fields = [(name, v) for name, v in zip(out._fields, out) if v is not None] + [("curves", dense)]
    bad = [name for name, v in fields if not np.isfinite(v).all()]
    if bad:
        raise model_io.ModelError(
            f"{model_path}: the model produced non-finite values (NaN or infinity) in its "
            f"{', '.join(bad)} output; its weights are broken (overflowing): reinstall the "
            f"model or retrain it, or run with the packaged model (no --model)")


def animate(source, rate: Optional[int] = None, *, text: Optional[str] = None,
            model: Optional[str] = None, density: Optional[str] = None,
            tolerance: Optional[float] = None, keys: bool = True,
            engine: str = DEFAULT_ENGINE, channel: Optional[int] = None,
            progress: Optional[Callable[[float], None]] = None,
            cancel: Optional[Callable[[], bool]] = None) -> Animation:
    """source: a path, an Audio, or a mono/multi-channel array with `rate`.
    density/tolerance: the keys' keys.reduce.DENSITIES preset and an optional tolerance override;
    keys=False skips the 100 fps key reduction (the add-on reduces on the scene's frames itself).
    channel: read one channel of a multi-channel source (0 = first; default: the downmix).
    The audio's warnings (audio.Audio.warnings: cut-off file, cancelling stereo) are kept in
    meta["warnings"]. Raises audio.AudioError (bad audio), model_io.ModelError (missing/corrupt model,
    or non-finite engine outputs: check_finite), InterruptedError (cancel() returned True)."""
    a = audio_mod.as_audio(source, rate, channel)
    if text:
        return animate_transcript(a, text, density=density, tolerance=tolerance, keys=keys)
    eng = get_engine(model, engine)
    with blas_threads.one_thread():    # as in the engine's run: its workers are the parallelism
        feats = features.compute(a.samples, cancel=cancel)
    source_name, duration, warnings = a.source, a.duration, a.warnings
    del a                       # the samples are no longer needed (an hour is 230 MB)
    if progress:
        progress(0.05)
    # an overflow is reported once, by check_finite, not as numpy's RuntimeWarnings
    with np.errstate(over="ignore", invalid="ignore"):
        out = eng.run(feats, progress=(lambda f: progress(0.05 + 0.9 * f)) if progress else None,
                      cancel=cancel, outputs=("groups", "activations", "values", "jali"))
        level = features.level(feats)   # the pause gate's word tails; feats is freed below
        del feats
        dense = postprocess.model_dense(out, eng.model, level=level)
    check_finite(out, dense, eng.model.path or model_io.default_path())
    anim = Animation(dense=dense, channels=CHANNELS, fps=DENSE_FPS, source=source_name,
                     duration=duration, activations=out.activations,
                     phoneme_groups=np.argmax(out.groups, axis=1),
                     meta={"mode": "network", "model": eng.model.meta.get("name", "visemenet")})
    if warnings:
        anim.meta["warnings"] = list(warnings)
    if keys:
        anim.with_keys(density, tolerance)
    if progress:
        progress(1.0)
    return anim


def animate_transcript(source, text: str, rate: Optional[int] = None,
                       density: Optional[str] = None, tolerance: Optional[float] = None,
                       keys: bool = True) -> Animation:
    """Transcript mode: pocketsphinx forced alignment of `text`, then the procedural animator."""
    from . import align
    from .procedural import animator
    a = audio_mod.as_audio(source, rate)
    if not text or not text.strip():
        raise ValueError(f"{a.source or 'audio'}: the transcript is empty")
    phones = align.align(a.samples, text)
    anim = animator.animate(phones, a.samples, a.rate, source=a.source)
    anim.meta = {"mode": "transcript", "text": text,
                 "phones": [[p.label, round(p.start, 3), round(p.end, 3)] for p in phones]}
    if a.warnings:
        anim.meta["warnings"] = list(a.warnings)
    return anim.with_keys(density, tolerance) if keys else anim
