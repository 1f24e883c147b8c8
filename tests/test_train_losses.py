"""The activation loss's closure weights (training/train.losses): a missed closure costs
closure_weight times more; a false closure on N/T/D/L, TH/DH, F/V frames costs confuser_weight
times more, and on other phones as before."""
import pytest

torch = pytest.importorskip("torch")

from visemenet_core.schema import CHANNEL_INDEX, N_RIG, PHONEME_GROUPS  # noqa: E402
from visemenet_core.training import train  # noqa: E402

T = 4
MBP = CHANNEL_INDEX["MBP"]


def batch(group: str, mbp_on: bool, mbp_logit: float):
    """One crop of T frames of one phoneme group; the network says mbp_logit for MBP, -9 for the rest."""
    out = {"z": torch.zeros(1, T, len(PHONEME_GROUPS)), "q": torch.zeros(1, T, 76),
           "a": torch.full((1, T, N_RIG), -9.0), "v": torch.zeros(1, T, N_RIG), "j": torch.zeros(1, T, 2)}
    out["a"][..., MBP] = mbp_logit
    groups = torch.full((1, T), PHONEME_GROUPS.index(group), dtype=torch.long)
    act = torch.zeros(1, T, N_RIG)
    act[..., MBP] = float(mbp_on)
    rig = torch.zeros(1, T, N_RIG + 2)
    return out, groups, rig, act, torch.zeros(1, T, 76)


def la(group, mbp_on, logit, **kw):
    out, groups, rig, act, lmk = batch(group, mbp_on, logit)
    return float(train.losses(out, groups, rig, act, lmk, joint=True, **kw)["a"])


def test_false_closure_on_a_nasal_costs_the_confuser_weight():
    base = la("LNTD", False, 2.0)
    assert la("LNTD", False, 2.0, confuser_weight=4.0) > 3.0 * base
    assert la("Ah", False, 2.0, confuser_weight=4.0) == pytest.approx(la("Ah", False, 2.0), rel=1e-3)
    # a true closure on those groups (an M next to an N) is not a confuser frame
    assert la("LNTD", True, -2.0, confuser_weight=4.0) == pytest.approx(la("LNTD", True, -2.0), rel=1e-3)


def test_missed_closure_costs_the_closure_weight():
    assert la("MBP", True, -2.0, closure_weight=5.0) > 4.0 * la("MBP", True, -2.0)
