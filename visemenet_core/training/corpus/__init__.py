"""The training corpus: text sources, voices, augmentation, the builder and the reader.

`visemenet corpus build --out DIR --hours N [--seed S]` (see build.py for the layout and
docs/corpus.md for what a full build holds); `dataset.load_split(DIR, split)` reads it back.
"""
