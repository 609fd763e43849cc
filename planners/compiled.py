"""Loops compiled by numba, the one way every module of the project gets its own: on first use, never at import
(importing numba alone takes about a second), and cached on disk beside the module the loop is written in, so a
later process loads them compiled. Each module keeps its loops in a `_kernels()` of its own, memoised, and a
`load_kernels()` that calls each once (`testbed bench` reports that one-off cost apart). (testbed.sensing.map_kernels,
only ever imported on first use, decorates its loops with numba itself.)"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any


def compiled(function: Callable[..., Any]) -> Callable[..., Any]:
    """`function` compiled by numba (nopython, cached on disk)."""
    import numba

    return numba.njit(cache=True)(function)
