"""The one source of truth for visemes, phoneme groups, co-articulation controls and phone sets.

Everything else (animator, network, exporters, add-on, rig templates) imports these tables.

Channel layout of every dense animation (and of the network's outputs), 31 channels:
    20 visemes  (VISEMES, JALI order)
  +  9 co-articulation controls (COARTIC)
  +  2 JALI field values (JALI_FIELD: JA = jaw, LI = lip)
The first 29 (RIG_CONTROLS) are the rig controls that have activations; JA/LI are always on.
"""
from __future__ import annotations

import re
import unicodedata
from typing import Dict, Tuple

SCHEMA_VERSION = 1

# --- visemes ---------------------------------------------------------------------------------
VISEMES: Tuple[str, ...] = (
    "Ah", "Aa", "Eh", "Ee", "Ih", "Oh", "Uh", "U", "Eu", "Schwa",
    "R", "S", "ShChZh", "Th", "JY", "LNTD", "GK", "MBP", "FV", "WA_PEDAL",
)
VISEME_INDEX = {n: i for i, n in enumerate(VISEMES)}

# Phoneme groups: one per viseme (same index), plus silence. IPA segments of each group; diacritics
# and length marks are stripped before lookup (see ipa_segments). Choices beyond English follow the
# mouth shape: front-rounded vowels (French "peu", German "ü") go to Eu, taps to LNTD, uvular r to R.
GROUP_IPA: Dict[str, Tuple[str, ...]] = {
    "Ah": ("ɑ", "a", "ɒ", "ɐ", "ä"),
    "Aa": ("æ", "ɶ"),
    "Eh": ("ɛ", "e", "ɛ̃"),
    "Ee": ("i",),
    "Ih": ("ɪ", "ɨ", "ɘ"),
    "Oh": ("o", "ɔ"),
    "Uh": ("ɤ", "ɯ"),
    "U": ("u", "ʊ", "ʉ"),
    "Eu": ("ɜ", "ɝ", "ø", "œ", "y", "ʏ", "ɵ", "ɞ"),
    # ʌ with the schwas: pocketsphinx's AH is both (no stress), and the mouth of "cut" and "the"
    # is the same half-open C/D mouth (the real-speech kit: AH shows C or D, Uh shows E or F)
    "Schwa": ("ə", "ɚ", "ʌ"),
    "R": ("ɹ", "r", "ʁ", "ɻ", "ʀ", "ɽ"),
    "S": ("s", "z", "ts", "dz"),
    "ShChZh": ("ʃ", "ʒ", "tʃ", "dʒ", "ɕ", "ʑ", "ʂ", "ʐ", "tɕ", "dʑ", "ç", "ʝ", "tʂ", "dʐ"),
    "Th": ("θ", "ð"),
    "JY": ("j", "ʎ", "ɲ"),
    "LNTD": ("l", "n", "t", "d", "ɫ", "ɾ", "ɬ", "ɮ", "ʈ", "ɖ", "ɳ", "ɭ", "c", "ɟ"),
    # Tongue-back and glottal consonants: no lip shape of their own, the lips come from neighbours.
    "GK": ("k", "g", "ɡ", "ŋ", "x", "ɣ", "q", "ɢ", "χ", "h", "ɦ", "ʔ", "ħ", "ʕ", "ɴ"),
    "MBP": ("m", "b", "p"),
    "FV": ("f", "v", "ɱ", "ʋ", "ɸ", "pf"),
    "WA_PEDAL": ("w", "ʍ", "ɥ", "β"),
}
assert tuple(GROUP_IPA) == VISEMES
SILENCE = "sil"
PHONEME_GROUPS: Tuple[str, ...] = VISEMES + (SILENCE,)  # 21 classes for the network
N_GROUPS = len(PHONEME_GROUPS)
SILENCE_GROUP = N_GROUPS - 1

