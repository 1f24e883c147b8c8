"""Text sources of the corpus, all installable offline here (licences in docs/DATA.md).

* GRID grammar: the six-slot command grammar of the GRID audio-visual corpus (Cooke et al. 2006,
  "command colour preposition letter digit adverb"), generated here; a grammar is not copyrightable
  text and no GRID data is used.
* fortune cookies from Debian's fortune packages: English (fortunes, fortunes-min: BSD-style),
  German (fortunes-de, GPL-2+), Spanish (fortunes-es, GPL-2+), Italian (fortunes-it, freeware),
  Brazilian Portuguese (fortunes-br, GPL-2+), Russian (fortunes-ru), Polish (fortunes-pl).
Entries are split into sentences and filtered (length, characters) so a TTS engine reads them
the way they are written (no digits, URLs, code or ASCII art).
"""
from __future__ import annotations

import glob
import hashlib
import os
import re
from dataclasses import dataclass
from functools import lru_cache
from typing import Dict, List, Sequence, Tuple

FORTUNE_DIR = "/usr/share/games/fortunes"

# GRID: command, colour, preposition, letter (no w), digit, adverb
GRID_SLOTS: Tuple[Tuple[str, ...], ...] = (
    ("bin", "lay", "place", "set"),
    ("blue", "green", "red", "white"),
    ("at", "by", "in", "with"),
    tuple("abcdefghijklmnopqrstuvxyz"),
    ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine"),
    ("again", "now", "please", "soon"),
)

# English fortune files that are prose (not ASCII art, code, offensive or one-liners of symbols)
_EN_FILES = ("fortunes", "wisdom", "literature", "people", "science", "work", "love", "food",
             "education", "humorists", "platitudes", "pets", "kids", "politics", "riddles",
             "songs-poems", "sports", "law", "medicine", "magic", "miscellaneous", "news",
             "men-women", "computers", "cookie", "definitions", "goedel", "pratchett",
             "startrek", "tao", "translate-me", "paradoxum", "knghtbrd", "linuxcookie", "zippy")
# language -> (glob patterns under FORTUNE_DIR, Debian package)
FORTUNE_SOURCES: Dict[str, Tuple[Tuple[str, ...], str]] = {
    "en": (_EN_FILES, "fortunes, fortunes-min"),
    "de": (("de/*",), "fortunes-de"),
    "es": (("es/*.fortunes",), "fortunes-es"),
    "it": (("it/*",), "fortunes-it"),
    "pt": (("brasil",), "fortunes-br"),
    "ru": (("ru/*",), "fortunes-ru"),
    "pl": (("pl/*",), "fortunes-pl"),
}
LICENCES = {
    "grid_grammar": "GRID six-slot grammar (Cooke, Barker, Cunningham, Shao 2006), generated; no GRID data",
    "fortune:en": "Debian fortunes/fortunes-min (fortune-mod data): BSD-style, see /usr/share/doc/fortunes/copyright",
    "fortune:de": "Debian fortunes-de: GPL-2+",
    "fortune:es": "Debian fortunes-es: GPL-2+",
    "fortune:it": "Debian fortunes-it: declared freeware/public domain by its copyright file",
    "fortune:pt": "Debian fortunes-br: GPL-2+",
    "fortune:ru": "Debian fortunes-ru: GPL-2 / GPL-2+",
    "fortune:pl": "Debian fortunes-pl: GPL-2+",
    "asterisk": "Debian asterisk-core-sounds-en(-wav): CC BY-SA 3.0 (Digium, voice Allison Smith)",
}
MIN_WORDS, MAX_WORDS, MAX_CHARS = 3, 24, 180
_BAD = re.compile(r"[0-9@#$%^&*_=+<>{}\[\]|\\/~`]|https?:|www\.|\.\w+\.|\bIRC\b|\s-\w|\w-$")
_LETTERS = {
    "en": "a-zA-Z",
    "de": "a-zA-ZäöüÄÖÜß",
    "es": "a-zA-ZáéíóúüñÁÉÍÓÚÜÑ",
    "it": "a-zA-ZàèéìíòóùúÀÈÉÌÒÙ",
    "pt": "a-zA-ZáâãàçéêíóôõúüÁÂÃÀÇÉÊÍÓÔÕÚ",
    "ru": "а-яА-ЯёЁ",
    "pl": "a-zA-ZąćęłńóśźżĄĆĘŁŃÓŚŹŻ",
}


@dataclass(frozen=True)
class TextItem:
    text: str
    source: str          # "grid_grammar" or "fortune:<lang>/<file>"
    language: str


