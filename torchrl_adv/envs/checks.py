"""Validation of the options a game or an environment is built with."""

from __future__ import annotations

import numbers


def integer(name: str, value, minimum: int, meaning: str = "") -> int:
    """``value`` as an int, or a ValueError that states the allowed range."""
    whole = (isinstance(value, numbers.Real) and not isinstance(value, bool)
             and float(value).is_integer())
    if not whole or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}{meaning}, got {value!r}.")
    return int(value)


def choice(name: str, value, choices, meaning: str = "") -> str:
    """``value`` if it is one of ``choices``, or a ValueError that lists them."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {', '.join(map(repr, choices))}{meaning}, "
                         f"got {value!r}.")
    return value
