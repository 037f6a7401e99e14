"""Capture stages, one package each (DESIGN §1): preprocess, recognize, track, texture.

Each stage's numerical core is pure functions over numpy/torch arrays and frozen dataclasses
(no pxr, no mitsuba); a thin `usd.py` reads the composed stage and authors the stage's layer.
No stage imports another stage's modules.
"""
