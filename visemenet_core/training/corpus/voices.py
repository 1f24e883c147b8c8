"""Voice configurations of the corpus and which of them are held out (the test_voices split).

Every English festival voice and every usable flite voice is here (flite's awb_time is a
limited-domain voice that only says clock times); espeak-ng gives 8 English accents with
variants (espeak's "en" voice is its British English) and 6 further languages (the paper claims language-agnostic animation).
Held out, never in training: festival ked_diphone, flite rms, and some espeak combinations.
The Italian festival voices (group festival_it, issue 13: the held-out real Italian voice's
unaspirated stops and five vowels) are not in a default build: `corpus build --voice-groups
festival_it` makes an add-on corpus of them alone, for training's --extra-corpus.
"""
from __future__ import annotations

from typing import Dict, List, Tuple

from ..tts import Voice, festival

FESTIVAL_TRAIN = ("kal_diphone", "cmu_us_slt_arctic_hts")
FESTIVAL_TEST = ("ked_diphone",)
FESTIVAL_IT_TRAIN = ("lp_diphone", "pc_diphone")   # both trained on: there are only two
FLITE_TRAIN = ("kal", "kal16", "awb", "slt")
FLITE_TEST = ("rms",)

# (accent, variant) for English espeak-ng
ESPEAK_EN_TRAIN: Tuple[Tuple[str, str], ...] = (
    ("en-us", ""), ("en-us", "f3"), ("en-us", "m3"), ("en-us", "klatt2"), ("en-us", "Annie"),
    ("en-us", "max"), ("en", ""), ("en", "f2"), ("en", "m7"), ("en", "klatt4"),
    ("en", "edward"), ("en-gb-scotland", "m1"), ("en-gb-scotland", "f4"),
    ("en-gb-x-rp", "f1"), ("en-gb-x-rp", "m5"), ("en-gb-x-gbclan", "m2"),
    ("en-gb-x-gbclan", "f5"), ("en-gb-x-gbcwmd", "m6"), ("en-gb-x-gbcwmd", "Alicia"),
    ("en-029", "m4"), ("en-029", "linda"), ("en-us-nyc", "f2"), ("en-us-nyc", "john"),
    ("en-us", "Andy"),
)
ESPEAK_EN_TEST: Tuple[Tuple[str, str], ...] = (
    ("en-gb-x-rp", "klatt3"), ("en-us", "f4"), ("en-029", "f1"), ("en-us-nyc", "m8"),
)
# (espeak voice, variant, language code of the text source)
ESPEAK_OTHER_TRAIN: Tuple[Tuple[str, str, str], ...] = (
    ("de", "", "de"), ("de", "f3", "de"), ("de", "m4", "de"),
    ("es", "", "es"), ("es", "f2", "es"), ("es-419", "m6", "es"),
    ("it", "", "it"), ("it", "f1", "it"), ("it", "m3", "it"),
    ("pt-br", "", "pt"), ("pt-br", "f4", "pt"), ("pt-br", "m2", "pt"),
    ("ru", "", "ru"), ("ru", "f2", "ru"), ("ru", "m7", "ru"),
    ("pl", "", "pl"), ("pl", "m1", "pl"), ("pl", "f5", "pl"),
)
ESPEAK_OTHER_TEST: Tuple[Tuple[str, str, str], ...] = (
    ("de", "klatt3", "de"), ("es", "f3", "es"), ("ru", "m2", "ru"),
)
# share of the training hours per voice group (equal share per voice inside a group); the
# registry of groups: `corpus build --voice-groups` takes these names
GROUP_SHARE = {"festival": 0.16, "flite": 0.20, "espeak_en": 0.38, "espeak_other": 0.26,
               "festival_it": 0.10}
DEFAULT_GROUPS = ("festival", "flite", "espeak_en", "espeak_other")   # a build without the option


def group_of(v: Voice) -> str:
    """The GROUP_SHARE group of a voice (festival English and Italian apart, espeak by language)."""
    if v.engine == "festival":
        return {"en": "festival", "it": "festival_it"}[v.language]
    if v.engine != "espeak":
        return v.engine
    return "espeak_en" if v.language == "en" else "espeak_other"


def normalise_groups(groups) -> List[str]:
    """Voice group names -> GROUP_SHARE's order without repeats (a set, written one way);
    ValueError naming the unknown ones."""
    bad = [g for g in groups if g not in GROUP_SHARE]
    if bad or not groups:
        raise ValueError(f"voice groups {', '.join(bad) or '(none)'}: use some of "
                         f"{', '.join(GROUP_SHARE)}")
    return [g for g in GROUP_SHARE if g in set(groups)]


def _festival(names) -> List[Voice]:
    return [Voice("festival", v, "", festival.LANGUAGE.get(v, "en")) for v in names]


def train_voices(groups=DEFAULT_GROUPS) -> List[Voice]:
    """The training voices of the given groups (GROUP_SHARE's names)."""
    groups = normalise_groups(groups)
    vs = (_festival(FESTIVAL_TRAIN) + [Voice("flite", v) for v in FLITE_TRAIN]
          + [Voice("espeak", a, b, "en") for a, b in ESPEAK_EN_TRAIN]
          + [Voice("espeak", a, b, lang) for a, b, lang in ESPEAK_OTHER_TRAIN]
          + _festival(FESTIVAL_IT_TRAIN))
    return [v for v in vs if group_of(v) in groups]


def test_voices(groups=DEFAULT_GROUPS) -> List[Voice]:
    """The held-out voices of the given groups (festival_it has none)."""
    groups = normalise_groups(groups)
    vs = (_festival(FESTIVAL_TEST) + [Voice("flite", v) for v in FLITE_TEST]
          + [Voice("espeak", a, b, "en") for a, b in ESPEAK_EN_TEST]
          + [Voice("espeak", a, b, lang) for a, b, lang in ESPEAK_OTHER_TEST])
    return [v for v in vs if group_of(v) in groups]


def hour_shares(voices: List[Voice]) -> Dict[str, float]:
    """Voice name -> share of the hours (sums to 1 over `voices`)."""
    groups: Dict[str, List[Voice]] = {}
    for v in voices:
        groups.setdefault(group_of(v), []).append(v)
    total = sum(GROUP_SHARE[g] for g in groups)
    return {v.name: GROUP_SHARE[g] / total / len(vs) for g, vs in groups.items() for v in vs}