# --- co-articulation controls (JALI COARTIC rig) ----------------------------------------------
# JALI animates tongue and lip actions that overlap the vowel shapes; the original BIWI annotations
# carry LNTD, GK, MMM, FFF, WA_PEDAL, YA_PEDAL. We complete the paper's count of 9 with the three
# actions its viseme list needs that no viseme shape owns alone.
COARTIC: Tuple[str, ...] = (
    "tongue_LNTD",     # tongue tip to the alveolar ridge (l n t d), lips left to neighbours
    "tongue_GK",       # tongue back raised (k g ng), lips left to neighbours
    "tongue_Th",       # tongue tip between the teeth (th)
    "lips_MMM",        # lip closure/press (m b p): full contact, overrides the vowel's lip shape
    "lips_FFF",        # lower lip tucked to upper teeth (f v)
    "lips_WA_PEDAL",   # lip rounding/protrusion pedal (w, u, o, sh, r): lip-heavy anticipation
    "lips_YA_PEDAL",   # lip spread pedal (j, i)
    "lips_flare",      # lip flare/protrusion of postalveolars and r (sh ch zh r)
    "jaw_clench",      # teeth nearly together for sibilants (s z)
)
JALI_FIELD: Tuple[str, ...] = ("JA", "LI")
RIG_CONTROLS: Tuple[str, ...] = VISEMES + COARTIC          # 29 controls with activations
CHANNELS: Tuple[str, ...] = RIG_CONTROLS + JALI_FIELD       # 31 channels of a dense animation
CHANNEL_INDEX = {n: i for i, n in enumerate(CHANNELS)}
N_VISEMES, N_COARTIC, N_RIG, N_CHANNELS = len(VISEMES), len(COARTIC), len(RIG_CONTROLS), len(CHANNELS)

# Which co-articulation control a viseme drives (and how strongly, relative to its own curve).
VISEME_COARTIC: Dict[str, Tuple[Tuple[str, float], ...]] = {
    "LNTD": (("tongue_LNTD", 1.0),),
    "GK": (("tongue_GK", 1.0),),
    "Th": (("tongue_Th", 1.0),),
    "MBP": (("lips_MMM", 1.0),),
    "FV": (("lips_FFF", 1.0),),
    "WA_PEDAL": (("lips_WA_PEDAL", 1.0),),
    "U": (("lips_WA_PEDAL", 0.7),),
    "Oh": (("lips_WA_PEDAL", 0.4),),
    "JY": (("lips_YA_PEDAL", 1.0),),
    "Ee": (("lips_YA_PEDAL", 0.5),),
    "ShChZh": (("lips_flare", 1.0),),
    "R": (("lips_flare", 0.6),),
    "S": (("jaw_clench", 1.0),),
}

# Articulatory classes used by the co-articulation rules (issue 3).
LIP_HEAVY = frozenset({"U", "Oh", "WA_PEDAL", "ShChZh", "R", "Eu"})
TONGUE_ONLY = frozenset({"LNTD", "GK", "Th", "S", "JY"})
CLOSURE = frozenset({"MBP", "FV"})          # always reach full contact
VOWELS = frozenset({"Ah", "Aa", "Eh", "Ee", "Ih", "Oh", "Uh", "U", "Eu", "Schwa"})
OBSTRUENT_NASAL = frozenset({"S", "ShChZh", "Th", "LNTD", "GK", "MBP", "FV"})

# A control counts as active in a frame when its value exceeds this (activation targets, evaluation).
ACTIVE_THRESHOLD = 0.05
DENSE_FPS = 100          # frames per second of every dense curve (10 ms hop)
ANIMATION_SCHEMA = "visemenet.animation/1"

