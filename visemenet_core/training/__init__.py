"""Training only (never shipped in the Blender add-on): the corpus builder and its speech
engines (corpus/, tts/), feature-space voice variation (voicewarp), the torch training loop
(train) and the `visemenet train` / `visemenet score` commands (cli).

Data flows one way: training imports the core (features, animator, schema ...); nothing outside
this folder imports it, except the command-line entry that registers its commands."""
