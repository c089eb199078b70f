"""The one exception type for bad input, so the CLI can tell it from a bug."""

import math
import numbers

MAX_SEED = 2**32 - 1
"""Seeds are below 2³², a range that numpy, torch and the CLI all take."""


class InvalidInputError(ValueError):
    """Input that violates a documented contract; the message names the offending item."""


def checked_count(value, name: str, least: int = 1) -> int:
    """``value`` as an int, or an ``InvalidInputError`` naming ``name`` unless it is an integer (not a bool) of at
    least ``least``: the check of every count in the settings."""
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        kind = "a positive integer" if least == 1 else f"an integer of at least {least}"
        raise InvalidInputError(f"{name} must be {kind}, got {value!r}")
    return value


def checked_numbers(owner, names, least: float = 0.0, strict: bool = True) -> None:
    """An ``InvalidInputError`` naming the first attribute of ``owner`` in ``names`` that is not a finite real
    number above ``least`` (at least ``least`` when not ``strict``): the check of the settings' lengths,
    angles, noise levels and thresholds."""
    for name in names:
        value = getattr(owner, name)
        number = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
        if not number or value < least or (strict and value == least):
            bound = ("above " if strict else "at least ") + f"{least:g}"
            raise InvalidInputError(f"{type(owner).__name__}.{name} must be a finite number {bound}, got {value!r}")


def checked_seed(seed) -> int:
    """``seed`` as an int, or an ``InvalidInputError`` unless it is an integer in [0, ``MAX_SEED``]."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed <= MAX_SEED:
        raise InvalidInputError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    return int(seed)
