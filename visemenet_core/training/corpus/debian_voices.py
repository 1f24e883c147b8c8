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
    texts: str = ""           # the language of the asterisk-core-sounds-LANG texts its prompts
                              # speak ("": its own language's)
    audio: str = "g722"       # its prompts' files: "g722" (decoded with ffmpeg) or "wav" (read as they are)
    check_text: bool = False  # the texts are another voice's translation of the same prompts,
                              # which this voice may have worded otherwise: a prompt is labelled
                              # only where its text fits the audio (realspeech.text_fit)
    default: bool = True      # `label-real --debian` without --voice labels it (False: only
                              # when named, so the four voices' folder and command stay as they were)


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
    # a second Italian voice (female, 8 kHz, round 31) for the held-out Italian male's vowels; its
    # package has no texts, so it speaks the core-sounds-it translations where they fit its audio
    DebianVoice("it", "asterisk-prompt-it-menardi-wav", "it_IT_f_Menardi", "asterisk-it-IT-f-Menardi",
                "CC BY-SA 3.0 IT", "Italian prompts by Marco Menardi and Paola Dal Zot (the voice), "
                "http://www.voip.ammdomus.it; the English texts they translate: Digium, Inc.",
                texts="it", audio="wav", check_text=True, default=False),
)
DEBIAN_DEV_SPEAKER = "asterisk-it-IT-m-Carlo"
