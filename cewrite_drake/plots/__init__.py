"""Figures (matplotlib, headless): the encoding (Figs. 6-8), the Allegro decoding (Figs. 11-12)
and the figure of any run. Each draws results it is given; none runs an algorithm. (The KUKA
study figures, Figs. 13-14, are drawn by ``benchmarks/bench_simulate.py``.)
"""
