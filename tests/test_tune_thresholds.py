"""bench/tune_thresholds.py's raise_precision (round 23): TTS precision is bought with the raise
that costs the real voices nothing, never with one the real-speech guard refuses."""
import numpy as np

from bench.tune_post import Cached
from bench.tune_thresholds import KEEP, raise_precision
from visemenet_core import postprocess as P
from visemenet_core.phones import Phone
from visemenet_core.schema import CHANNEL_INDEX as C

T = 200


def _outputs(prob):
    """Engine outputs where each control of `prob` {name: (T,) probability} has value 0.9."""
    o = {"a": np.zeros((T, 29)), "v": np.zeros((T, 29)), "j": np.full((T, 2), 0.4)}
    for name, p in prob.items():
        o["a"][:, C[name]] = p
        o["v"][:, C[name]] = 0.9
    return o


def test_precision_is_raised_where_the_real_voices_do_not_pay():
    # TTS: Eh and S both on where the target is (frames 0-99) at 0.9, and falsely on at 0.27
    # elsewhere: either threshold raised over 0.27 lifts precision 0.5 -> 0.67
    weak = np.r_[np.full(100, 0.9), np.full(100, 0.27)]
    act = np.zeros((T, 29))
    act[:100, [C["Eh"], C["S"]]] = 1
    tts = [(_outputs({"Eh": weak, "S": weak}), np.zeros((T, 31), np.float32), act, None)]
    # the real voice says a long S that the network shows at 0.27: raising S would leave its
    # frames at rest, which the shape measure fails; Eh it never shows
    real = [Cached([Phone("S", 0.0, 2.0, "arpabet")], _outputs({"S": np.full(T, 0.27)}),
                   np.full(29, 0.2), P.DEFAULT_CLOSURES, None, "s")]
    start = np.full(29, 0.2)
    start[KEEP] = 0.86
    got = raise_precision(real, tts, start, gain=0.1, real_slack=0.002, log=lambda *_: None)
    assert 0.27 < got[C["Eh"]] <= 0.3          # the smallest raise that clears the false frames
    assert got[C["S"]] == 0.2                  # refused: the real S would lose its mouth
    assert np.array_equal(np.delete(got, C["Eh"]), np.delete(start, C["Eh"]))
    # with the real-speech guard open, a gain that needs both raises takes both
    both = raise_precision(real, tts, start, gain=0.45, real_slack=10.0, log=lambda *_: None)
    assert both[C["S"]] > 0.27 and both[C["Eh"]] > 0.27
