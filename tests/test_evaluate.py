"""The paper's measures on hand-made curves with hand-computed expectations."""
import json
import subprocess
import sys

import numpy as np
import pytest

from visemenet_core import evaluate
from visemenet_core.result import Animation
from visemenet_core.schema import CHANNEL_INDEX as C


def _truth(T=100):
    d = np.zeros((T, 31), np.float32)
    d[10:30, C["MBP"]] = 1.0          # 20 active frames
    d[40:80, C["Ah"]] = 0.5           # 40 active frames
    return d


def test_identity():
    d = _truth()
    s = evaluate.scores(evaluate.counts(d, d))
    assert s.precision == 1.0 and s.recall == 1.0 and s.curve_difference == 0.0


def test_shift_by_five_frames():
    t = _truth()
    p = np.roll(t, 5, axis=0)
    s = evaluate.scores(evaluate.counts(p, t))
    # MBP: true 10-29, pred 15-34 -> TP 15; Ah: true 40-79, pred 45-84 -> TP 35
    assert s.precision == pytest.approx(50 / 60) and s.recall == pytest.approx(50 / 60)
    # union frames: MBP 25 (diff 1 on 10 of them), Ah 45 (diff 0.5 on 10) -> (10 + 5) / 70
    assert s.curve_difference == pytest.approx(15 / 70)
    assert s.per_control["MBP"]["precision"] == pytest.approx(15 / 20)


def test_gain():
    t = _truth()
    p = t * 0.8                       # all still active (0.4 > 0.05)
    s = evaluate.scores(evaluate.counts(p, t))
    assert s.precision == 1.0 and s.recall == 1.0
    assert s.curve_difference == pytest.approx((20 * 0.2 + 40 * 0.1) / 60)


def test_missing_control_and_false_alarm():
    t = _truth()
    p = t.copy()
    p[:, C["MBP"]] = 0
    p[0:10, C["S"]] = 0.3             # 10 false frames
    s = evaluate.scores(evaluate.counts(p, t))
    assert s.precision == pytest.approx(40 / 50) and s.recall == pytest.approx(40 / 60)
    assert s.curve_difference == pytest.approx((20 * 1.0 + 10 * 0.3) / 70)


def test_group_accuracy_and_cli(tmp_path):
    t = _truth()
    g = np.full(100, 20)
    g[10:30] = 17
    pg = g.copy()
    pg[10:15] = 20
    Animation(t, phoneme_groups=g).to_json(str(tmp_path / "t.json"))
    Animation(t, phoneme_groups=pg).to_json(str(tmp_path / "p.json"))
    out = tmp_path / "s.json"
    r = subprocess.run([sys.executable, "-m", "visemenet_core", "eval", str(tmp_path / "p.json"),
                        str(tmp_path / "t.json"), "--json", str(out)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert "precision 100.0%" in r.stdout and "group accuracy 95.0%" in r.stdout
    d = json.loads(out.read_text())
    assert d["overall"]["group_accuracy"] == pytest.approx(0.95)
