"""The one exception type for bad input, so the CLI can tell it from a bug."""


class InvalidInputError(ValueError):
    """Input that violates a documented contract; the message names the offending item."""
