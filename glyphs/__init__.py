"""The shipped glyph library (installed as cewrite_drake.glyphs): ``shipped_library()`` loads it; rebuilt by ``python benchmarks/build_glyphs.py``."""