# --- phone sets -------------------------------------------------------------------------------
# ARPAbet (CMU dict, pocketsphinx; stress digits stripped) -> IPA. festival's "radio" set and flite's
# "cmu" set are ARPAbet in lower case plus a few extras (dx flap, el/em/en syllabics, nx, pau).
ARPABET_IPA: Dict[str, str] = {
    "AA": "ɑ", "AE": "æ", "AH": "ʌ", "AO": "ɔ", "AW": "aʊ", "AX": "ə", "AXR": "ɚ", "AY": "aɪ",
    "EH": "ɛ", "ER": "ɝ", "EY": "eɪ", "IH": "ɪ", "IX": "ɨ", "IY": "i", "OW": "oʊ", "OY": "ɔɪ",
    "UH": "ʊ", "UW": "u", "UX": "ʉ",
    "B": "b", "CH": "tʃ", "D": "d", "DH": "ð", "DX": "ɾ", "EL": "əl", "EM": "əm", "EN": "ən",
    "F": "f", "G": "g", "HH": "h", "HV": "ɦ", "JH": "dʒ", "K": "k", "L": "l", "M": "m", "N": "n",
    "NG": "ŋ", "NX": "ŋ", "P": "p", "Q": "ʔ", "R": "ɹ", "S": "s", "SH": "ʃ", "T": "t", "TH": "θ",
    "V": "v", "W": "w", "WH": "ʍ", "Y": "j", "Z": "z", "ZH": "ʒ",
}
# Silence / pause / filler symbols of all engines and aligners.
SILENCE_PHONES = frozenset({
    "pau", "sil", "SIL", "h#", "#", "_", "__", "sp", "spn", "brth", "<sil>", "[NOISE]", "+NSN+",
    "+SPN+", "+BREATH+", "+COUGH+", "+UM+", "+UH+", "+SMACK+", "",
})
# espeak-ng's English phoneme mnemonics (phoneme names as `espeak-ng -x` prints them) -> IPA.
ESPEAK_EN_IPA: Dict[str, str] = {
    "@": "ə", "@2": "ə", "@5": "ə", "@L": "əl", "@r": "ɚ", "3": "ɚ", "3:": "ɜ", "a": "æ", "a#": "ɐ",
    "a2": "ə", "aa": "ɑ", "A:": "ɑ", "A@": "ɑɹ", "aI": "aɪ", "aI@": "aɪə", "aI3": "aɪɚ", "aU": "aʊ",
    "aU@": "aʊə", "A": "ɑ", "e": "ɛ", "E": "ɛ", "e@": "ɛə", "eI": "eɪ", "i": "i", "i:": "i", "i@": "ɪə",
    "i@3": "ɪɚ", "I": "ɪ", "I#": "ɪ", "I2": "ɪ", "0": "ɒ", "0@": "ɔɚ", "O": "ɔ", "O:": "ɔ", "O@": "ɔɚ",
    "o@": "oɚ", "oU": "oʊ", "oU#": "oʊ", "OI": "ɔɪ", "o": "o", "u": "u", "u:": "u", "U": "ʊ", "U@": "ʊɚ",
    "V": "ʌ", "b": "b", "d": "d", "D": "ð", "dZ": "dʒ", "f": "f", "g": "g", "h": "h", "j": "j",
    "k": "k", "l": "l", "m": "m", "n": "n", "N": "ŋ", "p": "p", "r": "ɹ", "r-": "ɹ", "s": "s",
    "S": "ʃ", "t": "t", "t#": "ɾ", "T": "θ", "tS": "tʃ", "v": "v", "w": "w", "z": "z", "Z": "ʒ",
    "x": "x", "?": "ʔ", "n-": "n", "l/": "l", "l/2": "l", "m-": "m", "w#": "w", "z#": "z",
    "I@": "ɪə", "e#": "ɛ", "3:r": "ɝ", "i@r": "ɪɚ",
    # found by asking espeak-ng 1.51 (tests/test_phone_coverage.py): dental t (en-029), Scottish
    # r-coloured vowels; pauses and the zero-length ";" linking marker carry no mouth shape
    "t[": "t̪", "VR": "ʌɹ", "IR": "ɪɹ",
    "_": "", "_:": "", "_!": "", "_|": "", ";": "",
}
# festival "mrpa" set (British voices in Debian use radio, but keep mrpa for other lexicons).
MRPA_IPA: Dict[str, str] = {
    "uh": "ʌ", "e": "ɛ", "a": "æ", "o": "ɒ", "i": "ɪ", "u": "ʊ", "ii": "i", "uu": "u", "oo": "ɔ",
    "aa": "ɑ", "@@": "ɜ", "ai": "aɪ", "ei": "eɪ", "oi": "ɔɪ", "au": "aʊ", "ou": "oʊ", "e@": "ɛə",
    "i@": "ɪə", "u@": "ʊə", "@": "ə", "p": "p", "t": "t", "k": "k", "b": "b", "d": "d", "g": "g",
    "s": "s", "z": "z", "sh": "ʃ", "zh": "ʒ", "f": "f", "v": "v", "th": "θ", "dh": "ð", "ch": "tʃ",
    "jh": "dʒ", "h": "h", "m": "m", "n": "n", "ng": "ŋ", "l": "l", "y": "j", "r": "ɹ", "w": "w",
}
PHONE_SETS = ("ipa", "arpabet", "festival", "flite", "espeak", "mrpa")

