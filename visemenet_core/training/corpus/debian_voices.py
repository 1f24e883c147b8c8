"""The Debian asterisk prompt voices in other languages (route espeak_dtw): one registry, read by
`corpus label-real --debian` (realspeech.label_debian) and by the CLI's help. No imports beyond
typing, so building the `visemenet` parser stays cheap."""
from __future__ import annotations

from typing import NamedTuple


class DebianVoice(NamedTuple):
    language: str             # espeak / manifest language code
    package: str              # the Debian package with the G.722 prompts
    folder: str               # its sounds folder
    speaker: str              # the label lines' speaker name
    licence: str              # as /usr/share/doc/<package>/copyright states it
    attribution: str          # the credit DATA.md gives (the package's CREDITS)


ASTERISK_SOUNDS = "/usr/share/asterisk/sounds"
DEBIAN_VOICES = (
    DebianVoice("fr", "asterisk-core-sounds-fr-g722", "fr_CA_f_June", "asterisk-fr-CA-f-June",
                "CC BY-SA 3.0", "Asterisk core sounds (French), recorded by June Wallack, translated by "
                "Clod Patry, Kristopher Lalletti and June Wallack; Digium, Inc."),
    DebianVoice("it", "asterisk-core-sounds-it-g722", "it_IT_m_Carlo", "asterisk-it-IT-m-Carlo",
                "CC BY 3.0", "Asterisk core sounds (Italian), recorded by Carlo Flora, translated by "
                "Silvia Petrin (segreterietelefoniche.it)"),
    DebianVoice("ru", "asterisk-core-sounds-ru-g722", "ru_RU_f_IvrvoiceRU", "asterisk-ru-RU-f-IvrvoiceRU",
                "CC BY 3.0", "Asterisk core sounds (Russian), provided by Maxim Topal (ivrvoice.ru)"),
    # the English asterisk voice (Allison Smith) in Spanish: a training speaker already, so no
    # leak into the held-out set; the only Romance voice with the held-out Italian's five vowels
    DebianVoice("es", "asterisk-core-sounds-es-g722", "es_MX_f_Allison", "asterisk-es-MX-f-Allison",
                "CC BY-SA 3.0", "Asterisk core sounds (Spanish), recorded by Allison Smith "
                "(theivrvoice.com); Digium, Inc."),
)
DEBIAN_DEV_SPEAKER = "asterisk-it-IT-m-Carlo"
