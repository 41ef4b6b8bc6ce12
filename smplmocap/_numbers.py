"""Numbers as text formats write them: strict, finite and bounded.

Python's ``float`` also takes ``1_000``, non-ASCII digits (``١٢``, ``１``), ``nan`` and ``inf``,
and returns inf for ``1e400``; none of these is a number a capture file means. Each text reader
wraps :func:`parse_number` to raise its own located error.
"""

from __future__ import annotations

import math

__all__ = ["MAX_ABS_VALUE", "parse_number"]

#: the largest magnitude a number in a motion file may have (lengths, positions, angles, channel
#: values). Real captures stay below 1e4; the bound keeps every product and sum of the kinematics
#: finite (``1e308`` would overflow to inf, and float32 outputs overflow above 3.4e38) while
#: leaving room for any unit.
MAX_ABS_VALUE = 1e9


def parse_number(tok: str, *, allow_inf: bool = False) -> float:
    """``float(tok)`` for ASCII text without underscores, finite and at most
    :data:`MAX_ABS_VALUE` in magnitude (``allow_inf``: any number but NaN, e.g. ``-inf`` limits).

    Raises ValueError with the reason ("is not a number" / "is not a finite number ...").
    """
    try:
        if not tok.isascii() or "_" in tok:
            raise ValueError(tok)
        v = float(tok)
    except ValueError:
        raise ValueError(f"{tok!r} is not a number") from None
    if not abs(v) <= MAX_ABS_VALUE and not (allow_inf and not math.isnan(v)):
        raise ValueError(f"{tok!r} is not a finite number of magnitude at most {MAX_ABS_VALUE:g}")
    return v
