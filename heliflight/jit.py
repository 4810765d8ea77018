"""numba's ``njit`` where numba is installed, else the same functions in plain Python/numpy.

The compiled kernels (the BBS law, the observers, the ESO, the seed-001/003 chains, the seed-000
plant) are written so that numba and the interpreter run the same operations: without numba (an
aarch64 board with no wheel, ``pip install heliflight`` without the ``fast`` extra) or with
``HELIFLIGHT_NO_NUMBA=1`` they give the same outputs, only slower (tests/test_jit.py: within 1e-9).
"""
from __future__ import annotations

import os

try:
    if os.environ.get("HELIFLIGHT_NO_NUMBA", "") not in ("", "0"):
        raise ImportError("HELIFLIGHT_NO_NUMBA is set")
    from numba import njit as _njit
    COMPILED = True
except ImportError:
    _njit = None
    COMPILED = False


def njit(*args, **kwargs):
    """``numba.njit`` (same arguments), or the function itself without numba."""
    if _njit is not None:
        return _njit(*args, **kwargs)
    if len(args) == 1 and callable(args[0]) and not kwargs:
        return args[0]
    return lambda fn: fn
