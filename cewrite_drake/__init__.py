"""cewrite-drake: learning the cost and trajectory of robotic writing (Yin, Paiva, Billard 2014).

Pure-numpy math lives in :mod:`cewrite_drake.core`, the encoding (Algorithm 1) in
:mod:`cewrite_drake.encode`; Drake code is kept out of both.
"""

__version__ = "0.1.0"