def text_hash(text: str) -> int:
    """Stable 64-bit hash of a text (split assignment must not depend on Python's hash seed)."""
    return int.from_bytes(hashlib.sha1(text.encode("utf-8")).digest()[:8], "big")


def is_held_out_text(text: str, fraction: float = 0.05) -> bool:
    """The test_texts split: a fixed ~5% of texts by hash, the same for every seed."""
    return (text_hash(text) % 10000) < int(fraction * 10000)


def grid_sentence(idx: int) -> str:
    """The idx-th of the 64,000 GRID sentences (mixed radix over the slots)."""
    words = []
    for slot in GRID_SLOTS:
        words.append(slot[idx % len(slot)])
        idx //= len(slot)
    return " ".join(words)


N_GRID = 1
for _s in GRID_SLOTS:
    N_GRID *= len(_s)


def read_fortune_file(path: str) -> List[str]:
    """Entries of a fortune data file ('%' lines separate entries), attributions removed."""
    with open(path, encoding="utf-8", errors="replace") as f:
        raw = f.read()
    entries = []
    for e in re.split(r"^%\s*$", raw, flags=re.M):
        lines = [ln for ln in e.splitlines() if not re.match(r"^\s*(--|—|- )", ln)]
        entries.append("\n".join(lines))
    return entries


def sentences(entry: str, language: str) -> List[str]:
    """Split one entry into readable sentences of MIN_WORDS..MAX_WORDS words."""
    if "\t" in entry or re.search(r"^ {2,}\S", entry, re.M):
        return []         # indented layout: poems, dialogues, code, art
    body = " ".join(entry.split()).replace(" -- ", ", ").replace("--", ", ")
    body = body.replace("``", '"').replace("''", '"')
    allowed = re.compile(rf"^[{_LETTERS[language]}\s.,;:!?'\"()¿¡«»„“”’-]+$")
    out = []
    # ":" and ";" end a sentence too: flite starts a new utterance there
    for s in re.split(r"(?<=[.!?:;])\s+|(?<=[.!?:;][\"'”»])\s+", body):
        s = s.strip(" \"'()«»„“”").rstrip(":;,")
        if not s or _BAD.search(s) or not allowed.match(s):
            continue
        n = len(s.split())
        if MIN_WORDS <= n <= MAX_WORDS and len(s) <= MAX_CHARS and not s.isupper():
            if s[-1] not in ".!?":
                s += "."
            out.append(s)
    return out


@lru_cache(maxsize=None)
def fortune_texts(language: str) -> Tuple[TextItem, ...]:
    """All usable fortune sentences of a language, de-duplicated, in a fixed order."""
    if language not in FORTUNE_SOURCES:
        raise ValueError(f"no fortune source for language {language!r}; known: "
                         f"{', '.join(FORTUNE_SOURCES)}")
    patterns, pkg = FORTUNE_SOURCES[language]
    files: List[str] = []
    for pat in patterns:
        files += sorted(p for p in glob.glob(os.path.join(FORTUNE_DIR, pat))
                        if os.path.isfile(p) and not p.endswith((".dat", ".u8"))
                        and not os.path.islink(p))
    if not files:
        raise FileNotFoundError(f"fortune texts for {language!r} not found under {FORTUNE_DIR}: "
                                f"install the Debian package(s) {pkg}")
    seen, out = set(), []
    for path in files:
        rel = os.path.relpath(path, FORTUNE_DIR)
        for e in read_fortune_file(path):
            for s in sentences(e, language):
                if s.lower() not in seen:
                    seen.add(s.lower())
                    out.append(TextItem(s, f"fortune:{language}/{rel}", language))
    return tuple(out)


def grid_texts() -> Tuple[TextItem, ...]:
    return tuple(TextItem(grid_sentence(i), "grid_grammar", "en") for i in range(N_GRID))


def asterisk_prompt_lines(path: str) -> List[Tuple[str, str]]:
    """(prompt name, text) of an asterisk core-sounds-LANG.txt (optionally .gz): one "name: text"
    per line, ";" starts a comment; names are paths under the language's sound folder without the
    extension. Texts are as written (callers drop the ones without speech)."""
    import gzip
    opener = gzip.open if path.endswith(".gz") else open
    out = []
    with opener(path, "rt", encoding="utf-8-sig", errors="replace") as f:
        for line in f:
            if line.startswith(";") or ":" not in line:
                continue
            name, _, text = line.partition(":")
            out.append((name.strip(), text.strip()))
    return out
