"""Benchmark: key writing for a 5-minute dialogue clip in Blender (goal: <= 0.2 s), plus the key
reduction time and the key density (goal: <= 40 keys per second of audio over all curves).

    .venv/bin/python bench/blender_keys.py [--minutes 5]             # key writing
    .venv/bin/python bench/blender_keys.py --network [--minutes 5]   # audio -> keys (goal <= 3 s)

Default: the clip is one flite sentence repeated; its curves come from the procedural JALI
animator on flite's phone timings (exact, so the numbers do not depend on a trained model).
--network: TTS speech of several voices (bench/run.py's clip) through the whole add-on path with
the packaged model (numpy engine, as inside Blender): read audio, engine, template, key
reduction on the scene's frames, key writing.
"""
import argparse
import os
import sys
import tempfile
import time
import wave

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--minutes", type=float, default=5.0)
    ap.add_argument("--fps", type=float, default=24.0)
    ap.add_argument("--network", action="store_true", help="audio -> keys with the packaged model")
    ap.add_argument("--density", default="POSES", help="a keys.reduce.DENSITIES preset (the add-on's "
                                                       "Key Density; default POSES, as shipped)")
    a = ap.parse_args()
    import bpy
    import blender_addon
    blender_addon.register()
    from blender_addon import demo_face, job as lipsync_job, writing
    from blender_addon.settings import Settings
    from visemenet_core.keys import reduce as keyreduce
    from visemenet_core.procedural import animator
    from visemenet_core.result import Animation
    from visemenet_core.training.tts import flite
    if a.network:
        return network(a)
    text = "I turn a voice recording into lip sync, so watch my mouth move"   # one utterance
    x, sr, phones = flite.synthesize(text)
    base = animator.animate(phones, x, sr)
    reps = int(np.ceil(a.minutes * 60 / base.duration))
    n = int(a.minutes * 60 * 100)
    dense = np.tile(base.dense, (reps, 1))[:n]
    audio = np.tile(x, reps)[:int(a.minutes * 60 * sr)]
    tmp = tempfile.mkdtemp()
    wav = os.path.join(tmp, "long.wav")
    with wave.open(wav, "wb") as w:
        w.setnchannels(1), w.setsampwidth(2), w.setframerate(sr)
        w.writeframes((np.clip(audio, -1, 1) * 32767).astype("<i2").tobytes())
    anim_path = os.path.join(tmp, "long.json")
    Animation(dense).to_json(anim_path)

    scene = bpy.context.scene
    scene.render.fps = int(a.fps)
    ob = demo_face.build(scene, controller=False)
    settings = Settings.for_density(a.density, animation_path=anim_path)
    t0 = time.perf_counter()
    job = lipsync_job.prepare(scene, ob, settings, filepath=wav, file_frame=1)
    t1 = time.perf_counter()
    res = lipsync_job.compute(job)
    t2 = time.perf_counter()
    info = writing.write(scene, job, res)
    t3 = time.perf_counter()
    secs = a.minutes * 60
    print(f"clip {secs:.0f} s at {a.fps:g} fps, {info.curves} curves")
    print(f"prepare (read audio) {t1 - t0:.2f} s | compute (template + key reduction) {t2 - t1:.2f} s | "
          f"write keys {t3 - t2:.3f} s (goal <= 0.2 s)")
    print(f"keys {info.keys} = {info.keys / secs:.1f} keys/s of audio (goal <= 40), density "
          f"{a.density}")
    k31 = keyreduce.reduce_animation(dense, base.channels, 100, settings.tolerance, scene_fps=a.fps,
                                     poses=settings.poses)
    print(f"all 31 JALI channels: {keyreduce.key_count(k31) / secs:.1f} keys/s")
    sys.stdout.flush()
    os._exit(0)


def network(a):
    """Audio -> keys through the add-on's own code path, timed by stage."""
    import bpy
    import blender_addon
    from blender_addon import demo_face, job as lipsync_job, writing
    from blender_addon.settings import Settings
    sys.path.insert(0, os.path.join(ROOT, "bench"))
    from run import speech_clip
    secs = a.minutes * 60
    x = speech_clip(secs)
    wav = os.path.join(tempfile.mkdtemp(), "long.wav")
    with wave.open(wav, "wb") as w:
        w.setnchannels(1), w.setsampwidth(2), w.setframerate(16000)
        w.writeframes((np.clip(x, -1, 1) * 32767).astype("<i2").tobytes())
    scene = bpy.context.scene
    scene.render.fps = int(a.fps)
    ob = demo_face.build(scene, controller=False)
    from visemenet_core import pipeline
    pipeline.get_engine()                  # model load, not timed
    times = []
    for rep in range(2):
        t0 = time.perf_counter()
        job = lipsync_job.prepare(scene, ob, Settings.for_density(a.density), filepath=wav,
                             file_frame=1)
        t1 = time.perf_counter()
        res = lipsync_job.compute(job)
        t2 = time.perf_counter()
        info = writing.write(scene, job, res)
        t3 = time.perf_counter()
        times.append((t1 - t0, t2 - t1, t3 - t2, t3 - t0))
    p, c, w_, tot = min(times, key=lambda r: r[3])
    print(f"network path, clip {secs:.0f} s at {a.fps:g} fps: read audio {p:.2f} s | engine + template "
          f"+ key reduction {c:.2f} s | write keys {w_:.3f} s | audio -> keys {tot:.2f} s (goal <= 3 s) "
          f"= {secs / tot:.0f}x real time; {info.keys / secs:.1f} keys/s ({a.density})")
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
