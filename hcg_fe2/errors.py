# SPDX-License-Identifier: MIT
"""Input validation: one exception type and small checkers that name the parameter and its range.

Every public entry point validates its inputs with these helpers *before* doing any work,
so a user sees ``InputError: d0 (min_aggregate_diameter) = 12 must be < da = 12`` instead of a NaN.
"""
from __future__ import annotations

import math


class InputError(ValueError):
    """Bad user input: the message names the parameter, its value and the allowed range."""


def require_positive(name: str, value: float, unit: str = "") -> float:
    """Return ``value`` as float if it is finite and > 0, else raise InputError."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r} must be a number > 0{(' ' + unit) if unit else ''}") from None
    if not math.isfinite(v) or v <= 0.0:
        raise InputError(f"{name} = {value!r} must be finite and > 0{(' ' + unit) if unit else ''}")
    return v


def require_range(name: str, value: float, low: float, high: float, *, low_open: bool = False,
                  high_open: bool = False, unit: str = "") -> float:
    """Return ``value`` as float if it lies in the interval, else raise InputError naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} = {value!r} must be a number") from None
    lo_ok = v > low if low_open else v >= low
    hi_ok = v < high if high_open else v <= high
    if not (math.isfinite(v) and lo_ok and hi_ok):
        lb = "(" if low_open else "["
        hb = ")" if high_open else "]"
        raise InputError(f"{name} = {value!r} must lie in {lb}{low}, {high}{hb}{(' ' + unit) if unit else ''}")
    return v


def require_choice(name: str, value: str, choices) -> str:
    """Return ``value`` if it is one of ``choices``, else raise InputError listing them."""
    if value not in choices:
        raise InputError(f"{name} = {value!r} is unknown; allowed: {', '.join(sorted(choices))}")
    return value


class RunError(RuntimeError):
    """A run that started correctly but produced no usable result (e.g. no increment converged)."""


def require_integer(name: str, value, low: int | None = None) -> int:
    """Return ``value`` if it is an integer (not a bool) >= ``low``, else raise InputError naming it."""
    if isinstance(value, bool) or not isinstance(value, int) or (low is not None and value < low):
        bound = "" if low is None else f" >= {low}"
        raise InputError(f"{name} = {value!r} must be an integer{bound}")
    return value
