"""VisemeNet core: pure Python + numpy at run time (never imports bpy).

Modules: schema (tables), audio, features, phones, animation (result type), animator (procedural
JALI), jali_field (JA/LI from audio), landmarks, evaluate, keyreduce, exporters, model_io + engine
(numpy inference), pipeline (audio -> Animation), cli. Training (torch) lives in train.py/nets.py.
"""
__version__ = "0.1.0"
