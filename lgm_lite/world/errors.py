"""The one error type the world raises for bad input."""


class WorldError(ValueError):
    """A bad argument to the block world: the message names the value and what was expected."""
