"""Benchmarks: speed, scaling, and the paper's ASR-based baseline, side by side.

    .venv/bin/python bench/run.py [--quick] [--corpus corpus/full] [--skip-baseline]
Writes docs/bench.json and docs/bench.md. Every speed figure is the median of several runs on
this machine (stated in the output); the machine is shared and its VM pauses at times, so p99s
are noisy. Peak memory is measured in a fresh subprocess (VmHWM) per clip length.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
DOCS = os.path.join(ROOT, "docs")


def speech_clip(seconds: float, seed: int = 0) -> np.ndarray:
    """Real TTS speech of the wanted length (flite voices and sentences, pauses between)."""
    from visemenet_core.training.tts import Voice, synthesize
    texts = ["Bob made a map of the moon and we saw it shine.", "She sells sea shells by the shore.",
             "Put the blue box on the white chair, please.", "Five fat frogs flew past the farm."]
    voices = ("slt", "rms", "awb", "kal16")
    parts, n = [], 0
    base = []
    for i, t in enumerate(texts):
        r = synthesize(Voice("flite", voices[i % 4]), t)
        base.append(np.concatenate([r.samples, np.zeros(4000, np.float32)]))
    k = 0
    while n < seconds * 16000:
        parts.append(base[k % len(base)])
        n += len(parts[-1])
        k += 1
    x = np.concatenate(parts)[:int(seconds * 16000)]
    rng = np.random.default_rng(seed)
    return (x + 1e-4 * rng.standard_normal(len(x))).astype(np.float32)


def median_time(fn, repeats: int = 5):
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts))


PIPELINE_VARIANTS = (("numpy", None), ("numpy", 24), ("torch", 24))   # (engine, key grid fps)


def bench_pipeline(seconds_list, repeats):
    """Whole pipeline and per stage (features, network, post-processing, key reduction), for the
    numpy engine (what Blender runs) and the torch bf16 backend, keys (the default density) on the
    100 fps dense samples (the CLI's JSON) or on 24 fps scene frames (what the add-on writes).
    BLAS/torch threads: their defaults (2)."""
    from visemenet_core import features, pipeline, postprocess
    from visemenet_core.keys import reduce as keyreduce
    from visemenet_core.schema import CHANNELS
    rows = []
    for sec in seconds_list:
        x = speech_clip(sec)
        reps = repeats if sec <= 60 else 1
        for engine, grid in PIPELINE_VARIANTS:
            try:
                eng = pipeline.get_engine(engine=engine)
            except ValueError:
                continue                        # torch not installed
            feats = features.compute(x)
            out = eng.run(feats, outputs=("groups", "activations", "values", "jali"))
            level = features.level(feats)
            dense = postprocess.model_dense(out, eng.model, level=level)

            dn = keyreduce.DENSITIES[keyreduce.DEFAULT_DENSITY]     # what the CLI and add-on write

            def keys():
                return keyreduce.reduce_animation(dense, CHANNELS, 100, dn.tolerance, scene_fps=grid,
                                                  poses=dn.poses)

            def whole():
                f = features.compute(x)
                o = eng.run(f, outputs=("groups", "activations", "values", "jali"))
                d = postprocess.model_dense(o, eng.model, level=features.level(f))
                return keyreduce.reduce_animation(d, CHANNELS, 100, dn.tolerance, scene_fps=grid,
                                                  poses=dn.poses)
            st = {
                "features": median_time(lambda: features.compute(x), reps),
                "network": median_time(lambda: eng.run(feats, outputs=("groups", "activations", "values", "jali")), reps),
                "postprocess": median_time(lambda: postprocess.model_dense(
                    out, eng.model, level=level), reps),
                "keyreduce": median_time(keys, reps),
            }
            total = median_time(whole, reps)
            n_keys = keyreduce.key_count(keys())
            rows.append({"seconds": sec, "engine": engine, "key_grid_fps": grid or 100,
                         "total_s": total, "x_realtime": sec / total, "stages_s": st,
                         "keys_per_second": n_keys / sec})
            print(f"pipeline {sec:>6.0f} s audio, {engine}, keys at {grid or 100} fps: {total:.3f} s = "
                  f"{sec / total:.0f}x real time; "
                  + ", ".join(f"{k} {v * 1000:.0f} ms" for k, v in st.items())
                  + f"; {n_keys / sec:.1f} keys/s", flush=True)
    return rows


def bench_torch(seconds: float, repeats: int):
    """The same network in torch (fp32 and bf16 autocast), one sequence and chunked as one batch;
    the bf16 row only where this CPU runs a bf16 LSTM (nets.bf16_autocast_works: oneDNN has none
    on AVX2-only CPUs, and the call raises there)."""
    try:
        import torch
    except ImportError:
        return None
    from visemenet_core import features, model_io, pipeline
    from visemenet_core.nets import bf16_autocast_works, from_model, window
    m = model_io.load()
    net = from_model(m)
    x = speech_clip(seconds)
    f = m.normalise(features.compute(x))
    xt = torch.from_numpy(f)[None]
    C, W = 400, 100
    T = len(f)
    idx = [np.clip(np.arange(s - W, s + C), 0, T - 1) for s in range(0, T, C)]
    xc = torch.from_numpy(np.stack([f[i] for i in idx]))
    out = {}
    with torch.no_grad():
        out["torch_fp32_sequence_s"] = median_time(lambda: net(window(xt), xt), repeats)
        out["torch_fp32_chunked_s"] = median_time(lambda: net(window(xc), xc), repeats)
        if bf16_autocast_works():
            with torch.autocast("cpu", dtype=torch.bfloat16):
                out["torch_bf16_chunked_s"] = median_time(lambda: net(window(xc), xc), repeats)
    eng = pipeline.get_engine()
    raw = features.compute(x)
    out["numpy_chunked_s"] = median_time(lambda: eng.run(raw), repeats)
    out["seconds"] = seconds
    print("torch vs numpy (network only, %.0f s audio): " % seconds
          + ", ".join(f"{k} {v:.3f}" for k, v in out.items() if k.endswith("_s")), flush=True)
    return out


def bench_streaming(seconds: float = 20.0):
    """Per 10 ms frame latency of the streaming engine, one thread (features + network)."""
    from visemenet_core import pipeline
    eng = pipeline.get_engine()
    x = speech_clip(seconds)
    st = eng.streamer()
    lat = []
    for i in range(0, len(x) - 160, 160):
        t = time.perf_counter()
        st.push(x[i:i + 160])
        lat.append(time.perf_counter() - t)
    lat = np.array(lat[20:]) * 1000
    res = {"median_ms": float(np.median(lat)), "p99_ms": float(np.percentile(lat, 99)),
           "core_fraction_at_100fps": float(np.median(lat) / 10.0),
           "lag_ms_from_frame_centre": 122.5}
    print(f"streaming: median {res['median_ms']:.2f} ms/frame, p99 {res['p99_ms']:.2f} ms "
          f"(1 thread), lag 122.5 ms + compute", flush=True)
    return res


def _peak_rss_mb() -> float:
    """Peak resident memory of this process image (VmHWM; ru_maxrss would include the parent's
    peak from before exec on Linux)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _memory_child(seconds: float) -> None:
    import tempfile

    import soundfile as sf
    x = speech_clip(min(seconds, 60.0))
    reps = int(np.ceil(seconds / 60.0))
    path = os.path.join(tempfile.mkdtemp(), "long.wav")
    with sf.SoundFile(path, "w", 16000, 1, subtype="PCM_16") as f:
        for _ in range(reps):
            f.write(x)
    del x
    from visemenet_core import pipeline
    pipeline.get_engine()
    base = _peak_rss_mb()
    t = time.perf_counter()
    anim = pipeline.animate(path)
    el = time.perf_counter() - t
    peak = _peak_rss_mb()
    print(json.dumps({"seconds": reps * 60.0 if seconds >= 60 else seconds, "time_s": el,
                      "peak_rss_mb": peak, "rss_before_mb": base,
                      "frames": anim.n_frames}))


def bench_scaling(seconds_list):
    rows = []
    for sec in seconds_list:
        r = subprocess.run([sys.executable, __file__, "--memory-child", str(sec)], capture_output=True,
                           text=True, env={**os.environ, "PYTHONPATH": ROOT})
        if r.returncode != 0:
            print(r.stderr[-2000:])
            continue
        row = json.loads(r.stdout.strip().splitlines()[-1])
        rows.append(row)
        print(f"scaling {row['seconds']:>6.0f} s: {row['time_s']:.2f} s "
              f"({row['seconds'] / row['time_s']:.0f}x), peak RSS {row['peak_rss_mb']:.0f} MB", flush=True)
    return rows


def bench_blender(minutes: float = 5.0):
    """Key writing and audio -> keys in the bpy module (bench/blender_keys.py, fresh processes)."""
    lines = []
    for extra in ([], ["--network"]):
        try:
            r = subprocess.run([sys.executable, os.path.join(ROOT, "bench", "blender_keys.py"),
                                "--minutes", str(minutes)] + extra, capture_output=True, text=True,
                               timeout=900)
        except (OSError, subprocess.TimeoutExpired) as ex:
            lines.append(f"(bench/blender_keys.py {' '.join(extra)} failed: {ex})")
            continue
        out = [ln for ln in r.stdout.splitlines() if ln.strip()]
        lines += out[-4:] if r.returncode == 0 else [f"(failed: {r.stderr.strip()[-300:]})"]
    for ln in lines:
        print("blender:", ln, flush=True)
    return lines


def write_report(res):
    os.makedirs(DOCS, exist_ok=True)
    with open(os.path.join(DOCS, "bench.json"), "w") as f:
        json.dump(res, f, indent=1)
    L = [f"# Benchmarks\n", f"Machine: {res['machine']}. Command: `.venv/bin/python bench/run.py`.\n"]
    if res.get("pipeline"):
        L += ["## Whole pipeline (load excluded: features + network + post-processing + key reduction)\n",
              "numpy: the fp32 engine Blender runs; torch: the optional bf16 backend "
              "(`visemenet infer --engine torch`). Keys with the default Key Density (POSES, "
              "docs/keys.md) on the 100 fps dense samples (the CLI's JSON) or on 24 fps frames "
              "(what the add-on writes).\n",
              "| audio | engine | key grid | total | x real time | features | network | post | keys | keys/s |",
              "|---|---|---|---|---|---|---|---|---|---|"]
        for r in res["pipeline"]:
            s = r["stages_s"]
            L.append(f"| {r['seconds']:.0f} s | {r.get('engine', 'numpy')} | {r.get('key_grid_fps', 100)} fps | "
                     f"{r['total_s']:.3f} s | {r['x_realtime']:.0f}x | "
                     f"{s['features'] * 1000:.0f} ms | {s['network'] * 1000:.0f} ms | "
                     f"{s['postprocess'] * 1000:.0f} ms | {s['keyreduce'] * 1000:.0f} ms | "
                     f"{r['keys_per_second']:.1f} |")
        L.append("\nGoal: at least 200x real time. Paper: 1 ms per frame (features + inference) on a TitanX GPU.\n")
    if res.get("torch"):
        t = res["torch"]
        L += [f"## Network only, {t['seconds']:.0f} s of audio\n", "| engine | seconds |", "|---|---|"]
        L += [f"| {k[:-2]} | {v:.3f} |" for k, v in t.items() if k.endswith("_s")]
        L.append("")
    if res.get("streaming"):
        s = res["streaming"]
        L += ["## Streaming (one 10 ms frame at a time, 1 thread)\n",
              f"median {s['median_ms']:.2f} ms, p99 {s['p99_ms']:.2f} ms per frame "
              f"({100 * s['core_fraction_at_100fps']:.0f}% of a core at 100 frames/s); "
              f"lag {s['lag_ms_from_frame_centre']} ms from the frame centre plus compute. Goal: 1.5 ms median.\n"]
    if res.get("scaling"):
        L += ["## Scaling with clip length (fresh process each; load + everything)\n",
              "| audio | time | x real time | peak RSS |", "|---|---|---|---|"]
        for r in res["scaling"]:
            L.append(f"| {r['seconds']:.0f} s | {r['time_s']:.2f} s | {r['seconds'] / r['time_s']:.0f}x | "
                     f"{r['peak_rss_mb']:.0f} MB |")
        L.append("\nGoal: a one-hour clip under 1 GB peak memory.\n")
    if res.get("blender"):
        L += ["## Blender (bpy module, 5-minute clip, 24 fps, demo face; bench/blender_keys.py)\n",
              "Goals: audio -> keys at most 3 s; key writing alone at most 0.2 s.\n", "```"]
        L += res["blender"] + ["```", ""]
    if res.get("baseline"):
        L += ["## Quality: network vs the paper's ASR baseline vs transcript mode\n",
              "| method | precision | recall | curve difference | group accuracy |", "|---|---|---|---|---|"]
        for name, s in res["baseline"].items():
            ga = "n/a" if s.get("group_accuracy") is None else f"{100 * s['group_accuracy']:.1f}%"
            L.append(f"| {name} | {100 * s['precision']:.1f}% | {100 * s['recall']:.1f}% | "
                     f"{100 * s['curve_difference']:.1f}% | {ga} |")
    with open(os.path.join(DOCS, "bench.md"), "w") as f:
        f.write("\n".join(L) + "\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--corpus", default=os.path.join(ROOT, "corpus", "full_v2"))
    ap.add_argument("--skip-baseline", action="store_true")
    ap.add_argument("--memory-child", type=float)
    args = ap.parse_args()
    if args.memory_child:
        _memory_child(args.memory_child)
        return
    res = {"machine": f"{os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
                      f"Python {platform.python_version()}, numpy {np.__version__}",
           "date": time.strftime("%Y-%m-%d")}
    reps = 3 if args.quick else 5
    res["pipeline"] = bench_pipeline([10, 60] if args.quick else [10, 60, 600], reps)
    res["torch"] = bench_torch(60, reps)
    res["streaming"] = bench_streaming(10 if args.quick else 30)
    res["scaling"] = bench_scaling([10, 60, 600, 3600])
    res["blender"] = bench_blender(5.0)
    baseline_json = os.path.join(DOCS, "baseline.json")
    if not args.skip_baseline and os.path.isdir(args.corpus):
        from bench.baseline import run_baseline
        res["baseline"] = run_baseline(args.corpus)
    elif os.path.exists(baseline_json):     # from an earlier `python bench/baseline.py`
        with open(baseline_json) as f:
            res["baseline"] = json.load(f)
    write_report(res)
    print("wrote docs/bench.md and docs/bench.json")


if __name__ == "__main__":
    main()
