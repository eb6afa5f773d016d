"""Figures (matplotlib, headless): the encoding (Figs. 6-8), the KUKA runs (Figs. 13-14), the
Allegro decoding (Figs. 11-12) and the figure of any run.
"""
