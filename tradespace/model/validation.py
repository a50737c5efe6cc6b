"""Input checks with errors that name the field, the value and the allowed range."""

from __future__ import annotations

import math
from numbers import Real


class InputError(ValueError):
    """Bad input: the message names the field, the offending value and what is allowed."""

    def __init__(self, field: str, value, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r} is not allowed: {allowed}")


def _as_float(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        raise InputError(field, value, "must be a real number")
    v = float(value)
    if not math.isfinite(v):
        raise InputError(field, value, "must be finite (not NaN or infinite)")
    return v


def check_finite(field: str, value) -> float:
    """Return value as a float, or raise InputError if it is not a finite real."""
    return _as_float(field, value)


def check_positive(field: str, value) -> float:
    """Finite and > 0."""
    v = _as_float(field, value)
    if v <= 0.0:
        raise InputError(field, value, "must be > 0")
    return v


def check_range(
    field: str, value, lo: float, hi: float, *, lo_open: bool = False, hi_open: bool = False,
    unit: str = "",
) -> float:
    """Finite and within [lo, hi] (ends open on request)."""
    v = _as_float(field, value)
    bad_lo = v <= lo if lo_open else v < lo
    bad_hi = v >= hi if hi_open else v > hi
    if bad_lo or bad_hi:
        u = f" {unit}" if unit else ""
        interval = f"{'(' if lo_open else '['}{lo:g}{u}, {hi:g}{u}{')' if hi_open else ']'}"
        raise InputError(field, value, f"must be in {interval}")
    return v


def check_int(field: str, value, lo: int, hi: int | None = None) -> int:
    """An integer in [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int):
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        else:
            raise InputError(field, value, "must be an integer")
    if value < lo or (hi is not None and value > hi):
        rng = f">= {lo}" if hi is None else f"in [{lo}, {hi}]"
        raise InputError(field, value, f"must be an integer {rng}")
    return int(value)


def check_choice(field: str, value, choices) -> str:
    if value not in choices:
        raise InputError(field, value, f"must be one of {sorted(choices)}")
    return value
