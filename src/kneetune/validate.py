"""Validation of configuration values: ValueError naming the setting, its value and its allowed range."""

from __future__ import annotations

import math
from typing import Any


def check_number(where: str, value: Any, low: float | None = None, high: float | None = None, *,
                 low_open: bool = False, high_open: bool = False) -> float:
    """``value`` as a float, if it is a finite number (not a bool, not text) in the interval
    from ``low`` to ``high`` (open ends as said); otherwise ValueError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{where} = {value!r} must be a finite number")
    v = float(value)
    below = low is not None and (v < low or (low_open and v == low))
    above = high is not None and (v > high or (high_open and v == high))
    if below or above:
        left = "-inf" if low is None else f"{low:g}"
        right = "inf" if high is None else f"{high:g}"
        opening = "(" if low_open or low is None else "["
        closing = ")" if high_open or high is None else "]"
        interval = f"{opening}{left}, {right}{closing}"
        raise ValueError(f"{where} = {value!r} must be in {interval}")
    return v


def check_integer(where: str, value: Any, low: int, high: int = 100_000) -> int:
    """``value`` if it is an integer (not a bool) in ``[low, high]``; otherwise ValueError naming ``where``."""
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ValueError(f"{where} = {value!r} must be an integer in [{low}, {high}]")
    return value


def check_flag(where: str, value: Any) -> bool:
    """``value`` if it is a bool; otherwise ValueError naming ``where``."""
    if not isinstance(value, bool):
        raise ValueError(f"{where} = {value!r} must be true or false")
    return value
