"""The step every best-first BVH walk of ff3d takes at an inner node (the min-Cx query,
the exact distance, the cloud's nearest points): its two children pushed on the walk's
stack, the farther first so that the nearer is expanded first, each only if its bound
can still beat the best found."""

from __future__ import annotations

import numba as nb

from ff3d._compile import key_on_sources

key_on_sources(__file__)  # this module's kernel is keyed on every kernel source (ff3d._compile)


@nb.njit(cache=True, inline="always")
def push_children_nb(stack, sp, left, bl, br, best):  # pragma: no cover - compiled
    """Push the children ``left`` and ``left + 1`` (bounds ``bl``, ``br``) of an inner
    node on ``stack`` above ``sp``, the farther first, those whose bound is below
    ``best``; the new ``sp``."""
    if bl <= br:
        if br < best:
            stack[sp] = left + 1
            sp += 1
        if bl < best:
            stack[sp] = left
            sp += 1
    else:
        if bl < best:
            stack[sp] = left
            sp += 1
        if br < best:
            stack[sp] = left + 1
            sp += 1
    return sp