_STRIP = set("ˈˌːˑ̯̩̥̬̃ʰʷʲˠˤ̪̺̻̟̠̝̞̘̙˞ˀ‿͜͡-'.,|‖0123456789")
_MULTI = sorted({s for segs in GROUP_IPA.values() for s in segs if len(s) > 1}, key=len, reverse=True)
_IPA_GROUP = {s: VISEME_INDEX[g] for g, segs in GROUP_IPA.items() for s in segs}
_EXTRA_IPA = {"ɚ": "ɚ", "ɝ": "ɝ", "ɑ̃": "ɑ", "ɔ̃": "ɔ", "ɛ̃": "ɛ", "œ̃": "œ", "ɐ̃": "ɐ", "ɜ": "ɜ",
              "ʙ": "b", "ʀ": "ʀ", "ɺ": "ɾ", "ɰ": "w", "ʟ": "l", "ɧ": "ʃ", "ʘ": "p", "ǀ": "t",
              "ǃ": "t", "ǂ": "t", "ǁ": "l", "ɗ": "d", "ɓ": "b", "ʄ": "ɟ", "ɠ": "g", "ʛ": "g",
              "ɹ̩": "ɹ", "ɫ": "ɫ", "ɡ": "g", "ᵻ": "ɨ", "ᵿ": "ʊ", "ɜː": "ɜ"}


class PhoneSetError(ValueError):
    """A phone that no table maps (names the phone and the phone set)."""


def ipa_segments(ipa: str) -> Tuple[str, ...]:
    """Split an IPA string into the segments the group table knows.

    Diacritics, stress, length and tie bars are dropped; affricates (tʃ, dʒ, ts ...) are kept
    together by longest match; every other base letter is one segment (so a diphthong "aɪ"
    gives ("a", "ɪ")). Unknown letters raise PhoneSetError.
    """
    s = unicodedata.normalize("NFC", ipa.replace("ɡ", "g"))
    # precomposed letters the table does not know (ã, é ...) fall back to their base letter
    s = "".join(ch if ch in _IPA_GROUP or ch in _EXTRA_IPA else unicodedata.normalize("NFD", ch)[0]
                for ch in s)
    s = "".join(ch for ch in s if ch not in _STRIP and not unicodedata.combining(ch))
    out = []
    i = 0
    while i < len(s):
        for m in _MULTI:
            if s.startswith(m, i):
                out.append(m)
                i += len(m)
                break
        else:
            ch = _EXTRA_IPA.get(s[i], s[i])
            if ch not in _IPA_GROUP:
                raise PhoneSetError(f"IPA segment {s[i]!r} in {ipa!r} maps to no phoneme group")
            out.append(ch)
            i += 1
    return tuple(out)


def to_ipa(phone: str, phone_set: str) -> str:
    """One phone of a phone set (PHONE_SETS) in IPA; PhoneSetError for a phone no table knows
    (silence symbols are not phones: callers test SILENCE_PHONES first)."""
    if phone_set == "ipa":
        return phone
    if phone_set in ("arpabet", "festival", "flite"):
        key = re.sub(r"\d", "", phone).upper()
        if key in ARPABET_IPA:
            return ARPABET_IPA[key]
        if phone_set == "festival" and phone in MRPA_IPA:
            return MRPA_IPA[phone]
    elif phone_set == "espeak":
        if phone in ESPEAK_EN_IPA:
            return ESPEAK_EN_IPA[phone]
        base = phone.rstrip("#0123456789;:")
        if base in ESPEAK_EN_IPA:
            return ESPEAK_EN_IPA[base]
    elif phone_set == "mrpa":
        if phone in MRPA_IPA:
            return MRPA_IPA[phone]
    else:
        raise PhoneSetError(f"unknown phone set {phone_set!r}; known: {', '.join(PHONE_SETS)}")
    raise PhoneSetError(f"phone {phone!r} is not in the {phone_set} phone set table")


def phone_to_groups(phone: str, phone_set: str = "ipa") -> Tuple[int, ...]:
    """Map one phone to its phoneme-group indices (into PHONEME_GROUPS).

    Silence symbols give (SILENCE_GROUP,). A diphthong gives two groups (onset, offglide), which
    the animator splits in time 60/40. Raises PhoneSetError for a phone no table knows.
    """
    if phone in SILENCE_PHONES or phone.strip() in SILENCE_PHONES:
        return (SILENCE_GROUP,)
    ipa = to_ipa(phone, phone_set)
    groups = tuple(_IPA_GROUP[s] for s in ipa_segments(ipa))
    if not groups:
        return (SILENCE_GROUP,)
    # Collapse a repeat (e.g. "aa" of a long vowel) into one group.
    dedup = [groups[0]] + [g for a, g in zip(groups, groups[1:]) if g != a]
    return tuple(dedup)


def coartic_for(viseme: str) -> Tuple[Tuple[int, float], ...]:
    """(channel index, gain) pairs of the co-articulation controls a viseme drives."""
    return tuple((CHANNEL_INDEX[c], w) for c, w in VISEME_COARTIC.get(viseme, ()))
