#!/usr/bin/env python3
"""Mutation check (issue 17): one-line bugs, each put into a temporary copy of the tree (never the
working tree) and run against the test files that cover it; a bug is *killed* when a test fails.

    .venv/bin/python scripts/mutate.py                 # all mutants, HEAD's tree
    .venv/bin/python scripts/mutate.py --worktree      # the working tree as it is (uncommitted edits)
    .venv/bin/python scripts/mutate.py --only 3 17     # some mutants (numbers as listed by --list)
    .venv/bin/python scripts/mutate.py --list          # the mutants, and whether each applies

Each mutant is an exact source substitution that must occur exactly once in its file. The copy is
made once (git archive HEAD, or the working tree's tracked and untracked files), its tests are run
unmutated first (all must pass), then each mutant: file patched, pytest -x on its tests, file
restored. Results go to stdout and, with --json, to a file. docs/testing.md has the last run.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PY = os.path.join(ROOT, ".venv", "bin", "python")

CORE = "visemenet_core/"
FEAT = ["tests/test_features.py", "tests/test_engine_numpy.py"]
ENG = ["tests/test_engine_numpy.py", "tests/test_engine.py"]
POST = ["tests/test_postprocess.py"]
KEYS = ["tests/test_keyreduce.py", "tests/test_posekeys.py"]
RIG = ["tests/test_rigmap.py"]
AUDIO = ["tests/test_audio.py"]
AUG = ["tests/test_augment.py"]
RESULTS = ["tests/test_results_script.py"]
AVERAGE = ["tests/test_average.py"]
TTS = ["tests/test_tts.py"]
FAILF = ["tests/test_fail_frames.py"]
STOPS = ["tests/test_stop_closures.py"]
DEBIAN = ["tests/test_dtw_align.py"]
GUARD = ["tests/test_realspeech.py"]
JSON = ["tests/test_result_contract.py", "tests/test_schema.py", "tests/test_exporters.py"]
BL = ["tests/blender/test_values.py", "tests/blender/test_addon.py::test_keys_land_and_match_dense",
      "tests/blender/test_addon.py::test_trimmed_strip_offsets",
      "tests/blender/test_addon.py::test_2d_mouth_chart_holds",
      "tests/blender/test_addon.py::test_animators_action_untouched"]

# (area, file, old, new, tests, what)
MUTANTS = [
    # features
    ("features", CORE + "features.py", "sig[1:hi] = x[1:] - PREEMPH * x[:-1]", "sig[1:hi] = x[1:]", FEAT, "pre-emphasis dropped"),
    ("features", CORE + "features.py", "lift = 1 + (lifter / 2.0) * np.sin", "lift = 1 + lifter * np.sin", FEAT, "lifter doubled"),
    ("features", CORE + "features.py", "return 1 + int(np.ceil((n_samples - WIN) / HOP))", "return 1 + int(np.floor((n_samples - WIN) / HOP))", FEAT, "frame count floors (drops the padded last frame)"),
    ("features", CORE + "features.py", "mf[:, 0] = np.log(energy)", "mf[:, 0] = np.log(energy + 1.0)", FEAT, "c0 energy offset"),
    ("features", CORE + "features.py", "return 2595 * np.log10(1 + np.asarray(hz) / 700.0)", "return 2595 * np.log10(1 + np.asarray(hz) / 800.0)", FEAT, "mel scale constant"),
    # engine
    ("engine", CORE + "engine.py", "return [[Span(max(0, s - warmup), s, min(n_frames, s + chunk))", "return [[Span(s, s, min(n_frames, s + chunk))", ENG, "no warm-up"),
    ("engine", CORE + "engine.py", "c = r[..., H:2 * H] * c", "c = r[..., :H] * c", ENG, "LSTM gates swapped (forget <- input)"),
    ("engine", CORE + "engine.py", "outs[k][group[0].start:group[-1].b] = v", "outs[k][group[0].a:group[-1].b - group[0].start + group[0].a] = v", ENG, "chunk outputs placed at the warm-up start"),
    ("engine", CORE + "engine.py", "while self.n_out + self.e.after < self.n_feat:", "while self.n_out + self.e.after - 1 < self.n_feat:", ENG, "streaming lag one frame short"),
    ("engine", CORE + "engine.py", "pe[0] = x[0] - F.PREEMPH * self.prev_sample if self.prev_sample is not None else x[0]", "pe[0] = x[0]", ENG, "streaming pre-emphasis reset per block"),
    ("engine", CORE + "engine.py", "sizes = [len(starts) // n_batches + (i < len(starts) % n_batches) for i in range(n_batches)]", "sizes = [len(starts) // n_batches for i in range(n_batches)]", ENG, "batch sizes floored (the remainder chunks dropped)"),
    # postprocess
    ("postprocess", CORE + "postprocess.py", "if e - a < n[c]:", "if e - a <= n[c]:", POST, "minimum run <= instead of <"),
    ("postprocess", CORE + "postprocess.py", "active = _drop_short_runs(_median5(prob > thresholds[None, :]), min_run)", "active = _drop_short_runs(_median5(prob >= thresholds[None, :]), min_run)", POST, "threshold >= instead of >"),
    ("postprocess", CORE + "postprocess.py", "min_run[CLOSURE_CHANNELS] = closures.min_run", "min_run[CLOSURE_CHANNELS] = MIN_RUN", POST, "closures get the ordinary minimum run"),
    ("postprocess", CORE + "postprocess.py", "if peak >= snap_peak:", "if peak > snap_peak:", POST, "snap needs more than SNAP_PEAK"),
    ("postprocess", CORE + "postprocess.py", "dense[:, N_RIG:] = _hann(np.clip(jl, 0.0, 1.0), JALI_SMOOTH)", "dense[:, N_RIG:] = _hann(np.clip(jl, 0.0, 1.0), VALUE_SMOOTH)", POST, "JA/LI smoothed with the value window"),
    ("postprocess", CORE + "postprocess.py", "dense[:, :N_RIG] = _hann(vals, VALUE_SMOOTH)", "dense[:, :N_RIG] = _hann(vals, MASK_SMOOTH)", POST, "values smoothed with the mask window"),
    ("postprocess", CORE + "postprocess.py", "own = np.median(rest) if", "own = np.mean(rest) if", POST, "a pause's own level from the mean (a click raises it)"),
    ("postprocess", CORE + "postprocess.py", "rest = level[lag_max:]", "rest = level", POST, "a pause's own level from all its frames, the tail included"),
    ("postprocess", CORE + "postprocess.py", "if a > 0 and level is not None:", "if a > 0 and b < T and level is not None:", POST, "no word tail where the pause closes the clip"),
    ("postprocess", CORE + "postprocess.py", "quiet = own + PAUSE_TAIL_DB * np.log(10.0) / 10.0", "quiet = own + PAUSE_TAIL_DB", POST, "tail margin in nats, not dB"),
    ("postprocess", CORE + "postprocess.py", "t, stop = lag, min(lag_max, len(level))", "t, stop = lag, len(level)", POST, "the word-tail hold not capped"),
    ("postprocess", CORE + "postprocess.py", "return (before - lev >= depth) & (after - lev >= depth)", "return (before - lev >= depth) | (after - lev >= depth)", POST, "a level dip needs a louder frame on one side only (a pause's edge counts)"),
    ("postprocess", CORE + "postprocess.py", "depth = depth_db * np.log(10.0) / 10.0", "depth = depth_db", POST, "dip depth in nats, not dB"),
    ("postprocess", CORE + "postprocess.py", 'events = closure_events(prob[:, CHANNEL_INDEX["MBP"]], groups, closures, level)', 'events = closure_events(prob[:, CHANNEL_INDEX["MBP"]], groups, closures)', POST, "to_dense does not give the closure events the level (no dip events)"),
    ("postprocess", CORE + "postprocess.py", "n = min(settings.lead_frames, T)", "n = min(LEAD_FRAMES, T)", POST, "the lead events' span from the module, not the model's settings"),
    ("postprocess", CORE + "postprocess.py", "on[:n] |= weak[:n]", "on[:n] |= weak[:n] & (joint[:n] >= settings.event_joint)", POST, "the clip's first frames need step 4's joint gate (no lead events)"),
    ("model_io", CORE + "model_io.py", 'out.setdefault("lead_frames", 0)', 'pass', ["tests/test_model_io.py"], "a record from before the lead events gets them (its curves move)"),
    ("pipeline", CORE + "pipeline.py", "dense = postprocess.model_dense(out, eng.model, level=level)", "dense = postprocess.model_dense(out, eng.model)", ["tests/test_postprocess.py", "tests/test_cli.py"], "the pipeline does not give the pause gate the level"),
    # keys
    ("keys", CORE + "keys/frames.py", "frames = np.arange(f0, f1 + 1)", "frames = np.arange(f0, f1)", KEYS, "scene-frame grid drops its last frame (issue 17 survivor)"),
    ("keys", CORE + "keys/bezier.py", "HANDLE_DIV = 2.5614", "HANDLE_DIV = 3.0", KEYS, "Bezier handle divisor 2.5614 -> 3.0 (issue 17 survivor)"),
    ("keys", CORE + "keys/bezier.py", "la_c = np.minimum(la, 5.0 * lb)", "la_c = np.minimum(la, 4.0 * lb)", KEYS, "handle length limit 5x -> 4x"),
    ("keys", CORE + "keys/bezier.py", "extremum = inner & (((y1 <= 0) & (y2 <= 0)) | ((y1 >= 0) & (y2 >= 0)))", "extremum = inner & (((y1 <= 0) & (y2 <= 0)))", KEYS, "only maxima get flat handles"),
    ("keys", CORE + "keys/frames.py", "return float(frame_start) + np.asarray(times_s, np.float64) * (float(fps) / float(fps_base))", "return float(frame_start) + np.asarray(times_s, np.float64) * (float(fps) * float(fps_base))", KEYS, "fps_base multiplied instead of divided"),
    ("keys", CORE + "keys/frames.py", "f0 = np.ceil(frame_start - 1e-9)", "f0 = np.floor(frame_start + 1e-9)", KEYS, "grid starts on the frame before a mid-frame start"),
    ("keys", CORE + "keys/poses.py", "lo, hi = max(a - 1, 0), min(b, n - 1)          # onset and release (rest samples)", "lo, hi = max(a - 1, 0), min(b - 1, n - 1)          # onset and release (rest samples)", KEYS, "release key on the last active sample"),
    # rig templates
    ("rigmap", CORE + "rigmap.py", "                cols.append(w * dense[:, idx[ch]])", "                cols.append(dense[:, idx[ch]])", RIG, "template weights ignored"),
    ("rigmap", CORE + "rigmap.py", "acc = lo + (hi - lo) * ((acc - lo) / (hi - lo)) ** c.gamma", "acc = lo + (hi - lo) * ((acc - lo) / (hi - lo))", RIG, "gamma ignored"),
    ("rigmap", CORE + "rigmap.py", "            v = v * ja_gain * ja / t.style_neutral", "            v = v * ja_gain", RIG, "jaw style field ignored"),
    ("rigmap", CORE + "rigmap.py", "    use_max = _uses_max(t)", "    use_max = False", RIG, "2D charts sum their inputs instead of the strongest"),
    # audio
    ("audio", CORE + "audio.py", "return Audio((resampler or resample)(x, rate, SAMPLE_RATE), SAMPLE_RATE, source, rate, warnings)", "return Audio(x, SAMPLE_RATE, source, rate, warnings)", AUDIO, "array input not resampled"),
    ("audio", CORE + "audio.py", "x = x.astype(np.float32) / float(np.iinfo(x.dtype).max)", "x = x.astype(np.float32) / 65535.0", AUDIO, "int16 scaled by 65535"),
    ("audio", CORE + "audio.py", "return soxr.resample(np.ascontiguousarray(x, dtype=np.float32), rate_in, rate_out, quality=\"HQ\")", "return soxr.resample(np.ascontiguousarray(x, dtype=np.float32), rate_in, rate_out, quality=\"QQ\")", AUDIO, "quick (aliasing) resampler"),
    # JSON contract
    ("result", CORE + "result.py", "\"channels\": list(self.channels)}", "\"channels\": sorted(self.channels)}", JSON, "JSON channel order sorted"),
    ("result", CORE + "result.py", "return {c: np.round(np.asarray(k, np.float64), 4).tolist() for c, k in self.keys.items()}", "return {c: np.round(np.asarray(k, np.float64), 1).tolist() for c, k in self.keys.items()}", JSON, "keys rounded to 0.1"),
    ("result", CORE + "result.py", "if abs(duration - clip) > DURATION_SLACK:", "if abs(duration - clip) > 100 * DURATION_SLACK:", JSON, "duration mismatch accepted"),
    ("result", CORE + "result.py", "self.dense = np.clip(np.asarray(self.dense, np.float32), 0.0, 1.0)", "self.dense = np.asarray(self.dense, np.float32)", JSON, "dense not clipped"),
    # the add-on's key writing
    ("addon", "blender_addon/writing.py", "compat.write_keys(fc, c.frames, c.values, c.interpolation)", "compat.write_keys(fc, c.frames, c.values)", BL, "2D charts written as Bezier, not holds"),
    ("addon", "blender_addon/writing.py", "    for c in res.curves:", "    for c in res.curves[1:]:", BL, "the first control's keys not written"),
    ("addon", "blender_addon/writing.py", "        compat.nla_push(key, act, TRACK)", "        pass", BL, "keys under the animator's action never reach the NLA"),
    ("addon", "blender_addon/compat.py", "    co[0::2] = frames\n", "    co[0::2] = np.asarray(frames) + 1\n", BL, "keys at frame + 1"),
    ("addon", "blender_addon/compat.py", "ht = \"AUTO_CLAMPED\" if interpolation == 'BEZIER' else \"VECTOR\"", "ht = \"AUTO\" if interpolation == 'BEZIER' else \"VECTOR\"", BL, "AUTO instead of AUTO_CLAMPED handles"),
    ("addon", "blender_addon/job.py", "    dense = played_part(anim, job.t0, job.t1)", "    dense = played_part(anim, 0.0, job.t1)", BL, "the played part ignores the trim start (issue 17 survivor)"),
    ("addon", "blender_addon/job.py", "key_start = job.frame_start + job.t0 * job.fps / job.fps_base + s.frame_offset", "key_start = job.frame_start + job.t0 * job.fps + s.frame_offset", BL, "key start ignores fps_base"),
    ("addon", "blender_addon/job.py", "        vals = t.apply(dense, s.strength, s.ja_gain, s.li_gain)", "        vals = t.base(dense)", BL, "style field and strength not applied to keys"),
    # corpus augmentation
    ("augment", CORE + "training/corpus/augment.py", "return sosfiltfilt(sos, np.asarray(x, np.float64)).astype(np.float32)", "return sosfilt(sos, np.asarray(x, np.float64)).astype(np.float32)", AUG, "the low-pass run forwards only (phase delay moves the phone times)"),
    ("augment", CORE + "training/corpus/augment.py", "if source != \"telephone\" and rng.random() < P_PHONE:", "if rng.random() < P_PHONE:", AUG, "the telephone prompts band-limited again"),
    ("augment", CORE + "training/corpus/augment.py", "if source == \"wideband\" and \"telephone\" not in a and rng.random() < P_LOWPASS:", "if \"telephone\" not in a and rng.random() < P_LOWPASS:", AUG, "TTS renderings low-passed too (earlier builds' draws change)"),
    # docs tooling
    ("results", "scripts/results.py", "f.write(kept + \"\\n\".join(L) + \"\\n\")", "f.write(\"\\n\".join(L) + \"\\n\")", RESULTS, "results.py overwrites the hand-written page above its marker again"),
    ("average", CORE + "training/average.py", "shares = [p.weight / total for p in parts]", "shares = [1 / len(parts) for p in parts]", AVERAGE, "the shares ignored (an unweighted mean)"),
    ("average", CORE + "training/average.py", "for f in (p.path, model_io.weights_path(p.path, m))])", "for f in (p.path,)])", AVERAGE, "an input's .npz may be the output's (a tuned copy's weights overwritten)"),
    ("espeak", CORE + "training/tts/espeak.py", '_LANGUAGE_IPA_FIX = {"ru": {"y": "ɨ"}, "pt": {"y": "ɪ"}}', '_LANGUAGE_IPA_FIX = {"ru": {"y": "ɨ"}}', TTS, "Portuguese final e labelled rounded again (espeak's 'y')"),
    ("fail_frames", "bench/fail_frames.py", "starts, ends = true_runs(scored & ~ok)", "starts, ends = true_runs(~ok)", FAILF, "silence frames counted as failing"),
    ("espeak", CORE + "training/tts/espeak.py", "return x, sr, (stop_closures.snap_phones(phones, x, sr) if stops_at_closure else phones)", "return x, sr, phones", STOPS, "espeak's stops start at their release again (closure given to the phone before)"),
    ("stop_closures", CORE + "training/stop_closures.py", "side = min(c0[max(m - reach, 0):m + 1].max(), c0[m:m + reach + 1].max())", "side = c0[m:m + reach + 1].max()", STOPS, "a dip needs one loud side only (a slope into a pause taken for a closure)"),
    ("realspeech", CORE + "training/corpus/realspeech.py", "            and fit[\"agreement\"] - fit[\"other_agreement\"] >= TEXT_AGREE_GAP)", "            and True)", DEBIAN, "a text kept without beating another text (round 31)"),
    ("realspeech", CORE + "training/corpus/realspeech.py", "             if ln[\"file\"] in wanted or ln[\"speaker\"] not in mine]", "             if ln[\"file\"] in wanted]", DEBIAN, "label-real --debian --voice drops the folder's other voices (round 31)"),
    ("guard", CORE + "training/cli.py", "    if rn < ro - REAL_MARGIN or sn < so - REAL_MARGIN:", "    if rn < ro - REAL_MARGIN:", GUARD, "the install guard lets the held-out Debian voice fall (round 31)"),
]


def run(cmd, cwd, timeout, env):
    t = time.time()
    try:
        r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
        return r.returncode, r.stdout[-3000:], time.time() - t
    except subprocess.TimeoutExpired:
        return "timeout", "", time.time() - t


def make_copy(worktree: bool) -> str:
    d = tempfile.mkdtemp(prefix="vn_mutate_")
    if worktree:
        files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT,
                               capture_output=True, text=True, check=True).stdout.split("\n")
        for f in filter(None, files):
            src = os.path.join(ROOT, f)
            if os.path.isfile(src):
                os.makedirs(os.path.dirname(os.path.join(d, f)), exist_ok=True)
                shutil.copy2(src, os.path.join(d, f))
    else:
        arc = subprocess.run(["git", "archive", "HEAD"], cwd=ROOT, capture_output=True, check=True).stdout
        subprocess.run(["tar", "-x", "-C", d], input=arc, check=True)
    return d


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--worktree", action="store_true")
    ap.add_argument("--only", type=int, nargs="*")
    ap.add_argument("--list", action="store_true")
    ap.add_argument("--json")
    ap.add_argument("--timeout", type=int, default=600)
    ap.add_argument("--keep", action="store_true", help="keep the temporary copy")
    a = ap.parse_args(argv)
    chosen = [(i, m) for i, m in enumerate(MUTANTS, 1) if not a.only or i in a.only]
    copy = make_copy(a.worktree)
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", PYTHONPATH=copy)
    try:
        bad = []
        for i, (area, f, old, new, tests, what) in chosen:
            n = open(os.path.join(copy, f)).read().count(old)
            if n != 1:
                bad.append(f"#{i} {f}: {n} occurrences of {old!r}")
            if a.list:
                print(f"{i:3d} {area:12s} {what}  [{'ok' if n == 1 else n}]")
        if bad:
            print("mutants that do not apply:\n  " + "\n  ".join(bad))
            return 2
        if a.list:
            return 0
        # the copy must import itself, not the editable install in ROOT
        r = subprocess.run([PY, "-c", "import visemenet_core, sys; print(visemenet_core.__file__)"],
                           cwd=copy, env=env, capture_output=True, text=True)
        assert r.stdout.startswith(copy), r.stdout + r.stderr
        suites = sorted({t for _, m in chosen for t in m[4]})
        core = [t for t in suites if not t.startswith("tests/blender")]
        bl = [t for t in suites if t.startswith("tests/blender")]
        for part in (core, bl):
            if part:
                rc, out, dt = run([PY, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *part],
                                  copy, a.timeout * 2, env)
                print(f"baseline {' '.join(part)}: rc {rc} ({dt:.0f} s)", flush=True)
                if rc != 0:
                    print(out)
                    return 2
        results = []
        for i, (area, f, old, new, tests, what) in chosen:
            path = os.path.join(copy, f)
            src = open(path).read()
            open(path, "w").write(src.replace(old, new))
            try:
                killed_by, rc, dt = None, 0, 0.0
                groups = [[t for t in tests if not t.startswith("tests/blender")],
                          [t for t in tests if t.startswith("tests/blender")]]
                for g in filter(None, groups):
                    rc, out, d = run([PY, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider", *g],
                                     copy, a.timeout, env)
                    dt += d
                    if rc != 0:
                        fails = [ln.split(" ")[1] for ln in out.splitlines() if ln.startswith(("FAILED", "ERROR"))]
                        killed_by = fails[0] if fails else f"rc {rc}"
                        break
            finally:
                open(path, "w").write(src)
            res = {"n": i, "area": area, "file": f, "what": what, "killed": killed_by is not None,
                   "by": killed_by, "rc": rc, "seconds": round(dt, 1)}
            results.append(res)
            print(f"#{i:2d} {area:11s} {'KILLED  ' if res['killed'] else 'SURVIVED'} {what}"
                  f"  ({killed_by or '-'}, {dt:.0f} s)", flush=True)
        k = sum(r["killed"] for r in results)
        print(f"\nkilled {k} of {len(results)} ({100.0 * k / max(len(results), 1):.1f}%)")
        for r in results:
            if not r["killed"]:
                print(f"  survived #{r['n']} {r['area']}: {r['what']}")
        if a.json:
            with open(a.json, "w") as fh:
                json.dump({"killed": k, "total": len(results), "results": results}, fh, indent=1)
        return 0 if k == len(results) else 1
    finally:
        if not a.keep:
            shutil.rmtree(copy, ignore_errors=True)


if __name__ == "__main__":
    sys.exit(main())
