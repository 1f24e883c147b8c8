"""Every phone the installed engines and the aligner can emit maps to a phoneme group.

The inventories are asked of the tools themselves (festival's phone sets, phones flite and
espeak-ng actually speak for phonetically rich text, pocketsphinx's bundled CMU dictionary),
never typed in here.
"""
import os
import re
import subprocess
from functools import lru_cache

import pytest

from visemenet_core.training.corpus import text as T, voices as V
from visemenet_core.schema import PhoneSetError, phone_to_groups
from visemenet_core.training.tts import espeak, festival, flite

EXTRA_EN = ("Measure the azure vision. Thin, this, that, sing, singing, judge the church. "
            "Boy, toy, cow, how, you, pure, oil, jazz, treasure. Bottle, button, rhythm, "
            "uh-oh, whistle, which, butter, little, hidden, garage.")


@lru_cache(maxsize=None)
def rich_text(language: str, n: int = 40) -> tuple:
    items = [t.text for t in T.fortune_texts(language)[:n]]
    if language == "en":
        items += [T.grid_sentence(i * 997) for i in range(25)] + [EXTRA_EN]
    return tuple(items)


def unmapped(phones, phone_set):
    bad = {}
    for p in phones:
        try:
            phone_to_groups(p, phone_set)
        except PhoneSetError as ex:
            bad[p] = str(ex)
    return bad


def festival_phoneset(voice: str):
    script = (f"(voice_{voice})\n(print (mapcar car (cadr (assoc 'phones "
              f"(PhoneSet.description '(phones))))))\n")
    out = subprocess.run(["festival", "--pipe"], input=script, capture_output=True, text=True,
                         timeout=120).stdout
    lists = re.findall(r"\(([^()]*)\)", out)
    assert lists, f"festival printed no phone set for {voice}: {out[-300:]}"
    return lists[-1].split()


@pytest.mark.parametrize("voice", festival.VOICES)
def test_festival_phone_sets(voice):
    if voice not in festival.available_voices():
        pytest.fail(f"festival voice {voice} is not installed (scripts/setup.sh installs it)")
    phones = festival_phoneset(voice)
    assert len(phones) >= 40
    phones = [festival.phone_label(voice, p) for p in phones]   # the Italian voices' in IPA
    assert unmapped(phones, festival.phone_set(voice)) == {}


@pytest.mark.parametrize("voice", flite.VOICES)
def test_flite_spoken_phones(voice):
    seen = set()
    for t in rich_text("en"):       # one sentence per call: flite restarts times per utterance
        seen |= {p.label for p in flite.synthesize(t, voice)[2]}
    assert len(seen) >= 38, sorted(seen)
    assert unmapped(seen, "flite") == {}


ACCENTS = sorted({a for a, _ in V.ESPEAK_EN_TRAIN + V.ESPEAK_EN_TEST})


def espeak_cli(voice, texts, ipa: bool):
    flag = "--ipa" if ipa else "-x"
    # --sep=z: phonemes separated by U+200C (an "_" separator collides with espeak's pause names)
    out = subprocess.run(["espeak-ng", "-q", flag, "--sep=z", "-v", voice, " ".join(texts)],
                         capture_output=True, text=True, timeout=120).stdout
    segs = set()
    for word in out.split():
        for s in word.split("\u200c"):
            s = s.strip("'ˈˌ,")
            if s and not re.fullmatch(r"\(\w+\)", s):     # "(en)": language switch, not a phone
                segs.add(s)
    return segs


@pytest.mark.parametrize("accent", ACCENTS)
def test_espeak_english_mnemonics(accent):
    segs = espeak_cli(accent, rich_text("en"), ipa=False)
    assert len(segs) >= 35, sorted(segs)
    assert unmapped(segs, "espeak") == {}


LANGS = {"en-us": "en", "en": "en", "de": "de", "es": "es", "it": "it", "pt-br": "pt",
         "ru": "ru", "pl": "pl"}


@pytest.mark.parametrize("voice", sorted(LANGS))
def test_espeak_ipa_output(voice):
    lang = voice.split("-")[0]
    segs = espeak_cli(voice, rich_text(LANGS[voice]), ipa=True)
    assert len(segs) >= 20, sorted(segs)
    # espeak-ng 1.51 spells a few phonemes without IPA ("??", mnemonics): tts.espeak repairs them
    fixed = {espeak.fix_ipa(s, lang) for s in segs}
    assert unmapped(fixed, "ipa") == {}


def test_espeak_phoneme_events_of_every_corpus_voice():
    """The phone stream the corpus uses (library phoneme events), for every espeak voice."""
    bad = {}
    for v in V.train_voices() + V.test_voices():
        if v.engine != "espeak":
            continue
        name = f"{v.voice}+{v.variant}" if v.variant else v.voice
        for t in rich_text(v.language, 8)[:1]:
            _, _, ph = espeak.synthesize(" ".join(rich_text(v.language, 8)), name)
            for k, msg in unmapped({p.label for p in ph}, "ipa").items():
                bad[(name, k)] = msg
    assert bad == {}


def test_pocketsphinx_dictionary_phones():
    from pocketsphinx import get_model_path
    path = os.path.join(get_model_path(), "en-us", "cmudict-en-us.dict")
    phones = set()
    with open(path, encoding="utf-8") as f:
        for line in f:
            parts = line.split()
            phones |= set(parts[1:])
    assert len(phones) >= 39, sorted(phones)
    assert unmapped(phones, "arpabet") == {}
    # the aligner also reports silence as "SIL"
    assert unmapped({"SIL"}, "arpabet") == {}
