"""Dense curves -> keys an animator edits.

  reduce.py  the Key Density presets (DENSITIES) and the reducer: keys within a tolerance, or
             pose keys (onset, apex, release) with Blender's ease in between
  poses.py   where an animator puts pose keys on one curve
  bezier.py  Blender's AUTO_CLAMPED F-Curve Bezier in numpy (what the reducer measures against)
  frames.py  seconds of a sound <-> frames of the scene that plays it
"""
