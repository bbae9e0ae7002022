"""Errors that the CLI turns into one line on stderr and exit code 2."""


class InputError(Exception):
    """Bad user input (file, option, data): the message names the file and the problem."""
