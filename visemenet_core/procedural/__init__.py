"""The procedural JALI animator: a phone alignment (+ the audio) -> dense 100 fps curves.

  animator.py        phones -> Animation (training targets, transcript mode, evaluation reference)
  coarticulation.py  the co-articulation rules: phone segments -> viseme events -> curves
  jali_field.py      JA (jaw) and LI (lip) style fields from the audio
"""
