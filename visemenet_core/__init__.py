"""VisemeNet core: pure Python + numpy at run time (never imports bpy).

Stages (README "Layout"): audio -> features -> engine (inference: the Engine interface and its
registry; engine: numpy, what Blender runs; torch_engine: optional) -> postprocess -> keys/
(dense curves -> keys) -> result (the Animation every mode returns) -> exporters. pipeline runs
them; procedural/ is the JALI animator (transcript mode, training targets); training/ is
training-only and never ships in the add-on.
"""
__version__ = "0.1.0"
