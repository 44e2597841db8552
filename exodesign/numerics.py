"""Elementwise functions whose results do not depend on the CPU's vector width.

numpy sends ``exp``, ``log``, ``power``, ``arctan2``, ``arccos``, ``expm1``, ``log1p`` … to SIMD
implementations chosen at run time (AVX2 or AVX-512, ``numpy.show_runtime()``), and their last
bit differs between them. Where a result must be the same on every machine (a value that feeds a
seeded search, whose trials are compared bit for bit), these go through the C library one element
at a time instead: the same on every x86-64 CPU with FMA. They are slow (a Python call per
element): for per-wearer or per-child arrays, not for per-sample ones.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["power"]

_POWER = np.frompyfunc(math.pow, 2, 1)


def power(x: ArrayLike, y: ArrayLike) -> NDArray[np.float64]:
    """x**y elementwise (broadcast), float64, through the C library's ``pow``."""
    out = _POWER(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))
    return np.asarray(out, dtype=np.float64)
