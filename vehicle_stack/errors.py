"""Errors that the CLI turns into one line on stderr and exit code 2, and the checks of
config values that raise them (a ValueError there becomes an InputError naming the key)."""


class InputError(Exception):
    """Bad user input (file, option, data): the message names the file and the problem."""


def require_positive(obj: object, *names: str) -> None:
    """A config value that must be > 0 (NaN too is refused): ValueError naming it."""
    for name in names:
        if not getattr(obj, name) > 0.0:
            raise ValueError(f"{name} must be > 0")


def require_non_negative(obj: object, *names: str) -> None:
    """A config value that must be >= 0 (NaN too is refused): ValueError naming it."""
    for name in names:
        if not getattr(obj, name) >= 0.0:
            raise ValueError(f"{name} must be >= 0")
