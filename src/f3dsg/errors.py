"""The one exception type for bad input, so the CLI can tell it from a bug."""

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


def checked_seed(seed) -> int:
    """``seed`` as an int, or an ``InvalidInputError`` unless it is an integer in [0, ``MAX_SEED``]."""
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or not 0 <= seed <= MAX_SEED:
        raise InvalidInputError(f"seed must be an integer in [0, {MAX_SEED}], got {seed!r}")
    return int(seed)
